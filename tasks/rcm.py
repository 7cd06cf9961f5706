"""Remote centre of motion at the trocar, eq. (7) of the paper, in two formulations.

The shaft is the segment from the flange to the tool tip; p_T is the trocar point, c the shaft
point nearest p_T (Coal), r = p_T − c, and J_c the translational Jacobian of the body-fixed
point at c. Both forms drive t to t_d = 0 with F = K_R (0 − t) + D_R (0 − ṫ), ṫ = J q̇.

``distance`` (the paper): t = D = ‖r‖ ∈ ℝ¹, n = r / D,

    J_RCM = ∂D/∂q = −nᵀ J_c.

The sliding of c along the shaft does not enter: it is orthogonal to n (in the interior of the
segment) or zero (at an end). At D = 0 the direction n does not exist and D is not
differentiable; below ``singular_distance`` the task returns J = 0, F = 0 — it is at its goal
and exerts nothing, and the solvers treat the zero row as a dependent one (it takes no
freedom from lower levels). Near D = 0 the sign of n flips as the shaft crosses p_T, so the
task is non-smooth at its goal and does not see motion tangential to n.

``vector``: t = e = [u₁ᵀ; u₂ᵀ] r ∈ ℝ², with u₁, u₂ the flange x and y axes (⟂ to the shaft).
With ω the tool's angular velocity, ė_i = ω·(u_i × r) − u_i·ċ, so

    J_RCM = [ (u_i × r)ᵀ J_ω − u_iᵀ J_c ]_{i=1,2},

smooth everywhere including D = 0 (‖e‖ = D when c is inside the segment).
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from hqp.core.errors import TaskError
from hqp.core.schema import NonNegative
from hqp.model.state import RobotState, ShaftGeometry

from .base import CompiledTwin, Target, Task, TaskConfig, TaskTerm, gain_as_matrix

# u × r row by row with np.cross's own formula (a₁b₂ − a₂b₁, ...: the same values), without
# its shape handling per call
_NEXT, _PREV = np.array([1, 2, 0]), np.array([2, 0, 1])


class RcmConfig(TaskConfig):
    type: Literal["rcm"]
    # ``distance``: D (the paper's eq. 7); ``vector``: the 2-D error
    formulation: Literal["distance", "vector"] = "distance"
    stiffness: NonNegative  # K_R [N/m]
    damping: NonNegative  # D_R [N s/m]
    singular_distance: Annotated[float, Field(gt=0.0, allow_inf_nan=False)] = 1e-9  # [m]


class Rcm(Task):
    Config = RcmConfig
    needs_trocar = True
    quantity = "rcm"

    def __init__(self, config: RcmConfig, initial: RobotState) -> None:
        super().__init__(config, initial)
        self.formulation = config.formulation
        self.K = config.stiffness
        self.D = config.damping
        self.eps = config.singular_distance
        self._n = initial.n
        self._goal = Target(np.zeros(self.dim))
        self._goal.value.flags.writeable = False

    @property
    def dim(self) -> int:
        return 1 if self.formulation == "distance" else 2

    def compiled_twin(self) -> CompiledTwin:
        m, vector = self.dim, self.formulation == "vector"
        K, D = gain_as_matrix(self.K, m), gain_as_matrix(self.D, m)
        return CompiledTwin("add_rcm", (self.name, vector, K, D, self.eps))

    def _shaft(self, state: RobotState) -> ShaftGeometry:
        if state.shaft is None:
            raise TaskError(f"task {self.name!r}: the RCM task needs a trocar in the scene")
        return state.shaft

    def kinematics(self, state: RobotState) -> tuple[np.ndarray, np.ndarray]:
        shaft = self._shaft(state)
        r = shaft.trocar - shaft.nearest_point
        if self.formulation == "distance":
            n = r / shaft.distance
            return np.array([shaft.distance]), -(n @ shaft.J_point)[None, :]
        U = shaft.normal_axes  # (2, 3)
        cross = U.take(_NEXT, axis=1) * r.take(_PREV) - U.take(_PREV, axis=1) * r.take(_NEXT)
        return U @ r, cross @ shaft.J_angular - U @ shaft.J_point

    def target(self, state: RobotState, t: float) -> Target:
        return self._goal

    def compute(self, state: RobotState, t: float) -> TaskTerm:
        """The base's law, except that the distance form is at its goal (J = 0, F = 0) below
        ``singular_distance``, where n is undefined."""
        distance = self._shaft(state).distance
        if self.formulation == "distance" and distance < self.eps:
            value = np.array([distance])
            zero = np.zeros(1)
            return TaskTerm(np.zeros((1, self._n)), zero, -value, zero, value)
        return super().compute(state, t)
