"""Joint limits: the viability-based acceleration bounds, the cascade that keeps them at every
level, the projector's avoidance task, the references of a lateral motion, and the summary."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import CONFIGS, random_arm_problem

import hqp
from hqp.core.contract import AccelerationBounds, Dynamics, LevelStatus, TorqueLimits
from hqp.core.errors import TaskError
from hqp.core.linalg import nullspace_task_inertia
from hqp.sim.summary import joint_limit_numbers
from hqp.solvers.cascade import CascadeQPSolver
from hqp.solvers.joint_limits import JointLimits
from hqp.solvers.projector import ProjectorSolver
from hqp.tasks.references import Circle, MinimumJerkWaypoints, PointReference, Sequence

DT = 0.001


def one_joint(A=8.0, v=1.5, lo=-1.0, hi=1.0) -> JointLimits:
    return JointLimits(np.array([lo]), np.array([hi]), np.array([v]), np.array([A]), DT)


def test_the_viability_bound_is_the_stopping_parabola():
    """At a = the viability bound, the next state can just stop at q_max decelerating at A:
    q̇⁺² = 2 A (q_max − q⁺)."""
    rng = np.random.default_rng(0)
    A, q_max = 8.0, 1.0
    limits = JointLimits(np.array([-1e3]), np.array([q_max]), np.array([1e3]), np.array([A]), DT)
    checked = 0
    for _ in range(2000):
        q, qdot = rng.uniform(0.0, 0.99), rng.uniform(0.0, 3.0)
        if qdot**2 > 2 * A * (q_max - q):  # not viable now: the bound is full braking
            continue
        _, upper = limits.acceleration_bounds(np.array([q]), np.array([qdot]))
        a = upper[0]
        position = 2 * (q_max - q - DT * qdot) / DT**2
        if a >= position - 1e-6:  # the one-step position bound is the tighter one here
            continue
        q1, v1 = q + DT * qdot + 0.5 * DT**2 * a, qdot + DT * a
        assert v1 >= 0.0
        np.testing.assert_allclose(v1**2, 2 * A * (q_max - q1), rtol=1e-9, atol=1e-12)
        checked += 1
    assert checked > 1000


@pytest.mark.parametrize("beyond", [0.0, 0.05])
def test_the_bounds_are_never_empty(beyond):
    """Within the range, and ``beyond`` rad past it, at speeds up to 1.5x the limit."""
    rng = np.random.default_rng(1)
    scenario = hqp.load_scenario(CONFIGS / "lateral.yaml")
    robot = hqp.build_robot(scenario.robot)
    limits = hqp.config.build.joint_limits(scenario, robot)
    assert limits is not None
    for _ in range(5000):
        q = rng.uniform(limits.q_lower - beyond, limits.q_upper + beyond)
        qdot = rng.uniform(-1.5, 1.5) * limits.velocity
        lower, upper = limits.acceleration_bounds(q, qdot)
        assert np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))
        assert np.all(lower <= upper)


def test_any_acceleration_within_the_bounds_keeps_the_joint_in_range_forever():
    """Discrete-time invariance: from a viable state, choosing any a within the bounds at every
    step (held for the step, as the zero-order hold does) never leaves the range nor the velocity
    limit. The one-step position bound alone does not have this property (checked too)."""
    rng = np.random.default_rng(2)
    limits = one_joint()
    for trial in range(40):
        q, qdot = np.array([rng.uniform(-0.5, 0.5)]), np.array([rng.uniform(-1.0, 1.0)])
        for _ in range(3000):
            lower, upper = limits.acceleration_bounds(q, qdot)
            a = rng.uniform(lower, upper) if trial % 2 else (upper if rng.random() < 0.5 else lower)
            q, qdot = q + DT * qdot + 0.5 * DT**2 * a, qdot + DT * a
            assert -1.0 - 1e-12 <= q[0] <= 1.0 + 1e-12
            assert abs(qdot[0]) <= 1.5 + 1e-9
    # without the viability bound: full acceleration towards the limit, then it is too late
    q, qdot, A = 0.0, 0.0, 8.0
    left = 0
    for _ in range(3000):
        position = 2 * (1.0 - q - DT * qdot) / DT**2
        a = max(min(position, (1.5 - qdot) / DT), -A)  # position and velocity bounds, braking ≤ A
        q, qdot = q + DT * qdot + 0.5 * DT**2 * a, qdot + DT * a
        left += q > 1.0 + 1e-9
    assert left > 0


@pytest.fixture(scope="module")
def lateral():
    scenario = hqp.load_scenario(CONFIGS / "lateral.yaml")
    robot = hqp.build_robot(scenario.robot)
    return scenario, robot, hqp.config.build.joint_limits(scenario, robot)


@pytest.mark.parametrize("objective", [None, 1e-3])
def test_the_cascade_never_commands_an_acceleration_that_leaves_the_range(lateral, objective):
    _, robot, limits = lateral
    rng = np.random.default_rng(3)
    for _ in range(150):
        q, qdot, terms, dyn, box = random_arm_problem(rng, robot, limits)
        sol = CascadeQPSolver([3, 2, 7], task_weight=objective).solve(terms, dyn, limits=box)
        assert sol.solved, sol.message
        qdd = dyn.M_inv @ sol.tau + dyn.acceleration_bounds.drift
        b = dyn.acceleration_bounds
        scale = max(1.0, np.abs(b.lower).max(), np.abs(b.upper).max())
        assert np.all(qdd >= b.lower - 1e-6 * scale) and np.all(qdd <= b.upper + 1e-6 * scale)
        q1 = q + DT * qdot + 0.5 * DT**2 * qdd
        # from a viable state (inside the range, able to stop before either limit at A) the next
        # step stays inside; from any other the bounds ask for braking at A
        A = limits.deceleration
        inside = (q >= limits.q_lower) & (q <= limits.q_upper)
        inside &= (qdot <= 0) | (qdot**2 <= 2 * A * (limits.q_upper - q))
        inside &= (qdot >= 0) | (qdot**2 <= 2 * A * (q - limits.q_lower))
        tol = 1e-6 * scale * DT**2
        assert np.all(q1[inside] >= limits.q_lower[inside] - tol)
        assert np.all(q1[inside] <= limits.q_upper[inside] + tol)


def test_lower_levels_keep_the_hierarchy_and_the_joint_rows(lateral):
    """With the joint rows active, each level still does not accelerate the levels above."""
    _, robot, limits = lateral
    rng = np.random.default_rng(4)
    for _ in range(60):
        _, _, terms, dyn, box = random_arm_problem(rng, robot, limits)
        sol = CascadeQPSolver([3, 2, 7]).solve(terms, dyn, limits=box)
        for i in (1, 2):
            J_above = np.vstack([t.J for t in terms[:i]])
            a = J_above @ dyn.M_inv @ sol.deltas[i]
            assert np.linalg.norm(a) <= 1e-6 * max(1.0, np.linalg.norm(dyn.M_inv @ sol.deltas[i]))


def test_without_active_bounds_the_cascade_is_the_projector(lateral):
    _, robot, limits = lateral
    rng = np.random.default_rng(5)
    for _ in range(30):
        _, _, terms, dyn, box = random_arm_problem(rng, robot, limits)
        wide = AccelerationBounds(np.full(7, -1e9), np.full(7, 1e9), dyn.acceleration_bounds.drift)
        dyn = Dynamics(dyn.M, dyn.M_chol, dyn.M_inv, dyn.h, wide)
        ref = ProjectorSolver([3, 2, 7]).solve(terms, dyn)
        for weight in (None, 1e-3):
            sol = CascadeQPSolver([3, 2, 7], task_weight=weight).solve(terms, dyn, limits=box)
            assert sol.statuses == (LevelStatus.SOLVED,) * 3
            np.testing.assert_allclose(sol.tau, ref.tau, rtol=1e-10, atol=1e-10)


def test_the_torque_box_wins_over_the_joint_rows(lateral):
    """Bounds that need more torque than the box has: the box holds, level 1 says so."""
    _, robot, limits = lateral
    rng = np.random.default_rng(6)
    _, _, terms, dyn, _ = random_arm_problem(rng, robot, limits)
    b = dyn.acceleration_bounds
    far = AccelerationBounds(b.lower + 500.0, b.upper + 600.0, b.drift)  # 500 rad/s² and up
    dyn = Dynamics(dyn.M, dyn.M_chol, dyn.M_inv, dyn.h, far)
    box = TorqueLimits(np.full(7, -5.0), np.full(7, 5.0))
    sol = CascadeQPSolver([3, 2, 7]).solve(terms, dyn, limits=box)
    tau_c = sol.tau + dyn.h
    assert np.all(tau_c >= -5.0 - 1e-9) and np.all(tau_c <= 5.0 + 1e-9)
    assert sol.statuses[0] is LevelStatus.SATURATED
    assert "torque limits and the joint limits are incompatible" in sol.message


def test_the_task_objective_misses_the_task_acceleration_least(lateral):
    """Where limits bind, level 1's task acceleration J M⁻¹ δ is nearer the unlimited one with
    the task objective than with the torque objective (the same constraints)."""
    _, robot, limits = lateral
    rng = np.random.default_rng(7)
    better = 0
    for _ in range(60):
        _, _, terms, dyn, _ = random_arm_problem(rng, robot, limits)
        box = TorqueLimits(np.full(7, -8.0), np.full(7, 8.0))
        J, g = terms[0].J, terms[0].J.T @ terms[0].F
        Lambda = nullspace_task_inertia(J, None, dyn.M_chol)

        def costs(delta, J=J, g=g, Lambda=Lambda, M_inv=dyn.M_inv):  # task miss (Λ), torque's
            e, d = J @ M_inv @ (delta - g), delta - g
            return float(e @ Lambda @ e), float(d @ M_inv @ d)

        weight = 1e-4
        torque = costs(CascadeQPSolver([3, 2, 7]).solve(terms, dyn, limits=box).deltas[0])
        solver = CascadeQPSolver([3, 2, 7], task_weight=weight)
        task = costs(solver.solve(terms, dyn, limits=box).deltas[0])
        # the task objective's optimum: primary + μ·regulariser no larger than the other's
        bound = torque[0] + weight * torque[1]
        assert task[0] + weight * task[1] <= bound * (1 + 1e-6) + 1e-9
        better += task[0] < 0.9 * torque[0]
    assert better >= 1  # and it does miss less, where the box leaves it room


def test_the_shipped_lateral_scenario_keeps_every_joint_in_range():
    from hqp.sim.run import simulate

    scenario = hqp.load_scenario(CONFIGS / "lateral.yaml")
    controller = hqp.build_controller(scenario)
    assert "joint_limits" not in controller.task_names  # the cascade keeps the limits itself
    assert "joint_limits" in hqp.build_controller(scenario, "projector").task_names
    result = simulate(scenario, duration=3.5)
    s = result.summary
    assert s["stable"] and s["joint_limit_excess_max_deg"] == 0.0
    assert s["joint_velocity_ratio_max"] < 1.0
    assert s["rcm_distance_max_m"] <= 0.5e-3 and s["tooltip_error_max_m"] <= 2e-3


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["cascade_qp", "projector"])
def test_the_shipped_lateral_scenario_meets_its_targets_over_its_whole_run(solver):
    """The circle and the collision on link 3 (5-6 s): what a surgeon needs, with either solver
    (no limit binds on the shipped run, so the two agree: README, "Joint limits")."""
    from hqp.sim.run import simulate

    result = simulate(hqp.load_scenario(CONFIGS / "lateral.yaml"), solver=solver)
    s = result.summary
    assert s["stable"], result.stop_reason
    assert s["joint_limit_excess_max_deg"] == 0.0 and s["joint_velocity_ratio_max"] < 1.0
    assert s["rcm_distance_max_m"] <= 0.5e-3 and s["tooltip_error_max_m"] <= 2e-3
    assert s["collision_external_torque_peak_nm"] > 1.0  # the collision did happen
    # the elbow posture keeps the wrist away from its singularity (A6 = 0)
    assert np.rad2deg(np.min(np.abs(result.log["q"][:, 5]))) > 30.0


def test_a_posture_beyond_a_limit_is_held_by_the_cascade_and_pushed_back_by_the_avoidance():
    """A posture reference 10 deg beyond A7's range (a bad reference; A7 only rolls the tool):
    with the limits the cascade keeps A7 inside at no cost to the tip and the RCM; the projector's
    avoidance task above the posture holds it near the zone; without either it hits the stop."""
    from hqp.sim.run import simulate

    data = hqp.load_scenario(CONFIGS / "lateral.yaml").model_dump()
    data["events"] = []
    posture = data["controller"]["stack"][-1]
    q_d = list(data["robot"]["q0_deg"])
    q_d[6] = 185.0
    posture["reference"] = {"type": "fixed", "q_deg": q_d}
    posture["stiffness"] = 0.5  # [N m/rad] (5 whips the wrist at the first tick)
    scenario = hqp.parse_scenario(data, "posture beyond A7's limit")
    runs = {solver: simulate(scenario, solver=solver, duration=2.5) for solver in hqp.SOLVERS}
    data["controller"]["joint_limits"] = None
    data["controller"]["stack"] = [
        t for t in data["controller"]["stack"] if t["name"] != "joint_limits"
    ]
    free = simulate(hqp.parse_scenario(data, "no limits"), duration=2.5)
    a7_max = {name: np.rad2deg(r.log["q"][:, 6].max()) for name, r in runs.items()}
    assert runs["cascade_qp"].summary["joint_limit_excess_max_deg"] == 0.0
    # the margin holds, to what the plant adds to the controller's one-step model (~0.01 deg)
    assert a7_max["cascade_qp"] <= 175.0 - 2.0 + 0.05
    assert a7_max["projector"] <= 175.0  # the avoidance spring holds it inside the range
    assert np.rad2deg(free.log["q"][:, 6].max()) > 175.0  # nothing stops it otherwise
    for r in runs.values():
        assert r.summary["rcm_distance_max_m"] <= 0.5e-3


def test_joint_limit_numbers_of_a_log(paper_robot):
    q = np.tile(np.zeros(7), (3, 1))
    q[1, 3] = paper_robot.q_upper[3] + np.deg2rad(0.5)  # half a degree beyond A4's limit
    qdot = np.zeros((3, 7))
    qdot[2, 6] = 1.5 * paper_robot.velocity_limits[6]
    numbers = joint_limit_numbers({"q": q, "qdot": qdot}, paper_robot)
    assert numbers["joint_limit_excess_max_deg"] == pytest.approx(0.5)
    assert numbers["joint_limit_margin_min_deg"] == pytest.approx(-0.5)
    assert numbers["joint_velocity_ratio_max"] == pytest.approx(1.5)


def _fd(ref, t, h=1e-6):
    return (ref(t + h).value - ref(t - h).value) / (2 * h), (
        ref(t + h).velocity - ref(t - h).velocity
    ) / (2 * h)


def test_circle_reference_geometry_and_derivatives():
    config = Circle(
        type="circle", centre=[0.1, 0.2, 0.3], radius=0.02, normal=[0.0, 1.0, 1.0], period=2.0,
        t_start=1.0, t_end=5.0, ramp=0.5,
    )  # fmt: skip
    ref = PointReference(config, np.zeros(3))
    n = np.array([0.0, 1.0, 1.0]) / np.sqrt(2)
    start = ref(0.0)
    np.testing.assert_allclose(start.value, [0.12, 0.2, 0.3], atol=1e-15)  # e1 = x, phase 0
    for t in np.linspace(0.0, 6.0, 61):
        x = ref(t)
        r = x.value - np.array([0.1, 0.2, 0.3])
        assert abs(np.linalg.norm(r) - 0.02) < 1e-12 and abs(r @ n) < 1e-12
        if 1.0 < t < 5.0:
            v, a = _fd(ref, t)
            np.testing.assert_allclose(x.velocity, v, atol=1e-8)
            np.testing.assert_allclose(x.acceleration, a, atol=1e-6)
    np.testing.assert_allclose(ref(1.0).velocity, 0.0, atol=1e-15)
    np.testing.assert_allclose(ref(5.0).velocity, 0.0, atol=1e-15)
    # full speed between the ramps: one turn per period
    speed = np.linalg.norm(ref(3.0).velocity)
    np.testing.assert_allclose(speed, 2 * np.pi * 0.02 / 2.0, rtol=1e-12)


def test_waypoints_and_sequence():
    points = [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.1, 0.2, 0.0]]
    way = MinimumJerkWaypoints(type="min_jerk_waypoints", points=points, times=[1.0, 2.0, 4.0])
    ref = PointReference(way, np.zeros(3))
    for p, t in zip(points, [1.0, 2.0, 4.0], strict=True):
        np.testing.assert_allclose(ref(t).value, p, atol=1e-15)
        np.testing.assert_allclose(ref(t).velocity, 0.0, atol=1e-15)
    v, _ = _fd(ref, 3.0)
    np.testing.assert_allclose(ref(3.0).velocity, v, atol=1e-8)
    circle = {"type": "circle", "centre": [0.1, 0.2, -0.05], "radius": 0.05,
              "normal": [0.0, 0.0, 1.0], "period": 2.0, "t_start": 5.0, "t_end": 7.0}  # fmt: skip
    seq = Sequence.model_validate({"type": "sequence", "segments": [way.model_dump(), circle]})
    both = PointReference(seq, np.zeros(3))
    for t in (0.5, 3.0, 4.5):  # before the first start, and until the circle starts: the path
        np.testing.assert_allclose(both(t).value, ref(t).value)
    alone = PointReference(Circle(**circle), np.zeros(3))
    np.testing.assert_allclose(both(6.0).value, alone(6.0).value)
    with pytest.raises(ValueError, match="times must increase"):
        MinimumJerkWaypoints(type="min_jerk_waypoints", points=points, times=[1.0, 1.0, 2.0])


def test_a_reference_set_online_drives_the_task(paper_scenario):
    controller = hqp.build_controller(paper_scenario)
    q0, v0 = hqp.initial_state(paper_scenario)
    goal = np.array([0.01, 0.55, 0.06])
    controller.set_reference("tool_tip", goal, velocity=[0.0, 0.01, 0.0])
    out = controller.compute(3.0, q0, v0)
    np.testing.assert_array_equal(out.terms[0].reference, goal)
    controller.reset()  # back to the configured reference
    assert not np.allclose(controller.compute(3.0, q0, v0).terms[0].reference, goal)
    with pytest.raises(TaskError, match="no task named 'tip'"):
        controller.set_reference("tip", goal)
    with pytest.raises(TaskError, match="no settable reference"):
        controller.set_reference("rcm", goal)
    with pytest.raises(TaskError, match="3 finite numbers"):
        controller.set_reference("tool_tip", [0.0, np.nan, 0.0])


def test_the_avoidance_tasks_force_and_hysteresis(paper_robot):
    """F = K (clip(q) − q) − d M_jj q̇ on the active joints (J = diag(active)); a joint becomes
    active inside the zone and lets go hysteresis_deg back out of it."""
    from hqp.model.state import RobotState
    from hqp.tasks import JointLimitAvoidance

    cfg = JointLimitAvoidance.Config(
        name="jl", type="joint_limit_avoidance", margin_deg=2.0, zone_deg=10.0,
        hysteresis_deg=1.0, stiffness=200.0, damping_ratio=20.0,
    )  # fmt: skip
    st = RobotState(paper_robot.pin_model, ("tool_tip",), paper_robot.tool_length)
    q = np.zeros(7)
    st.update(q, np.zeros(7))
    task = JointLimitAvoidance(cfg, st)
    edge = paper_robot.q_upper[3] - np.deg2rad(12.0)  # A4's zone starts here
    v = np.linspace(0.1, 0.7, 7)
    q[3] = edge + np.deg2rad(3.0)  # 3 deg into the zone
    term = task.compute(st.update(q, v), 0.0)
    M = st.M
    np.testing.assert_array_equal(np.diag(term.J), [0, 0, 0, 1, 0, 0, 0])
    expected = 200.0 * (edge - q[3]) - 20.0 * M[3, 3] * v[3]
    np.testing.assert_allclose(term.F, [0, 0, 0, expected, 0, 0, 0], rtol=1e-12, atol=1e-12)
    q[3] = edge - np.deg2rad(0.5)  # back out, within the hysteresis: still active, no spring
    term = task.compute(st.update(q, v), 0.0)
    assert term.J[3, 3] == 1.0 and term.F[3] == pytest.approx(-20.0 * st.M[3, 3] * v[3])
    q[3] = edge - np.deg2rad(1.5)  # past the hysteresis: released
    assert not task.compute(st.update(q, v), 0.0).J.any()
