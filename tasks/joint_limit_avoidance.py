"""Joint-limit avoidance: a spring that pushes a joint back once it enters a zone near either
end of its range, the projector's stand-in for the cascade's hard joint limits.

    t = q,   J = diag(w) (n × n),  w_j = 1 while joint j is active, else 0,
    t_d = clip(q, q_lower + margin + zone, q_upper − margin − zone),
    F = K (t_d − q) − d_j diag(M) J q̇

K [N m/rad] is the spring; the damping scales with each joint's own inertia M_jj (d_j [1/s]),
so that it damps the wrist's light joints as much as the shoulder's, and stays well inside what
a 1 kHz loop can damp (a constant D of 10 N m s/rad on A7, M_77 ≈ 0.01 kg m², is at the edge).

A joint becomes active when it enters the zone (within ``margin + zone`` of a limit) and
inactive again once it is ``hysteresis`` back out of it: the rows of J (which decide what the
lower levels may still do) then do not switch at every tick near the zone's edge. Inside the
zone's edge the spring is at rest, so an active joint's force starts from 0 (plus its damping).
An inactive joint's row is zero: the solvers drop it as a dependent row, so the task takes no
freedom from lower levels until a joint needs it. So is an active joint's row that the levels
above fix (less than ``min_independence`` of it outside their rows: ``hqp.runtime.fixed_rows``),
which it could not move and which would push other joints instead.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from hqp.core.schema import NonNegative, Positive
from hqp.model.state import RobotState

from .base import CompiledTwin, Target, Task, TaskConfig


class JointLimitAvoidanceConfig(TaskConfig):
    type: Literal["joint_limit_avoidance"]
    margin_deg: NonNegative = 2.0  # [deg] the joint's range is shrunk by this at each end
    zone_deg: Positive = 10.0  # [deg] the spring acts within this of the shrunk range's ends
    hysteresis_deg: NonNegative = 1.0  # [deg] back out of the zone before it lets go
    stiffness: NonNegative = 200.0  # K [N m/rad]
    damping_ratio: NonNegative = 20.0  # d_j [1/s]: D_jj = d_j M_jj
    # a joint's row less than this fraction independent of the levels above (M⁻¹ metric) is
    # dropped: the levels above (all but) fix the joint (hqp.runtime.fixed_rows); 0: never.
    # lateral_paper.yaml's A4 starts 18 % independent inside its zone: at 0.05 its row pushed
    # during the insertion (tip error 4.3 mm), at 0.2 2.2 mm, at 0.3 1.46 mm, as without it
    min_independence: NonNegative = 0.3


class JointLimitAvoidance(Task):
    Config = JointLimitAvoidanceConfig
    quantity = "q.limits"
    stands_in_for_joint_limits = True

    def __init__(self, config: JointLimitAvoidanceConfig, initial: RobotState) -> None:
        super().__init__(config, initial)
        model = initial.model
        margin, zone = np.deg2rad(config.margin_deg), np.deg2rad(config.zone_deg)
        self.zone_lower = np.asarray(model.lowerPositionLimit) + margin + zone  # (n,) [rad]
        self.zone_upper = np.asarray(model.upperPositionLimit) - margin - zone
        self.hysteresis = np.deg2rad(config.hysteresis_deg)
        self.K, self.d = config.stiffness, config.damping_ratio
        self.min_independence = config.min_independence
        self._n = initial.n
        self.active = np.zeros(self._n, dtype=bool)

    @property
    def dim(self) -> int:
        return self._n

    def compiled_twin(self) -> CompiledTwin:
        arguments = (self.zone_lower, self.zone_upper, self.hysteresis, self.K, self.d)
        return CompiledTwin(
            "add_joint_limit_avoidance", (self.name, *arguments, self.min_independence)
        )

    def reset(self) -> None:
        self.active[:] = False

    def kinematics(self, state: RobotState) -> tuple[np.ndarray, np.ndarray]:
        q = state.q
        inside = (q <= self.zone_lower) | (q >= self.zone_upper)
        released = (q > self.zone_lower + self.hysteresis) & (q < self.zone_upper - self.hysteresis)
        self.active = (self.active | inside) & ~released
        return q, np.diag(self.active.astype(float))

    def target(self, state: RobotState, t: float) -> Target:
        return Target(np.clip(state.q, self.zone_lower, self.zone_upper))

    def damping_force(self, state: RobotState, J: np.ndarray, target: Target) -> np.ndarray:
        """−d_j M_jj q̇_j on the active joints."""
        return -(self.d * np.diag(state.M)) * (J @ state.v)
