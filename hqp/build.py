"""From a validated scenario to the objects that run it: robot, controller model, controller."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from robots import RobotDescription, load_robot
from tasks import TASK_TYPES

from .config import ModelErrorConfig, RobotConfig, Scenario
from .controller import Controller, JointRanges, solver_class
from .disturbance import ExternalTorqueCompensation
from .errors import ConfigError
from .solver import TorqueLimits
from .state import FLANGE, TOOL_TIP, RobotState


def build_robot(rc: RobotConfig) -> RobotDescription:
    """The robot of a scenario: base placement, tool and armature applied to both models."""
    return load_robot(
        rc.model,
        base_position=tuple(rc.base.position),
        base_rpy_deg=tuple(rc.base.rpy_deg),
        tool_length=rc.tool.length,
        tool_radius=rc.tool.radius,
        armature=rc.armature,
    )


def torque_limits(rc: RobotConfig, robot: RobotDescription) -> TorqueLimits:
    """The box on τ_c: the data sheet's limits, or ``per_joint``, times ``scale`` [N m]."""
    base = (
        robot.torque_limits
        if rc.torque_limits.per_joint is None
        else np.array(rc.torque_limits.per_joint)
    )
    limit = rc.torque_limits.scale * base
    return TorqueLimits(-limit, limit)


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
    """q(0) [rad] and q̇(0) [rad/s] of the scenario."""
    q0 = np.deg2rad(scenario.robot.q0_deg)
    v0 = np.deg2rad(scenario.robot.qdot0_deg_s) if scenario.robot.qdot0_deg_s else np.zeros_like(q0)
    return q0, v0


def build_controller(
    scenario: Scenario, solver: str | None = None, robot: RobotDescription | None = None
) -> Controller:
    """The scenario's controller; ``solver`` overrides ``controller.solver``."""
    cc = scenario.controller
    robot = robot or build_robot(scenario.robot)
    model = controller_model(robot, cc.model_error)
    frames = [TOOL_TIP, FLANGE, *[getattr(t, "frame", TOOL_TIP) for t in cc.stack]]
    trocar = None if scenario.scene.trocar is None else np.array(scenario.scene.trocar)
    state = RobotState(model, frames, tool_length=robot.tool_length, trocar=trocar)
    state.update(*initial_state(scenario))
    tasks = []
    for i, task_config in enumerate(cc.stack):
        try:
            tasks.append(TASK_TYPES[task_config.type](task_config, state))
        except ValueError as error:
            raise ConfigError("<scenario>", [(f"controller.stack[{i}]", str(error))]) from None
    limits = torque_limits(scenario.robot, robot)
    name = solver or cc.solver
    cls = solver_class(name)
    options = {"rank_tol": cc.rank_tolerance}
    if name == "cascade_qp":
        options.update(max_iter=cc.qp.max_iter, eps_abs=cc.qp.eps_abs)
    solver_obj = cls([t.dim for t in tasks], limits, **options)
    external = None
    if cc.external_torque is not None:
        external = ExternalTorqueCompensation(
            cc.external_torque.compensate_levels,
            cc.external_torque.observer_gain,
            scenario.simulation.control_period,
            cc.rank_tolerance,
            cc.external_torque.estimator,
        )
    gravity, coriolis = cc.compensation.gravity, cc.compensation.coriolis
    # the measurements the controller accepts: within the joint and velocity limits (with a margin)
    ranges = JointRanges(
        tuple(robot.joint_names), robot.q_lower, robot.q_upper, robot.velocity_limits
    )
    controller = Controller(
        state, tasks, solver_obj, limits, gravity, coriolis, external, cc.rank_tolerance, ranges
    )
    friction = np.broadcast_to(np.asarray(cc.compensation.joint_damping, float), (robot.nq,))
    if np.any(friction > 0):
        controller.friction = friction.copy()
    return controller


def reach_sphere(robot: RobotDescription) -> tuple[np.ndarray, float]:
    """Centre (the A2 joint origin, W) [m] and radius [m] of a sphere that holds every tool-tip
    position: the distance from A2 to the tool tip with the arm stretched (q = 0)."""
    model = robot.pin_model
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    shoulder = data.oMi[2].translation.copy()
    tip = data.oMf[model.getFrameId(TOOL_TIP)].translation
    return shoulder, float(np.linalg.norm(tip - shoulder))
