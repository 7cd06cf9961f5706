"""From a validated scenario to the objects that run it: the controller's model and state, the
tasks, the solver (``hqp.solvers.registry.build_solver``), the compensation, the controller."""

from __future__ import annotations

import sys

import numpy as np
import pinocchio as pin

from hqp.config.scenario import (
    ControllerConfig,
    ModelErrorConfig,
    RobotConfig,
    Scenario,
    build_robot,
)
from hqp.core.contract import Solver, SolverOptions, TorqueLimits
from hqp.core.errors import ConfigError, TaskError
from hqp.model.state import FLANGE, TOOL_TIP, RobotState
from hqp.robots import RobotDescription
from hqp.runtime.controller import Controller, JointRanges
from hqp.runtime.disturbance import ExternalTorqueCompensation
from hqp.solvers.joint_limits import JointLimits
from hqp.solvers.projector import ProjectorOptions
from hqp.solvers.registry import build_solver
from hqp.tasks import TASK_TYPES, Task

__all__ = [
    "build_controller",
    "build_robot",
    "controller_model",
    "initial_state",
    "joint_limits",
    "solver_from_config",
    "solver_options",
    "torque_limits",
]


def torque_limits(rc: RobotConfig, robot: RobotDescription) -> TorqueLimits:
    """The box on τ_c: the data sheet's limits, or ``per_joint``, times ``scale`` [N m]."""
    per_joint = rc.torque_limits.per_joint
    base = robot.torque_limits if per_joint is None else np.array(per_joint)
    limit = rc.torque_limits.scale * base
    return TorqueLimits(-limit, limit)


def solver_options(name: str, cc: ControllerConfig) -> SolverOptions:
    """Solver ``name``'s own options, from the scenario's ``controller`` section: the rank
    tolerance, and for the cascade its ``qp`` section."""
    if name == "cascade_qp":
        from hqp.solvers.cascade import CascadeOptions  # (imports ProxSuite: only for it)

        qp = cc.qp
        return CascadeOptions(
            rank_tol=cc.rank_tolerance,
            max_iter=qp.max_iter,
            eps_abs=qp.eps_abs,
            task_weight=qp.task_weight if qp.objective == "task" else None,
            qp_engine=qp.engine,
        )
    saturation = cc.joint_limits is not None and cc.joint_limits.projector == "saturation"
    return ProjectorOptions(rank_tol=cc.rank_tolerance, saturation=saturation)


def solver_from_config(name: str, dims: list[int], cc: ControllerConfig) -> Solver:
    """Solver ``name`` for levels of dimensions ``dims`` with the options of ``cc``."""
    return build_solver(name, dims, solver_options(name, cc))


def controller_model(robot: RobotDescription, error: ModelErrorConfig) -> pin.Model:
    """The controller's copy of the robot's model, with link masses and inertias scaled."""
    model = pin.Model(robot.pin_model)
    if error.mass_scale == 1.0 and error.inertia_scale == 1.0:
        return model
    for i in range(1, model.njoints):
        inertia = model.inertias[i]
        model.inertias[i] = pin.Inertia(
            error.mass_scale * inertia.mass, inertia.lever, error.inertia_scale * inertia.inertia
        )
    return model


