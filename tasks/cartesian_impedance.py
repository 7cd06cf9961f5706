"""Cartesian impedance of a frame's position, eq. (6) of the paper.

    t = x (frame origin in W, m = 3),   J = J_v (3 × n),
    F = K_C (x_d − x) + D_C (ẋ_d − ẋ),   ẋ = J q̇.

With ``feedforward: true`` the task also asks for the reference's acceleration ẍ_d − J̇q̇, which
the controller turns into the force Λ_{i|N} (ẍ_d − J̇q̇) (not in the paper: without it the
tip lags by K_C⁻¹ Λ ẍ_d, and Λ in the null space of the RCM is large).

K_C [N/m] and D_C [N s/m] are symmetric positive semi-definite (3 × 3).
"""

from __future__ import annotations

from typing import Literal

from hqp.state import TOOL_TIP, RobotState

from .base import Task, TaskConfig, TaskTerm
from .gains import GainSpec, gain_matrix
from .references import PointReference, ReferenceConfig


class CartesianImpedanceConfig(TaskConfig):
    type: Literal["cartesian_impedance"]
    frame: str = TOOL_TIP
    stiffness: GainSpec
    damping: GainSpec
    reference: ReferenceConfig
    feedforward: bool = False  # add Λ_{i|N} (ẍ_d − J̇q̇): track the reference's acceleration


class CartesianImpedance(Task):
    Config = CartesianImpedanceConfig

    def __init__(self, config: CartesianImpedanceConfig, initial: RobotState) -> None:
        super().__init__(config, initial)
        self.frame = config.frame
        self.frames = (config.frame,)
        self.K = gain_matrix(config.stiffness, 3, "stiffness")
        self.D = gain_matrix(config.damping, 3, "damping")
        self.reference = PointReference(config.reference, initial.frame_position(config.frame))

    @property
    def dim(self) -> int:
        return 3

    def compute(self, state: RobotState, t: float) -> TaskTerm:
        J = state.frame_jacobian(self.frame)[:3]
        x = state.frame_position(self.frame)
        x_d, xd_d, xdd_d = self.reference(t)
        error = x_d - x
        F = self.K @ error + self.D @ (xd_d - J @ state.v)
        if not self.config.feedforward:
            return TaskTerm(J, F, error)
        a = xdd_d - state.frame_bias_acceleration(self.frame)
        return TaskTerm(J, F, error, a)
