"""The checks of a scenario that need its robot (``hqp.config.scenario`` runs them after the
schema): sizes of per-joint lists, q0 within the joint limits, each task's own checks
(``Task.check``: frames, gain sizes), the trocar within reach, the events' links and times, the
gravity torque at q0 within the torque limits (``hqp.config.feasibility``).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hqp.config.feasibility import gravity_problems
from hqp.config.ik import arm_reach, shaft_offset, solve_tool_pose
from hqp.core.errors import ConfigError
from hqp.robots import RobotDescription, RobotError, is_robot_name, load_robot
from hqp.tasks import TASK_TYPES

if TYPE_CHECKING:
    from hqp.config.scenario import RobotConfig, Scenario

#: (key path, message) of one problem with a scenario
Problem = tuple[str, str]


def build_robot(rc: RobotConfig) -> RobotDescription:
    """The robot of a scenario: base placement, tool, armature and payload applied to both
    models."""
    return load_robot(
        rc.model,
        base_position=tuple(rc.base.position),
        base_rpy_deg=tuple(rc.base.rpy_deg),
        tool_length=rc.tool.length,
        tool_radius=rc.tool.radius,
        armature=rc.armature,
        payload=None if rc.payload is None else rc.payload.payload(),
    )


#: the key path of each ``load_robot`` argument (a RobotError's ``argument``; None: the model)
_ROBOT_KEYS = {
    None: "robot.model",
    "base_position": "robot.base.position",
    "base_rpy_deg": "robot.base.rpy_deg",
    "tool_length": "robot.tool.length",
    "tool_radius": "robot.tool.radius",
    "armature": "robot.armature",
    "payload": "robot.payload",
}


def robot_or_config_error(rc: RobotConfig, source: str) -> RobotDescription:
    """``build_robot(rc)``, a RobotError turned into a ConfigError at its key path."""
    try:
        return build_robot(rc)
    except RobotError as error:
        raise ConfigError(
            source, [(_ROBOT_KEYS.get(error.argument, "robot"), str(error))]
        ) from None


def resolve_model_path(scenario: Scenario, base_dir: str | Path | None) -> Scenario:
    """The scenario with a robot given by a relative path made absolute against ``base_dir``
    (the scenario file's folder; None: the current directory). A name of ``robots/`` stays."""
    model = scenario.robot.model
    if is_robot_name(model):
        return scenario
    path = Path(model).expanduser()
    if not path.is_absolute():
        path = Path(base_dir if base_dir is not None else Path.cwd()) / path
    robot = scenario.robot.model_copy(update={"model": str(path.resolve())})
    return scenario.model_copy(update={"robot": robot})


def reach_sphere(robot: RobotDescription) -> tuple[np.ndarray, float]:
    """Centre (the shoulder: the second joint's origin, W) [m] and radius [m] of a sphere that
    holds every tool-tip position within the joint ranges (``hqp.config.ik.arm_reach``)."""
    return arm_reach(robot.pin_model)


#: [m] the largest distance of the shaft from the trocar at q0 a scenario may start with, unless
#: ``scene.initial_offset_ok`` (the paper's start is 0.33 mm off)
INITIAL_OFFSET_LIMIT_M = 1e-3


def resolve_initial_tool(scenario: Scenario, source: str) -> Scenario:
    """The scenario with ``robot.initial_tool`` solved into ``robot.q0_deg`` (``hqp.config.ik``)."""
    rc = scenario.robot
    tool = rc.initial_tool
    if tool is None:
        return scenario
    where = "robot.initial_tool"
    robot = robot_or_config_error(rc, source)
    if len(tool.seed_deg) != robot.nq:
        message = f"expected {robot.nq} joint angles [deg], got {len(tool.seed_deg)}"
        raise ConfigError(source, [(f"{where}.seed_deg", message)])
    tip = np.asarray(tool.tip, dtype=float)
    axis = None if tool.axis is None else np.asarray(tool.axis, dtype=float)
    if axis is None:
        trocar = scenario.scene.trocar
        if trocar is None or np.linalg.norm(tip - np.asarray(trocar)) < 1e-6:
            message = "give the shaft's axis (there is no trocar, or the tip is at it)"
            raise ConfigError(source, [(f"{where}.axis", message)])
        axis = tip - np.asarray(trocar)
    if np.linalg.norm(axis) < 1e-9:
        raise ConfigError(source, [(f"{where}.axis", "must be a non-zero vector")])
    q = solve_tool_pose(robot.pin_model, tip, axis, np.deg2rad(tool.seed_deg))
    if q is None:
        message = (
            f"no posture within the joint limits (less 2 deg) puts the tool tip at {tool.tip} "
            f"with the shaft along {[round(float(x), 4) for x in axis]} near seed_deg"
        )
        raise ConfigError(source, [(where, message)])
    robot_config = rc.model_copy(
        update={"q0_deg": [float(x) for x in np.rad2deg(q)], "initial_tool": None}
    )
    return scenario.model_copy(update={"robot": robot_config})


def check_against_robot(scenario: Scenario, source: str) -> None:
    """The checks that need the robot: sizes of per-joint lists, q0 in range, each task's own
    checks (``Task.check``: frames, gain sizes), the trocar, the events; one ``ConfigError``
    naming every problem."""
    robot = robot_or_config_error(scenario.robot, source)
    problems = [
        *_robot_problems(scenario, robot),
        *_stack_problems(scenario, robot),
        *_scene_problems(scenario, robot),
    ]
    if not problems:  # (only where q0 and the trocar are fine: one message per cause)
        problems = _initial_offset_problems(scenario, robot) + gravity_problems(scenario, robot)
    if problems:
        raise ConfigError(source, problems)


def _robot_problems(scenario: Scenario, robot: RobotDescription) -> list[Problem]:
    rc, n = scenario.robot, robot.nq
    problems: list[Problem] = []
    if rc.q0_deg is None:  # (parse_scenario has solved initial_tool into it)
        problems.append(("robot.q0_deg", "required key is missing (or give robot.initial_tool)"))
    elif len(rc.q0_deg) != n:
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
        ("simulation.plant.coulomb_friction", scenario.simulation.plant.coulomb_friction,
         f"expected one value or {n}, got"),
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
    return problems + _payload_problems(scenario)


def _payload_problems(scenario: Scenario) -> list[Problem]:
    """A plant whose payload (robot.payload + simulation.plant.payload_error) has a negative
    mass."""
    nominal = scenario.robot.payload
    error = scenario.simulation.plant.payload_error
    mass = (0.0 if nominal is None else nominal.mass) + error.mass
    if mass >= 0.0:
        return []
    known = "no robot.payload" if nominal is None else f"robot.payload.mass {nominal.mass:g} kg"
    message = (
        f"the plant's payload would have a negative mass: {known} + {error.mass:g} kg = {mass:g} kg"
    )
    return [("simulation.plant.payload_error.mass", message)]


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


def _initial_offset_problems(scenario: Scenario, robot: RobotDescription) -> list[Problem]:
    """A shaft that starts more than INITIAL_OFFSET_LIMIT_M from the trocar, with an RCM task."""
    trocar, q0 = scenario.scene.trocar, scenario.robot.q0_deg
    rcm = any(TASK_TYPES[t.type].needs_trocar for t in scenario.controller.stack)
    if trocar is None or q0 is None or not rcm or scenario.scene.initial_offset_ok:
        return []
    offset = shaft_offset(robot.pin_model, np.deg2rad(q0), np.asarray(trocar, dtype=float))
    if offset <= INITIAL_OFFSET_LIMIT_M:
        return []
    message = (
        f"the shaft passes {1e3 * offset:.1f} mm from the trocar at q0 (more than "
        f"{1e3 * INITIAL_OFFSET_LIMIT_M:g} mm): give q0 as robot.initial_tool, or set "
        "scene.initial_offset_ok: true if the offset is intended"
    )
    return [("scene.trocar", message)]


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
                    f"out of reach: {distance:.3f} m from the shoulder ({robot.joint_names[1]}); "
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
        elif event.link not in robot.collision_geoms:
            links = ", ".join(robot.collision_geoms) or "none"
            problems.append(
                (
                    f"events[{i}].link",
                    f"link {event.link!r} has no collision geometry for an event (a capsule, "
                    f"cylinder or sphere; see collision_geoms in the robot's robot.yaml); links "
                    f"with one: {links}",
                )
            )
    problems += event_window_problems(scenario, scenario.simulation.duration)
    return problems


def event_window_problems(
    scenario: Scenario, duration: float, key: str | None = None
) -> list[Problem]:
    """The collisions that would not start within a run of ``duration`` [s]: a problem for
    each, at its ``events[i].t_start`` (the file's duration) or at ``key`` (an override such as
    ``--duration``). The one rule for both: an event must start before the run ends."""
    problems: list[Problem] = []
    for i, event in enumerate(scenario.events):
        if event.t_start < duration:
            continue
        if key is None:
            problems.append((f"events[{i}].t_start", "starts after the end of the simulation"))
        else:
            problems.append(
                (
                    key,
                    f"{duration:g} s ends before events[{i}] ({event.name} on {event.link}) "
                    f"starts at {event.t_start:g} s: give more than {event.t_start:g} s, or "
                    "move the event in the file",
                )
            )
    return problems
