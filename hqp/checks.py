"""The checks of a scenario that need its robot (``hqp.config`` runs them after the schema):
sizes of per-joint lists, q0 within the joint limits, each task's own checks (``Task.check``:
frames, gain sizes), the trocar within reach, the events' links and times.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from robots import RobotDescription, RobotError, available_robots, load_robot
from tasks import TASK_TYPES

from .errors import ConfigError

if TYPE_CHECKING:
    from .config import RobotConfig, Scenario

#: (key path, message) of one problem with a scenario
Problem = tuple[str, str]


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


def reach_sphere(robot: RobotDescription) -> tuple[np.ndarray, float]:
    """Centre (the A2 joint origin, W) [m] and radius [m] of a sphere that holds every tool-tip
    position: the distance from A2 to the tool tip with the arm stretched (q = 0)."""
    model = robot.pin_model
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    shoulder = data.oMi[2].translation.copy()
    tip = data.oMf[model.getFrameId("tool_tip")].translation
    return shoulder, float(np.linalg.norm(tip - shoulder))


def check_against_robot(scenario: Scenario, source: str) -> None:
    """The checks that need the robot: sizes of per-joint lists, q0 in range, each task's own
    checks (``Task.check``: frames, gain sizes), the trocar, the events; one ``ConfigError``
    naming every problem."""
    rc = scenario.robot
    if rc.model not in available_robots():
        message = f"unknown robot {rc.model!r}; available: {', '.join(available_robots())}"
        raise ConfigError(source, [("robot.model", message)])
    try:
        robot = build_robot(rc)
    except RobotError as error:
        raise ConfigError(source, [("robot", str(error))]) from None
    problems = [
        *_robot_problems(scenario, robot),
        *_stack_problems(scenario, robot),
        *_scene_problems(scenario, robot),
    ]
    if problems:
        raise ConfigError(source, problems)


def _robot_problems(scenario: Scenario, robot: RobotDescription) -> list[Problem]:
    rc, n = scenario.robot, robot.nq
    problems: list[Problem] = []
    if len(rc.q0_deg) != n:
        problems.append(("robot.q0_deg", f"expected {n} joint angles [deg], got {len(rc.q0_deg)}"))
    else:
        q0 = np.deg2rad(rc.q0_deg)
        outside = [
            f"{robot.joint_names[i]} = {rc.q0_deg[i]:g} deg not in "
            f"[{np.rad2deg(robot.q_lower[i]):g}, {np.rad2deg(robot.q_upper[i]):g}]"
            for i in range(n)
            if not robot.q_lower[i] <= q0[i] <= robot.q_upper[i]
        ]
        if outside:
            problems.append(("robot.q0_deg", "outside the joint limits: " + "; ".join(outside)))
    if rc.qdot0_deg_s is not None and len(rc.qdot0_deg_s) != n:
        problems.append(
            ("robot.qdot0_deg_s", f"expected {n} joint velocities, got {len(rc.qdot0_deg_s)}")
        )
    per_joint: list[tuple[str, Any, str]] = [
        ("robot.armature", rc.armature, f"expected one value or {n}, got"),
        ("controller.compensation.joint_damping", scenario.controller.compensation.joint_damping,
         f"expected one value or {n}, got"),
        ("robot.joint_damping", rc.joint_damping, f"expected one value or {n}, got"),
        ("robot.torque_limits.per_joint", rc.torque_limits.per_joint,
         f"expected {n} limits [N m], got"),
    ]  # fmt: skip
    joint_limits = scenario.controller.joint_limits
    if joint_limits is not None:
        margin = np.deg2rad(joint_limits.position_margin_deg)
        narrow = [
            name
            for name, lo, hi in zip(robot.joint_names, robot.q_lower, robot.q_upper, strict=True)
            if hi - lo <= 2.0 * margin
        ]
        if narrow:
            problems.append(
                (
                    "controller.joint_limits.position_margin_deg",
                    f"leaves no range for joints {', '.join(narrow)}",
                )
            )
    for path, value, expected in per_joint:
        if isinstance(value, list) and len(value) != n:
            problems.append((path, f"{expected} {len(value)}"))
    return problems


def _stack_problems(scenario: Scenario, robot: RobotDescription) -> list[Problem]:
    """Each task's own checks, with the entry's key path in front; the external compensation."""
    stack = scenario.controller.stack
    problems = [
        (f"controller.stack[{i}].{path}", message)
        for i, task in enumerate(stack)
        for path, message in TASK_TYPES[task.type].check(task, robot)
    ]
    external = scenario.controller.external_torque
    if external is not None and external.compensate_levels >= len(stack):
        problems.append(
            (
                "controller.external_torque.compensate_levels",
                f"must be below the number of levels ({len(stack)}): the "
                "lowest level has to absorb the collision",
            )
        )
    return problems


def _scene_problems(scenario: Scenario, robot: RobotDescription) -> list[Problem]:
    """The trocar (given where a task needs it, within reach) and the events."""
    problems: list[Problem] = []
    trocar = scenario.scene.trocar
    if trocar is None and any(TASK_TYPES[t.type].needs_trocar for t in scenario.controller.stack):
        problems.append(
            ("scene.trocar", "the stack has an RCM task: give the trocar point [x, y, z] in m")
        )
    if trocar is not None:
        shoulder, reach = reach_sphere(robot)
        distance = float(np.linalg.norm(np.asarray(trocar) - shoulder))
        if distance > reach:
            problems.append(
                (
                    "scene.trocar",
                    f"out of reach: {distance:.3f} m from the shoulder (A2); "
                    f"the arm with its tool reaches {reach:.3f} m",
                )
            )
    for i, event in enumerate(scenario.events):
        if event.link not in robot.link_names:
            problems.append(
                (
                    f"events[{i}].link",
                    f"unknown link {event.link!r}; available: {', '.join(robot.link_names)}",
                )
            )
        if event.t_start >= scenario.simulation.duration:
            problems.append((f"events[{i}].t_start", "starts after the end of the simulation"))
    return problems
