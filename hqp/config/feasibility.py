"""What a scenario asks of the arm at its start that its limits may not give (``hqp check``):
the gravity torque at q0, with the payload, against the torque limits (a problem above the
limit, a warning above GRAVITY_WARNING of it), and the joints a ``joint_limit_avoidance`` level
cannot move because the levels above it fix them (``hqp.runtime.fixed_rows``: its rows for them
are dropped); ``scenario_warnings`` collects the warnings.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from hqp.robots import RobotDescription

if TYPE_CHECKING:
    from hqp.config.scenario import Scenario

#: a joint whose gravity torque at q0 is above this fraction of its torque limit is warned of
GRAVITY_WARNING = 0.9


def gravity_load(scenario: Scenario, robot: RobotDescription) -> tuple[np.ndarray, np.ndarray]:
    """(g(q0) [N m], the torque limit each joint's g(q0) is held against [N m], its sign's):
    the controller's model, payload included (``robot.payload``), at ``robot.q0_deg``."""
    from hqp.config.build import torque_limits

    q0 = np.deg2rad(np.asarray(scenario.robot.q0_deg, dtype=float))
    model = robot.pin_model
    g = pin.computeGeneralizedGravity(model, model.createData(), q0)
    limits = torque_limits(scenario.robot, robot)
    # (τ_c = g holds the arm: a positive g against the upper limit, a negative one the lower)
    limit = np.where(g >= 0.0, limits.upper, -limits.lower)
    return np.asarray(g), np.asarray(limit)


def _line(robot: RobotDescription, j: int, g: np.ndarray, limit: np.ndarray) -> str:
    return (
        f"{robot.joint_names[j]} needs {abs(g[j]):.1f} N m to hold the arm against gravity at "
        f"q0 (payload included), {100 * abs(g[j]) / limit[j]:.0f} % of its limit "
        f"{limit[j]:.1f} N m"
    )


def gravity_problems(scenario: Scenario, robot: RobotDescription) -> list[tuple[str, str]]:
    """(key, message) where a joint's gravity torque at q0 exceeds its torque limit, unless
    ``robot.torque_limits.below_gravity_ok`` says that is intended."""
    if scenario.robot.q0_deg is None or scenario.robot.torque_limits.below_gravity_ok:
        return []
    g, limit = gravity_load(scenario, robot)
    over = [j for j in range(g.size) if abs(g[j]) > limit[j]]
    if not over:
        return []
    lines = "; ".join(_line(robot, j, g, limit) for j in over)
    hint = " (robot.torque_limits.below_gravity_ok: true if intended)"
    return [("robot.torque_limits", lines + hint)]


#: what keeps such a joint in range with the projector too (hqp.solvers.projector.saturate)
SATURATION_HINT = " (joint_limits.projector: saturation holds it at its margin)"


def fixed_joint_warnings(scenario: Scenario, robot: RobotDescription) -> list[str]:
    """Each joint that the tool's pose (the tip's position and the shaft's direction: what the
    RCM and the tool tip hold once inserted) fixes at q0 and that starts inside the zone of a
    ``min_independence`` task (``joint_limit_avoidance``): that task's row for it is dropped
    (``hqp.runtime.fixed_rows``) and cannot move it. Where the tool has no trocar, none."""
    from hqp.config.build import build_controller
    from hqp.core.linalg import AugmentedJacobians
    from hqp.model.state import TOOL_TIP
    from hqp.runtime.fixed_rows import row_independence
    from hqp.tasks import JointLimitAvoidance

    if scenario.scene.trocar is None:
        return []
    # (the projector: a solver that keeps the joint limits itself runs without the avoidance)
    controller = build_controller(scenario, "projector", robot=robot, backend="python")
    tasks = [t for t in controller.tasks if isinstance(t, JointLimitAvoidance)]
    tasks = [t for t in tasks if t.min_independence > 0.0]
    if not tasks:
        return []
    q0 = np.deg2rad(np.asarray(scenario.robot.q0_deg, dtype=float))
    state = controller.state.update(q0, np.zeros(robot.nq))
    J, R = state.frame_jacobian(TOOL_TIP), state.frame_rotation(TOOL_TIP)
    pose = np.vstack([J[:3], R[:, :2].T @ J[3:]])  # the tip's position, the shaft's direction
    rows = AugmentedJacobians([pose, np.eye(robot.nq)], state.M_chol)
    independence = row_independence(np.eye(robot.nq), rows, 1, state.M_chol)
    margin = np.rad2deg(np.minimum(q0 - robot.q_lower, robot.q_upper - q0))
    lines = []
    for task in tasks:
        inside = (q0 <= task.zone_lower) | (q0 >= task.zone_upper)
        lines += [
            f"{robot.joint_names[j]} starts {margin[j]:.1f} deg from its limit, inside the zone "
            f"of {task.name!r}, and the tool's pose fixes it (its row "
            f"{100 * independence[j]:.2g} % independent of the pose's): {task.name!r} drops "
            f"its row and cannot move it{SATURATION_HINT}"
            for j in range(robot.nq)
            if inside[j] and independence[j] < task.min_independence
        ]
    return lines


def scenario_warnings(scenario: Scenario, robot: RobotDescription) -> list[str]:
    """What ``hqp check`` warns of: each joint whose gravity torque at q0 is above
    GRAVITY_WARNING of its limit (above it, where ``below_gravity_ok``); each joint a
    ``joint_limit_avoidance`` level cannot move (``fixed_joint_warnings``)."""
    if scenario.robot.q0_deg is None:
        return []
    g, limit = gravity_load(scenario, robot)
    gravity = [
        _line(robot, j, g, limit) for j in range(g.size) if abs(g[j]) > GRAVITY_WARNING * limit[j]
    ]
    return gravity + fixed_joint_warnings(scenario, robot)
