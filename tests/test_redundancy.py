"""The redundancy task (tasks/redundancy.py): its manipulability gradient against finite
differences of log w of the tool tip's Jacobian (the measure the module says it is, in another
frame and point), its joint-limit torque, its clip and its damping."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import CONFIGS

import hqp
from hqp.config.build import build_controller
from hqp.tasks.redundancy import EPSILON, limit_torque, log_manipulability_gradient


def _log_w(model, data, frame: int, q: np.ndarray, reference) -> float:
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    J = pin.getFrameJacobian(model, data, frame, reference)
    return 0.5 * np.log(np.linalg.det(J @ J.T))


@pytest.mark.parametrize("config", ["paper.yaml", "panda_rcm.yaml"])
def test_the_gradient_is_that_of_log_w_of_the_tool_tips_jacobian(config):
    """∇ log w from the spatial Jacobian (the motion cross products) equals the central
    difference of log √det(J Jᵀ) of the tool tip's Jacobian in its own frame and in the
    world-aligned one, to 2e-5 of its size (the difference's own error near a singularity,
    where the gradient reaches 200 /rad), at random states of both robots."""
    robot = hqp.build_robot(hqp.load_scenario(CONFIGS / config).robot)
    model = robot.pin_model
    data, frame = model.createData(), model.getFrameId("tool_tip")
    rng = np.random.default_rng(4)
    h, checked = 1e-6, 0
    for _ in range(20):
        q = rng.uniform(robot.q_lower, robot.q_upper)
        pin.computeJointJacobians(model, data, q)
        grad = log_manipulability_gradient(data.J.copy())
        for reference in (pin.LOCAL, pin.LOCAL_WORLD_ALIGNED):
            fd = np.array([
                (_log_w(model, data, frame, q + h * e, reference)
                 - _log_w(model, data, frame, q - h * e, reference)) / (2 * h)
                for e in np.eye(model.nv)
            ])  # fmt: skip
            assert np.abs(grad - fd).max() <= 2e-5 * max(1.0, np.abs(fd).max()), (q, grad, fd)
            checked += 1
    assert checked == 40


def test_the_gradient_pushes_away_from_the_elbows_singularity():
    """On the iiwa, A4 = 0 straightens the elbow (w = 0): near it, ∇ log w points A4 away."""
    robot = hqp.build_robot(hqp.load_scenario(CONFIGS / "paper.yaml").robot)
    model, data = robot.pin_model, robot.pin_model.createData()
    for a4 in (0.05, -0.05):
        q = np.deg2rad([15.2, 31.9, 50.5, 0.0, -127.3, 49.0, 0.0])
        q[3] = a4
        pin.computeJointJacobians(model, data, q)
        grad = log_manipulability_gradient(data.J.copy())
        assert np.sign(grad[3]) == np.sign(a4) and abs(grad[3]) > 10.0, grad
    # at the singularity itself the regularised gradient stays finite
    q[3] = 0.0
    pin.computeJointJacobians(model, data, q)
    assert np.all(np.isfinite(log_manipulability_gradient(data.J.copy(), EPSILON)))


def test_the_limit_torque_is_zero_between_the_zones_and_k_l_at_the_margin():
    lower, upper = np.array([-1.0]), np.array([1.0])
    zone, k = 0.5, 8.0
    at = lambda q: float(limit_torque(np.array([q]), lower, upper, zone, k)[0])  # noqa: E731
    assert at(0.0) == at(0.99) == at(-0.99) == 0.0
    assert at(1.5) == pytest.approx(-k) and at(-1.5) == pytest.approx(k)
    assert at(1.25) == pytest.approx(-k / 2) and at(1.0 + 1e-9) == pytest.approx(0.0, abs=1e-7)


def test_the_term_is_the_clipped_gradient_torque_less_the_damping(paper_scenario):
    data = paper_scenario.model_dump()
    data["controller"]["stack"][2] = {
        "name": "redundancy", "type": "redundancy", "manipulability_gain": 50.0,
        "limit_gain": 20.0, "zone_deg": 40.0, "max_torque": 3.0, "damping_ratio": 10.0,
    }  # fmt: skip
    scenario = hqp.parse_scenario(data, "paper with the redundancy task")
    controller = build_controller(scenario, backend="python")
    task = controller.tasks[2]
    rng = np.random.default_rng(7)
    robot = hqp.build_robot(scenario.robot)
    clipped = 0
    for _ in range(20):
        q = rng.uniform(robot.q_lower, robot.q_upper)
        v = rng.uniform(-0.5, 0.5, robot.nq)
        out = controller.compute(1.0, q, v)
        state = controller.state
        term = out.terms[2]
        np.testing.assert_array_equal(term.J, np.eye(robot.nq))
        torque = term.F + 10.0 * (state.M @ v)
        assert np.abs(torque).max() <= 3.0 + 1e-12
        clipped += int(np.isclose(np.abs(torque), 3.0).any())
        np.testing.assert_allclose(torque, task.gradient_torque(state), atol=1e-12)
    assert clipped > 5


def test_the_gradient_torque_starts_at_t_start_and_ramps_up(paper_scenario):
    data = paper_scenario.model_dump()
    data["controller"]["stack"][2] = {
        "name": "redundancy", "type": "redundancy", "manipulability_gain": 5.0,
        "limit_gain": 20.0, "zone_deg": 40.0, "damping_ratio": 10.0, "t_start": 2.0, "ramp": 0.5,
    }  # fmt: skip
    scenario = hqp.parse_scenario(data, "paper with a late redundancy task")
    controller = build_controller(scenario, backend="python")
    robot = hqp.build_robot(scenario.robot)
    q = np.random.default_rng(3).uniform(robot.q_lower, robot.q_upper)
    v = np.full(robot.nq, 0.2)
    forces = {}
    for t in (1.9, 2.25, 2.6):
        out = controller.compute(t, q, v)
        forces[t] = out.terms[2].F + 10.0 * (controller.state.M @ v)  # (the gradient part)
    gradient = controller.tasks[2].gradient_torque(controller.state)
    assert np.abs(gradient).max() > 0.1
    np.testing.assert_array_equal(forces[1.9], 0.0)
    np.testing.assert_allclose(forces[2.25], 0.5 * gradient, atol=1e-12)
    np.testing.assert_allclose(forces[2.6], gradient, atol=1e-12)
