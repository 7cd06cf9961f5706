"""Virtual fixtures: the inequality tasks' rows and their derivatives, the cascade's inequality
levels (lexicographic, with slack), the projector's activation, and the shipped scenario."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import CONFIGS, random_configuration

import hqp
from hqp.core.contract import Dynamics, LevelStatus, TaskBound, TorqueLimits
from hqp.model.state import TOOL_TIP, RobotState
from hqp.sim.run import simulate
from hqp.solvers.cascade import CascadeQPSolver
from hqp.solvers.projector import ProjectorSolver
from hqp.tasks import PlaneFixture, RcmTolerance, SphereFixture


def _state(robot, q, v, trocar=None):
    st = RobotState(robot.pin_model, (TOOL_TIP, "flange"), robot.tool_length, trocar)
    return st.update(q, v)


def _fixtures(st):
    plane = PlaneFixture(
        PlaneFixture.Config(
            name="plane", type="plane_fixture", point=[0.1, 0.4, 0.0], normal=[0.2, -0.5, 1.0]
        ),
        st,
    )
    sphere = SphereFixture(
        SphereFixture.Config(
            name="ball", type="sphere_fixture", centre=[0.0, 0.4, 0.1], radius=0.3
        ),
        st,
    )
    return plane, sphere


def test_fixture_rows_their_jacobians_and_biases(arm):
    """h, J = ∂h/∂q (central differences) and J̇q̇ = ḧ − J q̈ along q(t) = q + q̇ t + ½ q̈ t²."""
    rng = np.random.default_rng(11)
    eps = 1e-6
    for _ in range(15):
        q = random_configuration(arm, rng)
        v, a = rng.normal(size=7), rng.normal(size=7)
        for k in range(2):
            task = _fixtures(_state(arm, q, v))[k]

            def h_at(x, task=task):
                return task.constraint(_state(arm, x, np.zeros(7)))[0]

            _, J, bias = task.constraint(_state(arm, q, v))
            fd = np.column_stack(
                [(h_at(q + eps * e) - h_at(q - eps * e)) / (2 * eps) for e in np.eye(7)]
            )
            np.testing.assert_allclose(J, fd, atol=1e-7)
            dt = 1e-4
            path = [h_at(q + v * s + 0.5 * a * s**2) for s in (-dt, 0.0, dt)]
            hdd = (path[0] - 2 * path[1] + path[2]) / dt**2
            np.testing.assert_allclose(J @ a + bias, hdd, rtol=1e-4, atol=1e-5)


def test_rcm_tolerance_jacobian(arm_scenario, arm):
    rng = np.random.default_rng(12)
    trocar = np.array(arm_scenario.scene.trocar)
    config = RcmTolerance.Config(name="rcm_tol", type="rcm_tolerance", tolerance=0.002)
    q0, _ = hqp.initial_state(arm_scenario)
    for _ in range(10):
        q = q0 + rng.normal(0.0, 0.02, 7)
        st = _state(arm, q, np.zeros(7), trocar)
        task = RcmTolerance(config, st)
        h, J, _ = task.constraint(st)
        assert h[0] == pytest.approx(0.002 - st.shaft.distance)
        fd = []
        for e in np.eye(7):
            hp = task.constraint(_state(arm, q + 1e-6 * e, np.zeros(7), trocar))[0]
            hm = task.constraint(_state(arm, q - 1e-6 * e, np.zeros(7), trocar))[0]
            fd.append((hp - hm) / 2e-6)
        np.testing.assert_allclose(J, np.column_stack(fd), atol=1e-6)


class _Term:
    def __init__(self, J, F, bound=None):
        self.J, self.F, self.acceleration, self.bound = J, F, None, bound


def _problem(rng, n=7):
    A = rng.normal(size=(n, n))
    M = A @ A.T + 0.5 * np.eye(n)
    M_inv = np.linalg.inv(M)
    return Dynamics(M, np.linalg.cholesky(M), 0.5 * (M_inv + M_inv.T), rng.normal(size=n))


def _stack(rng, dyn, lower_shift=0.0):
    """RCM-like (2) > an inequality row (1) > tip (3) > posture (7)."""
    n = 7
    J_h = rng.normal(size=(1, n))
    tip = _Term(rng.normal(size=(3, n)), rng.normal(0.0, 20.0, 3))
    # the bound asks for more than the levels below would give by themselves: it binds
    lower = J_h @ dyn.M_inv @ (tip.J.T @ tip.F) + 5.0 + lower_shift
    fixture = _Term(np.zeros((1, n)), np.zeros(1), TaskBound(J_h, lower))
    return [
        _Term(rng.normal(size=(2, n)), rng.normal(0.0, 20.0, 2)),
        fixture,
        tip,
        _Term(np.eye(n), rng.normal(0.0, 5.0, n)),
    ]


def test_an_inequality_level_keeps_its_rows_and_disturbs_no_higher_level():
    rng = np.random.default_rng(13)
    for _ in range(100):
        dyn = _problem(rng)
        terms = _stack(rng, dyn)
        sol = CascadeQPSolver([2, 1, 3, 7]).solve(terms, dyn)
        assert sol.solved, sol.message
        J_top, bound = terms[0].J, terms[1].bound
        for i in (1, 2, 3):  # no level below the top accelerates it
            top = J_top @ dyn.M_inv @ sol.deltas[i]
            assert np.linalg.norm(top) <= 1e-7 * max(1.0, np.linalg.norm(dyn.M_inv @ sol.deltas[i]))
        # the fixture's rows hold for the whole torque (no slack needed: nothing else binds)
        achieved = bound.J @ dyn.M_inv @ sol.tau
        assert achieved[0] >= bound.lower[0] - 1e-6 * max(1.0, abs(bound.lower[0]))
        assert sol.statuses[1] is LevelStatus.SOLVED


def test_lower_levels_never_increase_a_fixtures_violation():
    """A torque box that leaves the fixture short: its slack is what it achieved, and no lower
    level takes any of it back. (On a few of these degenerate problems ProxSuite stops the
    posture level at its iteration limit, as it does without fixtures: its fallback δ = 0
    keeps the fixture's rows too.)"""
    rng = np.random.default_rng(14)
    seen = unsolved = 0
    for _ in range(100):
        dyn = _problem(rng)
        terms = _stack(rng, dyn, lower_shift=200.0)
        box = TorqueLimits(dyn.h - 15.0, dyn.h + 15.0)
        sol = CascadeQPSolver([2, 1, 3, 7]).solve(terms, dyn, limits=box)
        unsolved += not sol.solved
        assert all(not s.failed for s in sol.statuses[:3]), sol.message
        bound = terms[1].bound
        after_level = bound.J @ dyn.M_inv @ (sol.deltas[0] + sol.deltas[1])
        final = bound.J @ dyn.M_inv @ sol.tau
        scale = max(1.0, abs(bound.lower[0]))
        assert final[0] >= after_level[0] - 1e-6 * scale  # the violation does not grow
        if after_level[0] < bound.lower[0] - 1e-6 * scale:
            seen += 1
            assert sol.statuses[1] is LevelStatus.SATURATED
    assert seen > 20 and unsolved <= 5


def test_an_inactive_fixture_changes_nothing():
    """Where δ = 0 meets the rows the level adds nothing, and the rest is the projector's
    hierarchy without it."""
    rng = np.random.default_rng(15)
    for _ in range(30):
        dyn = _problem(rng)
        terms = _stack(rng, dyn, lower_shift=-1e6)  # a bound far below what happens
        sol = CascadeQPSolver([2, 1, 3, 7]).solve(terms, dyn)
        without = [terms[0], terms[2], terms[3]]
        ref = ProjectorSolver([2, 3, 7]).solve(without, dyn)
        np.testing.assert_allclose(sol.deltas[1], 0.0, atol=1e-12)
        np.testing.assert_allclose(sol.tau, ref.tau, rtol=1e-10, atol=1e-10)


@pytest.fixture(scope="module")
def fixture_runs():
    scenario = hqp.load_scenario(CONFIGS / "virtual_fixture.yaml")
    return {solver: simulate(scenario, solver=solver) for solver in hqp.SOLVERS}


def test_the_cascade_keeps_the_tip_above_the_tissue(fixture_runs):
    s = fixture_runs["cascade_qp"].summary
    assert s["stable"] and s["fixture_penetration_max_m"] <= 0.5e-3
    assert s["rcm_distance_max_m"] <= 0.5e-3
    # it does stop on the plane: the reference goes 5 mm beyond it
    h = fixture_runs["cascade_qp"].log["value_tissue"]
    assert h.min() < 0.2e-3


def test_the_projectors_activation_keeps_the_tip_at_its_margin_and_lets_go(fixture_runs):
    run = fixture_runs["projector"]
    assert run.summary["stable"] and run.summary["fixture_penetration_max_m"] == 0.0
    h = run.log["value_tissue"]
    t = run.log["t"]
    assert h[(t > 2.0) & (t < 2.5)].mean() == pytest.approx(2e-3, abs=0.3e-3)  # the margin
    assert h[t > 4.5].mean() == pytest.approx(3e-3, abs=0.2e-3)  # back at the target


def test_a_stack_without_fixtures_reports_no_penetration(paper_scenario):
    assert simulate(paper_scenario, duration=0.01).summary["fixture_penetration_max_m"] is None


def test_the_projectors_activation_rule(paper_robot):
    """Active below the margin, driven to ḧ = ω²(m − h) − 2ωḣ − J̇q̇ (as the feed-forward
    acceleration, F = 0); released past margin + hysteresis, or at the margin where that law
    pulls towards the boundary; the exact bound is J q̈ ≥ −ω² h − 2ω ḣ − J̇q̇ throughout."""
    rng = np.random.default_rng(16)
    q = random_configuration(paper_robot, rng)
    st = _state(paper_robot, q, np.zeros(7))
    tip = st.frame_position(TOOL_TIP).copy()
    w, m = 20.0, 0.002

    def plane_at(height, v):  # a plane ``height`` below the tip, normal +z
        config = PlaneFixture.Config(
            name="p", type="plane_fixture", point=[0.0, 0.0, float(tip[2] - height)],
            normal=[0.0, 0.0, 1.0], bandwidth=w, activation_margin=m, hysteresis=0.001,
        )  # fmt: skip
        s = _state(paper_robot, q, v)
        return PlaneFixture(config, s), s

    v = rng.normal(size=7)
    task, s = plane_at(0.001, v)  # 1 mm: inside the margin
    term = task.compute(s, 0.0)
    h, J, bias = task.constraint(s)
    hdot = J @ v
    np.testing.assert_allclose(term.J, J)
    np.testing.assert_allclose(term.acceleration, w**2 * (m - h) - 2 * w * hdot - bias)
    np.testing.assert_allclose(term.bound.lower, -(w**2) * h - 2 * w * hdot - bias)
    assert not term.F.any()
    task, s = plane_at(0.0025, v)  # between the margin and margin + hysteresis: not yet active
    assert not task.compute(s, 0.0).J.any()
    task.active[:] = True  # (had been active) at the margin, the law would pull it down: release
    assert not task.compute(s, 0.0).J.any()
