"""Cartesian impedance of a frame's position, eq. (6) of the paper.

    t = x (frame origin in W, m = 3),   J = J_v (3 × n),
    F = K_C (x_d − x) + D_C (ẋ_d − ẋ),   ẋ = J q̇.

With ``feedforward: true`` the task also asks for the reference's acceleration ẍ_d − J̇q̇, which
the solvers turn into the force Λ_{i|N} (ẍ_d − J̇q̇) (not in the paper: without it the tip lags
by K_C⁻¹ Λ ẍ_d, and Λ in the null space of the RCM is large).

K_C [N/m] and D_C [N s/m] are symmetric positive semi-definite (3 × 3).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

import numpy as np

from hqp.model.inputs import as_reference
from hqp.model.state import TOOL_TIP, RobotState

from .base import CompiledTwin, Problem, Target, Task, TaskConfig, frame_problems
from .gains import GainSpec, gain_matrix, gain_size_problem
from .references import PointReference, ReferenceConfig

if TYPE_CHECKING:
    from hqp.robots import RobotDescription


class CartesianImpedanceConfig(TaskConfig):
    type: Literal["cartesian_impedance"]
    frame: str = TOOL_TIP  # the frame whose origin the task moves (a frame of the robot's model)
    stiffness: GainSpec  # K [N/m]: a number, three (a diagonal) or a 3 × 3 matrix
    damping: GainSpec  # D [N s/m]: a number, three (a diagonal) or a 3 × 3 matrix
    reference: ReferenceConfig  # the point the frame follows (its ``type`` chooses: below)
    feedforward: bool = False  # add Λ_{i|N} (ẍ_d − J̇q̇): track the reference's acceleration


class CartesianImpedance(Task):
    Config = CartesianImpedanceConfig

    def __init__(self, config: CartesianImpedanceConfig, initial: RobotState) -> None:
        super().__init__(config, initial)
        self.feedforward_enabled = config.feedforward
        self.frame = config.frame
        self.frames = (config.frame,)
        self.quantity = f"{config.frame}.position"
        self.K = gain_matrix(config.stiffness, 3, "stiffness")
        self.D = gain_matrix(config.damping, 3, "damping")
        self.reference = PointReference(config.reference, initial.frame_position(config.frame))
        self._online: Target | None = None  # set_reference's, in place of ``reference``

    def compiled_twin(self) -> CompiledTwin:
        arguments = (self.name, self.frame, self.K, self.D, self.feedforward_enabled)
        return CompiledTwin("add_cartesian_impedance", (*arguments, self.reference))

    @classmethod
    def check(cls, config: CartesianImpedanceConfig, robot: RobotDescription) -> list[Problem]:
        problems = frame_problems(config.frame, robot)
        for key in ("stiffness", "damping"):
            problems += gain_size_problem(key, getattr(config, key), 3)
        return problems

    @property
    def dim(self) -> int:
        return 3

    def kinematics(self, state: RobotState) -> tuple[np.ndarray, np.ndarray]:
        return state.frame_position(self.frame), state.frame_jacobian(self.frame)[:3]

    def target(self, state: RobotState, t: float) -> Target:
        return self.reference(t) if self._online is None else self._online

    def set_reference(
        self,
        value: np.ndarray,
        velocity: np.ndarray | None = None,
        acceleration: np.ndarray | None = None,
    ) -> None:
        """x_d [m], ẋ_d [m/s], ẍ_d [m/s²] in W from now on (None: 0); see ``Task``."""
        parts = [
            np.zeros(3) if x is None else as_reference(x, 3, self.name, what, unit)
            for x, what, unit in (
                (value, "position", "[m] in W"),
                (velocity, "velocity", "[m/s] in W"),
                (acceleration, "acceleration", "[m/s²] in W"),
            )
        ]  # (each checked before any is kept: a refused reference changes nothing)
        self._online = Target(*parts)

    @property
    def online(self) -> Target | None:
        return self._online

    def reset(self) -> None:
        self._online = None

    def feedforward(self, state: RobotState, target: Target) -> np.ndarray | None:
        if not self.feedforward_enabled or target.acceleration is None:
            return None
        return target.acceleration - state.frame_bias_acceleration(self.frame)
