"""Inequality tasks (virtual fixtures): rows h(q) ≥ 0 that a level keeps, rather than drives.

    h ≥ 0 is kept with the second-order bound  ḧ ≥ −ω² h − 2ω ḣ,   ḧ = J q̈ + J̇q̇

(ω = ``bandwidth``): far from the boundary it asks nothing; approaching it, it asks for at least
the deceleration of a critically damped spring-damper at ω that would stop on the boundary. A
solver that holds inequalities (the cascade) keeps these rows exactly at the task's priority
(``hqp.solvers.levels``); the projector cannot, and runs the same task as an equality task while it
is active: a row becomes active when h < ``activation_margin`` m and is driven to
ḧ = ω² (m − h) − 2ω ḣ (through the feed-forward force Λ a, F = 0), the spring-damper that holds
it at the margin. It lets go when h > m + ``hysteresis``, or when it is back at the margin
(h ≥ m) and that law would pull it towards the boundary (ḧ_d ≤ 0): an active equality blocks
every motion of lower levels along its row, so it must let go by itself for a lower task to
take the tip away from the plane again (it would otherwise hold it at the margin for ever). The
rows can switch at the margin tick by tick; the hysteresis bounds that near the margin only.

Types: ``plane_fixture`` (a frame on one side of a plane: a tissue surface), ``sphere_fixture``
(inside a sphere: a workspace), ``rcm_tolerance`` (the RCM distance D below a tolerance, in place
of driving it to 0; its J̇q̇ is neglected: a term in the square of the shaft's velocity).
"""

from __future__ import annotations

from abc import abstractmethod
from typing import TYPE_CHECKING, Annotated, ClassVar, Literal

import numpy as np
from pydantic import Field

from hqp.core.contract import TaskBound
from hqp.core.errors import TaskError
from hqp.core.schema import NonNegative, Positive, Vec3
from hqp.model.state import TOOL_TIP, RobotState

from .base import CompiledTwin, Problem, Target, Task, TaskConfig, TaskTerm, frame_problems

if TYPE_CHECKING:
    from hqp.robots import RobotDescription


class FixtureConfig(TaskConfig):
    bandwidth: Positive = 20.0  # ω [rad/s] of the bound ḧ ≥ −ω² h − 2ω ḣ
    activation_margin: NonNegative = 0.002  # [m] where the projector's equality starts
    hysteresis: NonNegative = 0.001  # [m] past the margin before it lets go


