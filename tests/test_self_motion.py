"""The self-motion at a tool pose (hqp.apps.sweep.self_motion) and ``hqp sweep --elbow``: every
posture of the curve keeps the tool tip's pose and the joint limits, the elbow angle spans the
curve, and a sweep run starts where its drawn elbow angle says."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from conftest import CONFIGS

import hqp
from hqp.apps.sweep import Perturbations, make_variants
from hqp.apps.sweep.self_motion import IK_MARGIN, elbow_angle, posture_at, self_motion
from hqp.config.build import initial_state
from hqp.model.state import TOOL_TIP


def _tip(robot, q):
    model = robot.pin_model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[model.getFrameId(TOOL_TIP)].copy()


def test_the_curve_keeps_the_tool_pose_within_the_limits_and_spans_the_elbow():
    scenario = hqp.load_scenario(CONFIGS / "lateral.yaml")
    robot = hqp.build_robot(scenario.robot)
    q0, _ = initial_state(scenario)
    curve = self_motion(robot, q0)
    start = _tip(robot, q0)
    angles = np.array([psi for psi, _ in curve])
    assert len(curve) > 100 and np.all(np.diff(angles) >= 0.0)
    assert angles[-1] - angles[0] > math.radians(60.0)  # (lateral.yaml: -133 to -7 deg)
    for psi, q in curve[:: len(curve) // 25]:
        error = pin.log6(_tip(robot, q).actInv(start)).vector
        assert np.abs(error).max() < 1e-7
        assert np.all(q >= robot.q_lower + IK_MARGIN - 1e-12)
        assert np.all(q <= robot.q_upper - IK_MARGIN + 1e-12)
        assert elbow_angle(robot, q) == psi
    # the ends are where a joint reaches its margin or the pose cannot be kept further
    assert posture_at(curve, angles[0] - 1.0) is not None


def test_a_sweep_with_elbow_starts_each_run_at_its_drawn_elbow_angle():
    scenario = hqp.load_scenario(CONFIGS / "lateral.yaml")
    robot = hqp.build_robot(scenario.robot)
    plain = make_variants(scenario, 6, seed=3)
    drawn = make_variants(scenario, 6, seed=3, perturbations=Perturbations(elbow=True))
    psis = []
    for a, b in zip(plain, drawn, strict=True):
        # every other draw is the same: the elbow is drawn last
        assert {k: v for k, v in b.parameters.items() if not k.startswith("elbow")} == a.parameters
        p = b.parameters
        assert p["elbow_min_deg"] <= p["elbow_deg"] <= p["elbow_max_deg"]
        q = np.deg2rad(b.scenario.robot.q0_deg)
        assert math.degrees(elbow_angle(robot, q)) == pytest.approx(p["elbow_deg"], abs=1e-9)
        np.testing.assert_allclose(_tip(robot, q).translation,
                                   _tip(robot, np.deg2rad(a.scenario.robot.q0_deg)).translation,
                                   atol=1e-7)  # fmt: skip
        psis.append(p["elbow_deg"])
    assert max(psis) - min(psis) > 20.0  # (spread over the range, not all at q0's)
