"""The tool's roll about its shaft: the one rotation that neither the RCM nor the tool tip sees.

With x, y the flange axes (⟂ to the shaft, z) and a a fixed direction in W (``reference_axis``),

    t = θ = atan2(a · y, a · x)      (the angle of a in the flange's xy plane, [rad])

and, with ẋ = ω × x, ẏ = ω × y (c = a · x, s = a · y),

    θ̇ = ωᵀ [c (y × a) − s (x × a)] / (c² + s²),      J = [c (y × a) − s (x × a)]ᵀ J_ω / (c² + s²)

exactly (no projection of a on the plane enters: a · x and a · y already are its components).
F = K (θ_d − θ) − D θ̇ with the error wrapped into (−π, π]. a must not lie along the shaft
(c = s = 0: the roll is undefined there; the task then returns J = 0, F = 0).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field

from hqp.core.errors import TaskError
from hqp.core.schema import NonNegative, Vec3
from hqp.model.state import TOOL_TIP, RobotState

from .base import CompiledTwin, Target, Task, TaskConfig, TaskTerm


class ToolRollConfig(TaskConfig):
    type: Literal["tool_roll"]
    reference_axis: Vec3 = Field(default_factory=lambda: [1.0, 0.0, 0.0])  # a, in W
    # [deg] the roll to hold; ``initial``: the roll at q0
    roll_deg: Annotated[float, Field(allow_inf_nan=False)] | Literal["initial"] = "initial"
    stiffness: NonNegative  # K [N m/rad]
    damping: NonNegative  # D [N m s/rad]


class ToolRoll(Task):
    Config = ToolRollConfig
    frames = (TOOL_TIP,)
    quantity = "tool.roll"

    def __init__(self, config: ToolRollConfig, initial: RobotState) -> None:
        super().__init__(config, initial)
        axis = np.asarray(config.reference_axis, dtype=float)
        if not np.linalg.norm(axis) > 1e-9:
            raise TaskError(f"task {config.name!r}: reference_axis must be non-zero")
        self.axis = axis / np.linalg.norm(axis)
        self.K, self.D = config.stiffness, config.damping
        self._n = initial.n
        roll: Any = config.roll_deg
        if roll == "initial":
            theta, _ = self.angle_and_jacobian(initial)
            if theta is None:
                raise TaskError(f"task {config.name!r}: reference_axis lies along the shaft")
            self.theta_d = theta
        else:
            self.theta_d = float(np.deg2rad(roll))
        self._target = Target(np.array([self.theta_d]), np.zeros(1))

    def compiled_twin(self) -> CompiledTwin:
        arguments = (self.name, self.axis, self.theta_d, self.K, self.D)
        return CompiledTwin("add_tool_roll", arguments)

    @property
    def dim(self) -> int:
        return 1

    def angle_and_jacobian(self, state: RobotState) -> tuple[float | None, np.ndarray]:
        """θ [rad] and its (n,) Jacobian; (None, 0) where a lies along the shaft."""
        R = state.frame_rotation(TOOL_TIP)  # the tool tip's axes are the flange's
        x, y = R[:, 0], R[:, 1]
        a = self.axis
        c, s = float(a @ x), float(a @ y)
        norm = c * c + s * s
        if norm < 1e-12:
            return None, np.zeros(self._n)
        w = (c * np.cross(y, a) - s * np.cross(x, a)) / norm
        return float(np.arctan2(s, c)), w @ state.frame_jacobian(TOOL_TIP)[3:]

    def kinematics(self, state: RobotState) -> tuple[np.ndarray, np.ndarray]:
        theta, J = self.angle_and_jacobian(state)
        if theta is None:
            return np.array([self.theta_d]), np.zeros((1, self._n))
        # θ unwrapped to within π of θ_d, so that the error θ_d − θ is the shortest rotation
        theta = self.theta_d - float(np.angle(np.exp(1j * (self.theta_d - theta))))
        return np.array([theta]), J[None, :]

    def target(self, state: RobotState, t: float) -> Target:
        return self._target

    def compute(self, state: RobotState, t: float) -> TaskTerm:
        term = super().compute(state, t)
        if not term.J.any():  # the roll is undefined: no force either
            return TaskTerm(term.J, np.zeros(1), np.zeros(1), term.reference, term.value)
        return term
