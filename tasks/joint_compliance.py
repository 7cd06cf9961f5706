"""Joint compliance, eq. (8) of the paper.

    t = q,   J = I (n × n),
    F = K_j (q_d − q) − D_j q̇,   D_j = d_j M(q)

K_j [N m/rad] is symmetric positive semi-definite; d_j [1/s] ≥ 0 scales the inertia so the
damping acts alike on every joint (Khatib's null-space damping). The reference q_d is
``fixed`` (given, in degrees), ``initial`` (q0), or ``latch``: q_d follows q until ``t_latch``,
then stays at q(t_latch) — the paper's choice (2.7 s), which makes the task pure damping until
the arm has settled on the trajectory and a spring about that posture afterwards.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Literal

import numpy as np
from pydantic import Field

from hqp.core.errors import TaskError
from hqp.core.schema import Finite, NonNegative, Strict
from hqp.model.state import RobotState

from .base import CompiledTwin, Problem, Target, Task, TaskConfig
from .gains import GainSpec, gain_matrix, gain_size_problem

if TYPE_CHECKING:
    from hqp.robots import RobotDescription


class FixedPosture(Strict):
    type: Literal["fixed"]
    q_deg: list[Finite]  # [deg] the posture, one angle per joint


class InitialPosture(Strict):
    type: Literal["initial"]


class LatchedPosture(Strict):
    type: Literal["latch"]
    t_latch: NonNegative  # [s] the posture is the joints' at this time (before it: at q0)


class JointComplianceConfig(TaskConfig):
    type: Literal["joint_compliance"]
    stiffness: GainSpec  # K_j [N m/rad]: a number or one per joint
    damping_ratio: NonNegative  # d_j [1/s]: the damping D_j = d_j M
    # the posture the joints are pulled to
    reference: Annotated[
        FixedPosture | InitialPosture | LatchedPosture, Field(discriminator="type")
    ]


class JointCompliance(Task):
    Config = JointComplianceConfig
    quantity = "q"

    def __init__(self, config: JointComplianceConfig, initial: RobotState) -> None:
        super().__init__(config, initial)
        n = initial.n
        self.K = gain_matrix(config.stiffness, n, "stiffness")
        self.d = config.damping_ratio
        self._n = n
        ref = config.reference
        self.q_fixed: np.ndarray | None = None  # the posture held, or None (latched)
        if isinstance(ref, FixedPosture):
            if len(ref.q_deg) != n:
                raise TaskError(f"reference.q_deg: expected {n} joint angles, got {len(ref.q_deg)}")
            self.q_fixed = np.deg2rad(ref.q_deg)
        elif isinstance(ref, InitialPosture):
            self.q_fixed = initial.q.copy()
        self.t_latch = ref.t_latch if isinstance(ref, LatchedPosture) else None
        self._latched: np.ndarray | None = None
        # J = I every tick: one read-only array instead of np.eye(n) per tick
        self._J = np.eye(n)
        self._J.flags.writeable = False

    @classmethod
    def check(cls, config: JointComplianceConfig, robot: RobotDescription) -> list[Problem]:
        n = robot.nq
        problems = gain_size_problem("stiffness", config.stiffness, n)
        ref = config.reference
        if isinstance(ref, FixedPosture) and len(ref.q_deg) != n:
            problems.append(("reference.q_deg", f"expected {n} joint angles, got {len(ref.q_deg)}"))
        return problems

    @property
    def dim(self) -> int:
        return self._n

    def compiled_twin(self) -> CompiledTwin:
        arguments = (self.name, self.K, self.d, self.q_fixed, self.t_latch)
        return CompiledTwin("add_joint_compliance", arguments)

    def reset(self) -> None:
        self._latched = None

    def desired(self, state: RobotState, t: float) -> np.ndarray:
        """q_d at time t [s]; a latched reference freezes at the first call with t ≥ t_latch."""
        if self.q_fixed is not None:
            return self.q_fixed
        if self._latched is not None:
            return self._latched
        if self.t_latch is not None and t >= self.t_latch:
            self._latched = state.q.copy()
            return self._latched
        return state.q

    def kinematics(self, state: RobotState) -> tuple[np.ndarray, np.ndarray]:
        return state.q, self._J

    def target(self, state: RobotState, t: float) -> Target:
        return Target(self.desired(state, t))

    def damping_force(self, state: RobotState, J: np.ndarray, target: Target) -> np.ndarray:
        """−D_j q̇ with D_j = d_j M(q) (the reference posture does not move)."""
        return -(self.d * (state.M @ state.v))
