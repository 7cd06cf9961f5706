"""The scenario file's ``controller`` section: the solver, the task stack (each entry a task
type's own schema, ``hqp.tasks``), the external-torque compensation, the model error, the joint
limits and the QP settings."""

from __future__ import annotations

import functools
import operator
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator

from hqp.core.schema import NonNegative, Positive, Strict
from hqp.solvers.registry import SOLVERS
from hqp.tasks import TASK_TYPES


# -- controller -------------------------------------------------------------------------------
def _stack_entry() -> Any:
    union = functools.reduce(operator.or_, (cls.Config for cls in TASK_TYPES.values()))
    return Annotated[union, Field(discriminator="type")]


class CompensationConfig(Strict):
    """Which model terms τ_c = τ + Ĉq̇ + ĝ adds (eq. 2)."""

    gravity: bool = True  # add the model's gravity torque ĝ
    coriolis: bool = True  # add the model's Coriolis and centrifugal torque Ĉq̇
    # [N m s/rad] viscous joint friction the controller knows and compensates (ĥ += b q̇)
    joint_damping: NonNegative | list[NonNegative] = 0.0


class ModelErrorConfig(Strict):
    """Perturbation of the controller's model (not the plant): scales of link masses and
    inertias, to study model error."""

    # the controller's link masses times this (the plant keeps the model's)
    mass_scale: Positive = 1.0
    inertia_scale: Positive = 1.0  # the controller's link inertias times this


class ExternalTorqueConfig(Strict):
    """Keep the measured external torque out of the top ``compensate_levels`` levels
    (``hqp.runtime.disturbance``); ``observer_gain`` K_O [1/s] is the estimate's bandwidth."""

    # how many levels from the top the external torque is kept out of
    compensate_levels: Annotated[int, Field(ge=1)]
    observer_gain: Positive = 200.0  # K_O [1/s], the estimate's bandwidth
    # observer: the momentum observer on q̇, the model and the commanded torque (what a robot
    # has); sensor: the simulator's contact torque, low-passed (an ideal sensor)
    estimator: Literal["observer", "sensor"] = "observer"
    # the torque the momentum observer integrates: ``commanded``, the controller's own last
    # command; ``reported``, the torque the drives report having applied over the last period
    # (FRI and libfranka echo it with the measurements), which a command latency or a lost
    # packet makes differ from the command: then the tick needs ``tau_applied``
    observer_torque: Literal["commanded", "reported"] = "commanded"


class JointLimitsConfig(Strict):
    """The joints' position and velocity limits as bounds on each step's acceleration
    (``hqp.solvers.joint_limits``): the cascade keeps them in every level; the projector by
    saturation, or leaves them to a ``joint_limit_avoidance`` task in the stack (``projector``)."""

    position_margin_deg: NonNegative = 2.0  # [deg] inside each end of the range
    velocity_margin: Annotated[float, Field(ge=0.0, lt=1.0)] = 0.1  # keep |q̇| ≤ (1 − m) v_max
    # [deg/s²] the deceleration a joint is assumed to have when it must stop before its limit
    deceleration_deg_s2: Positive = 500.0
    # how the projector keeps them: ``task``, not itself (a joint_limit_avoidance task in the
    # stack may stand in); ``saturation``, a joint that would leave its bounds is held at them
    # as a level above all (saturation in the null space, hqp.solvers.projector)
    projector: Literal["task", "saturation"] = "task"


class QPConfig(Strict):
    # what solves a level's QP where its closed form misses a limit (hqp.solvers.engine):
    # ``proxsuite``, ProxSuite's dense QP (warm-started, its least violation deciding infeasible
    # rows); ``active_set``, the dual active-set method first (a bounded number of exact steps),
    # ProxSuite only where that cannot decide
    engine: Literal["proxsuite", "active_set"] = "proxsuite"
    max_iter: Annotated[int, Field(gt=0)] = 200  # ProxSuite's iteration budget per level and tick
    eps_abs: Positive = 1e-10  # relative to each level's torque scale (see hqp.solvers.cascade)
    # what a level gives up when a limit binds (hqp.solvers.cascade.level_problem): ``torque``, the
    # torque nearest its own in the M⁻¹ metric; ``task``, its task's acceleration last
    objective: Literal["torque", "task"] = "torque"
    task_weight: Positive = 1e-3  # μ of the task objective: the cost of null-space torque


class ControllerConfig(Strict):
    solver: str = "projector"  # a name of hqp.runtime.controller.SOLVERS
    # where the tick runs: "python" (the reference) or "compiled" (hqp._core,
    # hqp/runtime/compiled.py; a controller it does not cover yet runs in Python, with a one-line
    # notice)
    backend: Literal["python", "compiled"] = "compiled"
    # the model terms the controller adds to the hierarchy's torque
    compensation: CompensationConfig = CompensationConfig()
    # singular values below this fraction of the largest count as dependent rows
    rank_tolerance: Annotated[float, Field(gt=0.0, lt=1.0)] = 1e-6
    # a deliberate error of the controller's model (studies of robustness)
    model_error: ModelErrorConfig = ModelErrorConfig()
    qp: QPConfig = QPConfig()  # the cascade's QP settings
    # keep the measured external torque out of the top levels; None: not
    external_torque: ExternalTorqueConfig | None = None
    joint_limits: JointLimitsConfig | None = None  # None: the hierarchy knows no joint limits
    stack: Annotated[list[_stack_entry()], Field(min_length=1)]  # type: ignore[valid-type]

    @field_validator("solver")
    @classmethod
    def _known_solver(cls, solver: str) -> str:
        if solver not in SOLVERS:
            raise ValueError(f"unknown solver {solver!r}; available: {', '.join(SOLVERS)}")
        return solver

    @field_validator("stack")
    @classmethod
    def _unique_names(cls, stack: list) -> list:
        names = [task.name for task in stack]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"task names must be unique, repeated: {', '.join(duplicates)}")
        return stack
