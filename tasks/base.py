"""What every task shares: the term it hands the solvers, its base class and its config base.

A task of the stack maps the robot state to an impedance term ``(J, F)``: the task Jacobian
``J = ∂t/∂q`` (m × n) and the task-space force

    F = K (t_d − t) + D (ṫ_d − ṫ),    ṫ = J q̇                       (eqs. 6–8)

(m). The solvers turn ``Jᵀ F`` into a torque that respects the hierarchy (eqs. 3–5).

The base class owns that law and the bookkeeping: a subclass supplies its value and Jacobian
(``kinematics``), its reference (``target``), its gains K and D, and overrides only what
differs (the joint task's damping D = d_j M, the distance RCM's zero term at D = 0). It also
owns its YAML schema (``Config``) and its checks against the robot (``check``), so a new task
type is one module plus one line in ``tasks.TASK_TYPES``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, NamedTuple

import numpy as np

from hqp.core.contract import TaskBound
from hqp.core.errors import TaskError
from hqp.core.schema import Strict

if TYPE_CHECKING:
    from hqp.model.state import RobotState
    from hqp.robots import RobotDescription

#: (key path inside the task's entry, message) of one problem found by ``Task.check``
Problem = tuple[str, str]


class Target(NamedTuple):
    """A task's reference at one instant: t_d, ṫ_d and ẗ_d (None where not defined)."""

    value: np.ndarray
    velocity: np.ndarray | None = None
    acceleration: np.ndarray | None = None


@dataclass(frozen=True)
class TaskTerm:
    """One level's contribution, and what a log needs of it.

    Arrays may be views of the ``RobotState``, valid until its next ``update``: copy what you
    keep across ticks.

    Attributes:
        J: (m, n) task Jacobian.
        F: (m,) task force.
        error: (m,) t_d − t, the task's error.
        reference: (m,) t_d.
        value: (m,) t, the task's value at this state (in the controller's model).
        acceleration: (m,) optional feed-forward task acceleration ẍ_d − J̇q̇; the solvers add
            Λ_{i|N} a to F (``hqp.core.linalg.feedforward_force``).
        bound: an inequality task's exact rows J q̈ ≥ lower (``hqp.core.contract.TaskBound``), for a
            solver that holds inequalities; J, F, acceleration are then its approximation.
    """

    J: np.ndarray
    F: np.ndarray
    error: np.ndarray
    reference: np.ndarray
    value: np.ndarray
    acceleration: np.ndarray | None = None
    bound: TaskBound | None = None


@dataclass(frozen=True)
class CompiledTwin:
    """How the compiled tick builds a task's C++ twin: the ``hqp._core.Tick`` method that adds
    it (``add_rcm``, ``add_fixture``, ...) and its arguments, read from the task's own
    parameters so that the two ticks compute with the same numbers. A point reference among the
    arguments is a ``tasks.references.PointReference``; the compiled seam turns it into its C++
    counterpart (``PointReference.compiled_parts``)."""

    method: str
    args: tuple[Any, ...] = ()
    kwargs: dict[str, Any] = field(default_factory=dict)


class TaskConfig(Strict):
    """Base of every task's YAML schema: unknown keys are errors, values are not coerced."""

    name: str  # the level's name: in the log, the summary and the messages (unique in a stack)


Gain = float | np.ndarray  # a scalar gain (times the identity) or an (m, m) matrix


