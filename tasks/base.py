"""What every task shares: the term it hands the solvers, its base class and its config base.

A task of the stack maps the robot state to an impedance term ``(J, F)``: the task Jacobian
``J = ∂t/∂q`` (m × n) and the task-space force ``F = K (t_d − t) + D (ṫ_d − ṫ)`` (m). The solvers
turn ``Jᵀ F`` into a torque that respects the hierarchy (eqs. 3–5).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict

if TYPE_CHECKING:
    from hqp.state import RobotState


@dataclass(frozen=True)
class TaskTerm:
    """One level's contribution.

    Attributes:
        J: (m, n) task Jacobian.
        F: (m,) task force.
        error: t_d − t, the task's error.
        acceleration: (m,) optional feed-forward task acceleration ẍ_d − J̇q̇; the solvers add
            Λ_{i|N} a to F (``hqp.linalg.feedforward_force``).
    """

    J: np.ndarray
    F: np.ndarray
    error: np.ndarray
    acceleration: np.ndarray | None = None


class TaskConfig(BaseModel):
    """Base of every task's YAML schema: unknown keys are errors, values are not coerced."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

    name: str


class Task(ABC):
    """A task of the stack. Subclasses set ``Config`` and implement ``compute``.

    Args:
        config: the task's validated configuration.
        initial: the state at the scenario's q0 (for references that start where the robot is).
    """

    Config: ClassVar[type[TaskConfig]]
    #: operational frames whose placement and Jacobian the task reads
    frames: tuple[str, ...] = ()
    #: whether the task needs the tool shaft against the trocar
    needs_trocar: bool = False

    def __init__(self, config: TaskConfig, initial: RobotState) -> None:
        self.config = config
        self.name = config.name

    @property
    @abstractmethod
    def dim(self) -> int:
        """m, the task's dimension."""

    @abstractmethod
    def compute(self, state: RobotState, t: float) -> TaskTerm:
        """The task's (J, F) at time t [s] from the updated state."""

    def reset(self) -> None:  # noqa: B027 (a hook: most tasks hold no state)
        """Forget any latched reference (a new run starts)."""