def initial_state(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """q(0) [rad] and q̇(0) [rad/s] of the scenario (``parse_scenario`` solves
    ``robot.initial_tool`` into ``robot.q0_deg``)."""
    if scenario.robot.q0_deg is None:
        raise ConfigError("<scenario>", [("robot.q0_deg", "not set: load it with parse_scenario")])
    q0 = np.deg2rad(scenario.robot.q0_deg)
    v0 = np.deg2rad(scenario.robot.qdot0_deg_s) if scenario.robot.qdot0_deg_s else np.zeros_like(q0)
    return q0, v0


def joint_limits(scenario: Scenario, robot: RobotDescription) -> JointLimits | None:
    """The ranges the hierarchy keeps (``controller.joint_limits``, margins applied), or None."""
    jc = scenario.controller.joint_limits
    if jc is None:
        return None
    margin = np.deg2rad(jc.position_margin_deg)
    n = robot.nq
    return JointLimits(
        robot.q_lower + margin,
        robot.q_upper - margin,
        (1.0 - jc.velocity_margin) * robot.velocity_limits,
        np.full(n, np.deg2rad(jc.deceleration_deg_s2)),
        scenario.simulation.control_period,
    )


def build_tasks(scenario: Scenario, state: RobotState, hard_limits: bool = False) -> list[Task]:
    """The stack's tasks, from the state at q0 (references that start where the robot is).
    ``hard_limits``: the solver keeps the joint limits itself; the tasks that only stand in for
    them (``joint_limit_avoidance``) are left out."""
    tasks = []
    for i, config in enumerate(scenario.controller.stack):
        if hard_limits and TASK_TYPES[config.type].stands_in_for_joint_limits:
            continue
        try:
            tasks.append(TASK_TYPES[config.type](config, state))
        except TaskError as error:
            raise ConfigError("<scenario>", [(f"controller.stack[{i}]", str(error))]) from None
    return tasks


def build_controller(
    scenario: Scenario,
    solver: str | None = None,
    robot: RobotDescription | None = None,
    backend: str | None = None,
) -> Controller:
    """The scenario's controller; ``solver`` overrides ``controller.solver``, ``backend``
    ``controller.backend``."""
    cc = scenario.controller
    robot = robot or build_robot(scenario.robot)
    model = controller_model(robot, cc.model_error)
    frames = [TOOL_TIP, FLANGE, *[getattr(t, "frame", TOOL_TIP) for t in cc.stack]]
    trocar = None if scenario.scene.trocar is None else np.array(scenario.scene.trocar)
    state = RobotState(model, frames, tool_length=robot.tool_length, trocar=trocar)
    state.update(*initial_state(scenario))
    name = solver or cc.solver
    options = solver_options(name, cc)
    hard_limits = cc.joint_limits is not None and options.keeps_joint_limits
    tasks = build_tasks(scenario, state, hard_limits)
    limits = torque_limits(scenario.robot, robot)
    solver_obj = build_solver(name, [t.dim for t in tasks], options)
    external = None
    if cc.external_torque is not None:
        external = ExternalTorqueCompensation(
            cc.external_torque.compensate_levels,
            cc.external_torque.observer_gain,
            scenario.simulation.control_period,
            cc.external_torque.estimator,
            cc.external_torque.observer_torque,
        )
    # the measurements the controller accepts: within the joint and velocity limits (with a margin)
    ranges = JointRanges(
        tuple(robot.joint_names),
        robot.q_lower,
        robot.q_upper,
        robot.velocity_limits,
        torque=robot.torque_limits,
    )
    friction = np.broadcast_to(np.asarray(cc.compensation.joint_damping, float), (robot.nq,))
    controller = Controller(
        state,
        tasks,
        solver_obj,
        limits,
        cc.compensation.gravity,
        cc.compensation.coriolis,
        external,
        ranges,
        friction.copy() if np.any(friction > 0) else None,
        joint_limits(scenario, robot),
    )
    if (backend or cc.backend) == "compiled":
        use_compiled(controller)
    return controller


#: the notices already given in this process (one line each, not one per run of a sweep)
_NOTICES: set[str] = set()


def use_compiled(controller: Controller) -> None:
    """Run ``controller``'s tick compiled if ``hqp.runtime.compiled`` covers it; else say why, once,
    in one line on stderr, and leave it in Python."""
    from hqp.runtime.compiled import CompiledTick, unsupported

    reason = unsupported(controller)
    if reason is None:
        controller.compiled = CompiledTick(controller)
    elif reason not in _NOTICES:
        _NOTICES.add(reason)
        print(f"hqp: the tick runs in Python: {reason}", file=sys.stderr)