class Task(ABC):
    """A task of the stack; see the module docstring for what a subclass supplies.

    Args:
        config: the task's validated configuration.
        initial: the state at the scenario's q0 (for references that start where the robot is).

    Attributes:
        K: stiffness, a scalar or (m, m) [force per task unit].
        D: damping, a scalar or (m, m) [force per task unit per second].
        quantity: what t is, for logs and summaries ("<frame>.position", "q", "rcm"): a run
            compares the tool tip's reference with the plant by it, not by the task's type.
    """

    Config: ClassVar[type[TaskConfig]]
    #: whether the task needs the tool shaft against the trocar
    needs_trocar: ClassVar[bool] = False
    #: whether the task stands in for the joint limits in a solver that cannot hold them (the
    #: projector): a solver that keeps them as hard constraints runs the stack without it
    stands_in_for_joint_limits: ClassVar[bool] = False
    #: whether the task is a set of rows h ≥ 0 to keep (``tasks.fixtures``), not a target
    is_inequality: ClassVar[bool] = False
    #: why a stack with this task runs in Python, for a task type with no C++ twin
    #: (``compiled_twin`` returns None); every registered type has a twin or this notice
    python_only: ClassVar[str | None] = None
    #: each row of the task whose part outside the levels above (in the M⁻¹ metric) is below
    #: this fraction is dropped before the solvers see it (``hqp.runtime.fixed_rows``); 0: none
    min_independence: float = 0.0
    #: operational frames whose placement and Jacobian the task reads
    frames: tuple[str, ...] = ()
    K: Gain
    D: Gain
    quantity: str = ""

    def __init__(self, config: TaskConfig, initial: RobotState) -> None:
        self.config = config
        self.name = config.name

    @classmethod
    def check(cls, config: Any, robot: RobotDescription) -> list[Problem]:
        """What is wrong with ``config`` for ``robot`` (frames, sizes), as problems with key
        paths inside the entry; [] when it fits. Runs before the task is built."""
        return []

    @property
    @abstractmethod
    def dim(self) -> int:
        """m, the task's dimension."""

    @abstractmethod
    def kinematics(self, state: RobotState) -> tuple[np.ndarray, np.ndarray]:
        """(t, J): the task's value (m,) and Jacobian (m, n) at the updated state."""

    @abstractmethod
    def target(self, state: RobotState, t: float) -> Target:
        """The reference at time t [s]."""

    def damping_force(self, state: RobotState, J: np.ndarray, target: Target) -> np.ndarray:
        """D (ṫ_d − J q̇); ṫ_d = 0 where the target has no velocity."""
        velocity = J @ state.v
        error = -velocity if target.velocity is None else target.velocity - velocity
        return _times(self.D, error)

    def feedforward(self, state: RobotState, target: Target) -> np.ndarray | None:
        """The feed-forward task acceleration ẗ_d − J̇q̇, or None (the default: none)."""
        return None

    def compute(self, state: RobotState, t: float) -> TaskTerm:
        """The task's term at time t [s] from the updated state."""
        value, J = self.kinematics(state)
        target = self.target(state, t)
        error = target.value - value
        F = _times(self.K, error) + self.damping_force(state, J, target)
        return TaskTerm(J, F, error, target.value, value, self.feedforward(state, target))

    def set_reference(
        self,
        value: np.ndarray,
        velocity: np.ndarray | None = None,
        acceleration: np.ndarray | None = None,
    ) -> None:
        """Replace the configured reference by t_d = ``value`` (with ṫ_d, ẗ_d; None: 0) from now
        on, as a teleoperation device or a planner would set it each tick; ``reset`` goes back
        to the configured one. Not every task has a reference that can be set."""
        raise TaskError(f"task {self.name!r} ({type(self).__name__}) has no settable reference")

    @property
    def online(self) -> Target | None:
        """The reference ``set_reference`` set, as checked arrays (None: none is set)."""
        return None

    def reset(self) -> None:  # noqa: B027 (a hook: most tasks hold no state)
        """Forget any latched or online reference (a new run starts)."""

    def compiled_twin(self) -> CompiledTwin | None:
        """How the compiled tick builds this task's C++ twin, or None: the type has none (the
        stack then runs in Python, saying ``python_only`` or that it has no compiled version).
        A twin is the declaring class's own: a subclass (which may change the math) runs in
        Python until it declares ``compiled_twin`` itself (``has_compiled_twin``)."""
        return None

    @classmethod
    def has_compiled_twin(cls) -> bool:
        """Whether this very class declares its C++ twin (not only inherits one)."""
        return "compiled_twin" in vars(cls) and cls.compiled_twin is not Task.compiled_twin


def frame_problems(frame: str, robot: RobotDescription) -> list[Problem]:
    """[("frame", message)] if ``frame`` is not a frame of the robot's model."""
    frames = sorted({f.name for f in robot.pin_model.frames})
    if frame in frames:
        return []
    return [("frame", f"unknown frame {frame!r}; available: {', '.join(frames)}")]


def gain_as_matrix(gain: Gain, m: int) -> np.ndarray:
    """(m, m) the gain as a matrix: a scalar times the identity."""
    return np.asarray(gain, dtype=float) * (np.eye(m) if np.ndim(gain) == 0 else 1.0)


def _times(gain: Gain, x: np.ndarray) -> np.ndarray:
    """gain · x for a scalar gain, gain @ x for a matrix."""
    return gain * x if isinstance(gain, float) else gain @ x