class InequalityTask(Task):
    """A task of rows h(q) ≥ 0 (module docstring); a subclass supplies ``constraint``."""

    is_inequality: ClassVar[bool] = True

    def __init__(self, config: FixtureConfig, initial: RobotState) -> None:
        super().__init__(config, initial)
        self.omega = config.bandwidth
        self.margin, self.hysteresis = config.activation_margin, config.hysteresis
        self.active = np.zeros(self.dim, dtype=bool)

    @abstractmethod
    def constraint(self, state: RobotState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(h, J, J̇q̇): the rows' values (m,) [m], Jacobian (m, n) and bias (m,) [m/s²]."""

    def kinematics(self, state: RobotState) -> tuple[np.ndarray, np.ndarray]:
        h, J, _ = self.constraint(state)
        return h, J

    def target(self, state: RobotState, t: float) -> Target:
        return Target(np.zeros(self.dim))

    def reset(self) -> None:
        self.active[:] = False

    def _twin(self, shape: str, **parameters) -> CompiledTwin:
        """The compiled tick's fixture of ``shape`` with its parameters, ω, the activation
        margin and the hysteresis."""
        timing = {"omega": self.omega, "margin": self.margin, "hysteresis": self.hysteresis}
        return CompiledTwin("add_fixture", (self.name, shape), {**parameters, **timing})

    def compute(self, state: RobotState, t: float) -> TaskTerm:
        """The exact bound, and the projector's equality approximation (module docstring)."""
        h, J, bias = self.constraint(state)
        hdot = J @ state.v
        w = self.omega
        lower = -(w**2) * h - 2.0 * w * hdot - bias  # J q̈ ≥ lower
        hold = w**2 * (self.margin - h) - 2.0 * w * hdot - bias  # the active rows' ḧ_d
        release = (h > self.margin + self.hysteresis) | ((h >= self.margin) & (hold <= 0.0))
        self.active = (self.active | (h < self.margin)) & ~release
        rows = self.active.astype(float)[:, None] * J
        hold = np.where(self.active, hold, 0.0)
        m = h.size
        error = np.minimum(h, 0.0)  # the violation (≤ 0)
        return TaskTerm(rows, np.zeros(m), error, np.zeros(m), h, hold, TaskBound(J, lower))


class _FrameFixture(InequalityTask):
    """One row on a frame's origin (``frame``, default the tool tip)."""

    def __init__(self, config, initial: RobotState, shape: str) -> None:
        self.frame = config.frame
        self.frames = (config.frame,)
        self.quantity = f"{config.frame}.{shape}"
        super().__init__(config, initial)

    @classmethod
    def check(cls, config, robot: RobotDescription) -> list[Problem]:
        return frame_problems(config.frame, robot)

    @property
    def dim(self) -> int:
        return 1


class PlaneFixtureConfig(FixtureConfig):
    type: Literal["plane_fixture"]
    frame: str = TOOL_TIP  # the frame kept on the plane's side (a frame of the robot's model)
    point: Vec3  # [m] a point of the plane, in W
    normal: Vec3  # the side the frame must stay on (need not be unit length)


class PlaneFixture(_FrameFixture):
    """h = n · (x − p) ≥ 0: the frame's origin x on the side of the plane that n points to."""

    Config = PlaneFixtureConfig

    def __init__(self, config: PlaneFixtureConfig, initial: RobotState) -> None:
        normal = np.asarray(config.normal, dtype=float)
        if not np.linalg.norm(normal) > 1e-9:
            raise TaskError(f"task {config.name!r}: the plane's normal must be non-zero")
        self.normal = normal / np.linalg.norm(normal)
        self.point = np.asarray(config.point, dtype=float)
        super().__init__(config, initial, "plane")

    def compiled_twin(self) -> CompiledTwin:
        return self._twin("plane", frame=self.frame, point=self.point, normal=self.normal)

    def constraint(self, state: RobotState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x = state.frame_position(self.frame)
        J = state.frame_jacobian(self.frame)[:3]
        n = self.normal
        bias = n @ state.frame_bias_acceleration(self.frame)
        return np.array([n @ (x - self.point)]), (n @ J)[None, :], np.array([bias])


class SphereFixtureConfig(FixtureConfig):
    type: Literal["sphere_fixture"]
    frame: str = TOOL_TIP  # the frame kept on the plane's side (a frame of the robot's model)
    centre: Vec3  # [m] in W
    radius: Annotated[float, Field(gt=0.0, allow_inf_nan=False)]  # [m]


class SphereFixture(_FrameFixture):
    """h = R − ‖x − c‖ ≥ 0: the frame's origin inside the sphere. With r = x − c, u = r/‖r‖:
    J = −uᵀ J_v and J̇q̇ = −uᵀ a₀ − (‖ṙ‖² − (uᵀṙ)²)/‖r‖ (a₀ the origin's acceleration at
    q̈ = 0: the sphere's curvature enters the second derivative)."""

    Config = SphereFixtureConfig

    def __init__(self, config: SphereFixtureConfig, initial: RobotState) -> None:
        self.centre = np.asarray(config.centre, dtype=float)
        self.radius = config.radius
        super().__init__(config, initial, "sphere")

    def compiled_twin(self) -> CompiledTwin:
        return self._twin("sphere", frame=self.frame, centre=self.centre, radius=self.radius)

    def constraint(self, state: RobotState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r = state.frame_position(self.frame) - self.centre
        J_v = state.frame_jacobian(self.frame)[:3]
        distance = float(np.linalg.norm(r))
        if distance < 1e-12:  # at the centre: no direction, and far from the boundary
            return np.array([self.radius]), np.zeros((1, J_v.shape[1])), np.zeros(1)
        u = r / distance
        rdot = J_v @ state.v
        curvature = (rdot @ rdot - (u @ rdot) ** 2) / distance
        bias = -(u @ state.frame_bias_acceleration(self.frame)) - curvature
        return np.array([self.radius - distance]), -(u @ J_v)[None, :], np.array([bias])


class RcmToleranceConfig(FixtureConfig):
    type: Literal["rcm_tolerance"]
    tolerance: Annotated[float, Field(gt=0.0, allow_inf_nan=False)]  # [m]
    singular_distance: Annotated[float, Field(gt=0.0, allow_inf_nan=False)] = 1e-9  # [m]


class RcmTolerance(InequalityTask):
    """h = tolerance − D ≥ 0, D the distance of the shaft from the trocar (``tasks.rcm``):
    J = nᵀ J_c; J̇q̇ neglected (module docstring)."""

    Config = RcmToleranceConfig
    needs_trocar = True
    quantity = "rcm.tolerance"

    def __init__(self, config: RcmToleranceConfig, initial: RobotState) -> None:
        self.tolerance, self.eps = config.tolerance, config.singular_distance
        self._n = initial.n
        super().__init__(config, initial)

    def compiled_twin(self) -> CompiledTwin:
        return self._twin("rcm_tolerance", tolerance=self.tolerance, eps=self.eps)

    @property
    def dim(self) -> int:
        return 1

    def constraint(self, state: RobotState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        shaft = state.shaft
        if shaft is None:
            raise TaskError(f"task {self.name!r}: the RCM tolerance needs a trocar in the scene")
        h = np.array([self.tolerance - shaft.distance])
        if shaft.distance < self.eps:
            return h, np.zeros((1, self._n)), np.zeros(1)
        n = (shaft.trocar - shaft.nearest_point) / shaft.distance
        return h, (n @ shaft.J_point)[None, :], np.zeros(1)
