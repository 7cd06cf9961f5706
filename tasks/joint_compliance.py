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

from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from hqp.state import RobotState

from .base import Task, TaskConfig, TaskTerm
from .gains import GainSpec, gain_matrix


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class FixedPosture(_Strict):
    type: Literal["fixed"]
    q_deg: list[Annotated[float, Field(allow_inf_nan=False)]]


class InitialPosture(_Strict):
    type: Literal["initial"]


class LatchedPosture(_Strict):
    type: Literal["latch"]
    t_latch: Annotated[float, Field(ge=0.0, allow_inf_nan=False)]


class JointComplianceConfig(TaskConfig):
    type: Literal["joint_compliance"]
    stiffness: GainSpec
    damping_ratio: Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
    reference: Annotated[
        FixedPosture | InitialPosture | LatchedPosture, Field(discriminator="type")
    ]


class JointCompliance(Task):
    Config = JointComplianceConfig

    def __init__(self, config: JointComplianceConfig, initial: RobotState) -> None:
        super().__init__(config, initial)
        n = initial.n
        self.K = gain_matrix(config.stiffness, n, "stiffness")
        self.d = config.damping_ratio
        self._n = n
        ref = config.reference
        if isinstance(ref, FixedPosture):
            if len(ref.q_deg) != n:
                raise ValueError(
                    f"reference.q_deg: expected {n} joint angles, got {len(ref.q_deg)}"
                )
            self._q_fixed = np.deg2rad(ref.q_deg)
        elif isinstance(ref, InitialPosture):
            self._q_fixed = initial.q.copy()
        else:
            self._q_fixed = None
        self.t_latch = ref.t_latch if isinstance(ref, LatchedPosture) else None
        self._latched: np.ndarray | None = None
        # J = I every tick: one read-only array instead of np.eye(n) per tick
        self._J = np.eye(n)
        self._J.flags.writeable = False

    @property
    def dim(self) -> int:
        return self._n

    def reset(self) -> None:
        self._latched = None

    def desired(self, state: RobotState, t: float) -> np.ndarray:
        """q_d at time t [s]; a latched reference freezes at the first call with t ≥ t_latch."""
        if self._q_fixed is not None:
            return self._q_fixed
        if self._latched is not None:
            return self._latched
        if t >= self.t_latch:
            self._latched = state.q.copy()
            return self._latched
        return state.q

    def compute(self, state: RobotState, t: float) -> TaskTerm:
        q_d = self.desired(state, t)
        error = q_d - state.q
        F = self.K @ error - self.d * (state.M @ state.v)
        return TaskTerm(self._J, F, error)
