"""What a scenario asks of the arm at its start that its limits may not give (``hqp check``):
the gravity torque at q0, with the payload, against the torque limits (a problem above the
limit, a warning above GRAVITY_WARNING of it); ``scenario_warnings`` collects the warnings.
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


def scenario_warnings(scenario: Scenario, robot: RobotDescription) -> list[str]:
    """What ``hqp check`` warns of: each joint whose gravity torque at q0 is above
    GRAVITY_WARNING of its limit (above it, where ``below_gravity_ok``)."""
    if scenario.robot.q0_deg is None:
        return []
    g, limit = gravity_load(scenario, robot)
    return [
        _line(robot, j, g, limit) for j in range(g.size) if abs(g[j]) > GRAVITY_WARNING * limit[j]
    ]
