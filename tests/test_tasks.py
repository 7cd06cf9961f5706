"""Every task's Jacobian against finite differences, every force law against an independent
computation, at seeded random configurations, on every robot (the ``arm`` fixture)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import ROOT, random_configuration

from hqp.model.state import TOOL_TIP, RobotState
from hqp.tasks import CartesianImpedance, JointCompliance, Rcm
from hqp.tasks.references import PointReference

N_CONFIGS = 25
EPS = 1e-6


def fd_jacobian(f, q: np.ndarray, eps: float = EPS) -> np.ndarray:
    """Central differences of f: R^n -> R^m."""
    cols = []
    for i in range(q.size):
        dq = np.zeros_like(q)
        dq[i] = eps
        cols.append((np.atleast_1d(f(q + dq)) - np.atleast_1d(f(q - dq))) / (2 * eps))
    return np.column_stack(cols)


def trocar_near_shaft(state: RobotState, rng, fraction: float, offset: float) -> np.ndarray:
    """A trocar point at ``fraction`` of the shaft from the tip, ``offset`` m off its axis."""
    tip = state.frame_position(TOOL_TIP)
    R = state.frame_rotation(TOOL_TIP)
    direction = R[:, :2] @ rng.normal(size=2)
    direction /= np.linalg.norm(direction)
    return tip - fraction * state.tool_length * R[:, 2] + offset * direction


def make_state(robot, q, trocar=None, v=None):
    st = RobotState(robot.pin_model, (TOOL_TIP, "flange"), robot.tool_length, trocar)
    return st.update(q, np.zeros(robot.nq) if v is None else v)


def cartesian(st, **overrides):
    cfg = CartesianImpedance.Config(
        name="tip",
        type="cartesian_impedance",
        stiffness=[700.0, 500.0, 300.0],
        damping=70.0,
        reference={"type": "constant", "point": [0.1, 0.4, 0.2]},
        **overrides,
    )
    return CartesianImpedance(cfg, st)


def rcm(st, formulation):
    cfg = Rcm.Config(name="rcm", type="rcm", formulation=formulation, stiffness=500.0, damping=50.0)
    return Rcm(cfg, st)


def test_cartesian_jacobian_matches_finite_differences(arm):
    rng = np.random.default_rng(1)
    for _ in range(N_CONFIGS):
        q = random_configuration(arm, rng)
        st = make_state(arm, q)
        J = cartesian(st).compute(st, 0.0).J

        def tip(qq):
            return make_state(arm, qq).frame_position(TOOL_TIP).copy()

        np.testing.assert_allclose(J, fd_jacobian(tip, q), atol=1e-8)


@pytest.mark.parametrize("formulation", ["distance", "vector"])
@pytest.mark.parametrize("fraction", [0.3, 0.0])  # inside the shaft, and at its tip (an end point)
def test_rcm_jacobian_matches_finite_differences(arm, formulation, fraction):
    rng = np.random.default_rng(2)
    for _ in range(N_CONFIGS):
        q = random_configuration(arm, rng)
        st0 = make_state(arm, q)
        trocar = trocar_near_shaft(st0, rng, fraction, offset=rng.uniform(1e-3, 2e-2))
        if fraction == 0.0:
            trocar += (
                0.01 * st0.frame_rotation(TOOL_TIP)[:, 2]
            )  # beyond the tip: the end point is nearest
        st = make_state(arm, q, trocar)
        task = rcm(st, formulation)
        term = task.compute(st, 0.0)

        def t_of_q(qq, trocar=trocar, task=task):
            s = make_state(arm, qq, trocar)
            return -task.compute(s, 0.0).error  # t = −(t_d − t)

        np.testing.assert_allclose(term.J, fd_jacobian(t_of_q, q), atol=1e-7)


def test_rcm_distance_agrees_with_point_to_segment_geometry(arm):
    """Coal's D against the closed-form distance from a point to a segment."""
    rng = np.random.default_rng(3)
    for _ in range(N_CONFIGS):
        q = random_configuration(arm, rng)
        st0 = make_state(arm, q)
        trocar = st0.frame_position(TOOL_TIP) + rng.normal(scale=0.1, size=3)
        st = make_state(arm, q, trocar)
        a = st.frame_position("flange")
        b = st.frame_position(TOOL_TIP)
        s = np.clip((trocar - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
        closest = a + s * (b - a)
        assert st.shaft.distance == pytest.approx(np.linalg.norm(trocar - closest), abs=1e-12)
        np.testing.assert_allclose(st.shaft.nearest_point, closest, atol=1e-12)


def test_vector_rcm_error_norm_is_the_distance_inside_the_shaft(arm):
    rng = np.random.default_rng(4)
    q = random_configuration(arm, rng)
    st0 = make_state(arm, q)
    trocar = trocar_near_shaft(st0, rng, 0.4, 0.003)
    st = make_state(arm, q, trocar)
    e = rcm(st, "vector").compute(st, 0.0).error
    assert np.linalg.norm(e) == pytest.approx(st.shaft.distance, rel=1e-12)
    assert st.shaft.distance == pytest.approx(0.003, rel=1e-9)


def test_rcm_at_zero_distance_is_finite(arm):
    q = arm.q_home
    st0 = make_state(arm, q)
    trocar = trocar_near_shaft(st0, np.random.default_rng(0), 0.5, 0.0)
    st = make_state(arm, q, trocar, v=np.full(arm.nq, 0.1))
    distance_term = rcm(st, "distance").compute(st, 0.0)
    assert np.all(distance_term.J == 0.0) and np.all(distance_term.F == 0.0)
    vector_term = rcm(st, "vector").compute(st, 0.0)
    assert np.all(np.isfinite(vector_term.J)) and np.linalg.matrix_rank(vector_term.J) == 2


def test_force_laws_against_independent_velocities(arm):
    """F = K e + D ė with ė from finite differences of the task value along q̇ (not from J)."""
    rng = np.random.default_rng(5)
    dt = 1e-7
    for _ in range(10):
        q = random_configuration(arm, rng)
        v = rng.normal(size=7)
        st0 = make_state(arm, q)
        trocar = trocar_near_shaft(st0, rng, 0.3, 0.01)
        st = make_state(arm, q, trocar, v)
        after = make_state(arm, q + dt * v, trocar)
        before = make_state(arm, q - dt * v, trocar)

        cart = cartesian(st)
        x_dot = (after.frame_position(TOOL_TIP) - before.frame_position(TOOL_TIP)) / (2 * dt)
        x = st.frame_position(TOOL_TIP)
        F_expected = np.diag([700.0, 500.0, 300.0]) @ (np.array([0.1, 0.4, 0.2]) - x) - 70.0 * x_dot
        np.testing.assert_allclose(cart.compute(st, 0.0).F, F_expected, rtol=1e-6, atol=1e-6)

        task = rcm(st, "distance")
        D_dot = (after.shaft.distance - before.shaft.distance) / (2 * dt)
        F_expected = -500.0 * st.shaft.distance - 50.0 * D_dot
        np.testing.assert_allclose(task.compute(st, 0.0).F, [F_expected], rtol=1e-6, atol=1e-7)


def test_joint_compliance_force_and_latch(arm):
    rng = np.random.default_rng(6)
    q = random_configuration(arm, rng)
    v = rng.normal(size=7)
    st = make_state(arm, q, v=v)
    cfg = JointCompliance.Config(
        name="posture",
        type="joint_compliance",
        stiffness=100.0,
        damping_ratio=30.0,
        reference={"type": "latch", "t_latch": 2.7},
    )
    task = JointCompliance(cfg, st)
    M = pin.crba(arm.pin_model, arm.pin_model.createData(), q)
    M = np.triu(M) + np.triu(M, 1).T
    # before the latch q_d = q: pure damping −d_j M q̇, within 1e-12 of the force's size (an
    # entry that is a small sum of much larger terms carries their rounding: A5's on the Panda
    # with its payload, 0.026 of forces up to 120 N m, differs by 3e-14, 1.3e-12 of itself)
    expected = -30.0 * M @ v
    scale = 1e-12 * np.abs(expected).max()
    np.testing.assert_allclose(task.compute(st, 1.0).F, expected, rtol=1e-12, atol=scale)
    np.testing.assert_allclose(task.compute(st, 1.0).J, np.eye(7))
    task.compute(st, 2.7)  # latches q(2.7 s)
    q_later = q + 0.01
    st2 = make_state(arm, q_later)
    np.testing.assert_allclose(task.compute(st2, 3.0).F, 100.0 * (q - q_later), rtol=1e-12)
    task.reset()
    np.testing.assert_allclose(task.compute(st2, 1.0).F, 0.0, atol=1e-12)


def test_minimum_jerk_reference():
    from hqp.tasks.references import MinimumJerkLine

    cfg = MinimumJerkLine(
        type="min_jerk_line", start=[0, 0.5, 0.1], goal=[0, 0.55, 0.05], t_start=0.5, t_end=2.5
    )
    ref = PointReference(cfg, np.zeros(3))
    x0, v0, _ = ref(0.0)
    np.testing.assert_allclose(x0, [0, 0.5, 0.1])
    np.testing.assert_allclose(v0, 0.0)
    x1, v1, a1 = ref(3.0)
    np.testing.assert_allclose(x1, [0, 0.55, 0.05])
    np.testing.assert_allclose([v1, a1], 0.0, atol=1e-15)
    xm, vm, _ = ref(1.5)  # the midpoint of the window: half way, peak speed 15/8 · Δ/T
    np.testing.assert_allclose(xm, [0, 0.525, 0.075])
    np.testing.assert_allclose(vm, 15 / 8 * np.array([0, 0.05, -0.05]) / 2.0)
    for t in (0.7, 1.3, 2.2):  # derivatives against finite differences
        h = 1e-6
        np.testing.assert_allclose(ref(t)[1], (ref(t + h)[0] - ref(t - h)[0]) / (2 * h), atol=1e-9)
        np.testing.assert_allclose(ref(t)[2], (ref(t + h)[1] - ref(t - h)[1]) / (2 * h), atol=1e-7)


def test_tool_roll_angle_jacobian_and_force(arm):
    from hqp.tasks import ToolRoll

    rng = np.random.default_rng(21)
    cfg = ToolRoll.Config(
        name="roll", type="tool_roll", reference_axis=[0.3, -1.0, 0.2], roll_deg=170.0,
        stiffness=2.0, damping=0.5,
    )  # fmt: skip
    for _ in range(N_CONFIGS):
        q = random_configuration(arm, rng)
        v = rng.normal(size=7)
        st = make_state(arm, q, v=v)
        task = ToolRoll(cfg, st)
        theta, J = task.angle_and_jacobian(st)
        R = st.frame_rotation(TOOL_TIP)
        a = np.array([0.3, -1.0, 0.2]) / np.linalg.norm([0.3, -1.0, 0.2])
        assert theta == pytest.approx(np.arctan2(a @ R[:, 1], a @ R[:, 0]))

        def angle(x, task=task):
            return task.angle_and_jacobian(make_state(arm, x))[0]

        fd = []
        for e in np.eye(7):  # central differences of the unwrapped angle
            d = angle(q + EPS * e) - angle(q - EPS * e)
            fd.append(np.angle(np.exp(1j * d)) / (2 * EPS))
        np.testing.assert_allclose(J, fd, atol=1e-6)
        term = task.compute(st, 0.0)
        error = np.angle(np.exp(1j * (np.deg2rad(170.0) - theta)))  # the shortest rotation
        np.testing.assert_allclose(term.error, [error], atol=1e-12)
        np.testing.assert_allclose(term.F, [2.0 * error - 0.5 * (J @ v)], rtol=1e-10, atol=1e-12)


def test_tool_roll_turns_the_tool_without_moving_the_tip_or_the_shaft(paper_scenario):
    """paper_improved with a roll task above the posture: the tool turns by 30 deg about its
    shaft; the RCM and the tip do not notice."""
    import hqp
    from hqp.sim.run import simulate

    scenario = hqp.load_scenario(ROOT / "configs" / "paper_improved.yaml")
    data = scenario.model_dump()
    data["events"] = []
    start = ToolRollStart.at_q0(scenario)
    data["controller"]["stack"].insert(
        2,
        {"name": "roll", "type": "tool_roll", "reference_axis": [1.0, 0.0, 0.0],
         "roll_deg": start + 30.0, "stiffness": 1.0, "damping": 0.2},
    )  # fmt: skip
    result = simulate(hqp.parse_scenario(data, "roll"), duration=3.0)
    roll = np.rad2deg(result.log["value_roll"][:, 0])
    assert result.summary["stable"]
    assert roll[-1] == pytest.approx(start + 30.0, abs=1.0)
    assert result.summary["rcm_distance_max_m"] <= 0.5e-3


class ToolRollStart:
    @staticmethod
    def at_q0(scenario) -> float:
        """The roll [deg] of the tool about its shaft at q0, against W's x axis."""
        import hqp
        from hqp.tasks import ToolRoll

        robot = hqp.build_robot(scenario.robot)
        st = make_state(robot, hqp.initial_state(scenario)[0])
        cfg = ToolRoll.Config(name="r", type="tool_roll", stiffness=0.0, damping=0.0)
        return float(np.rad2deg(ToolRoll(cfg, st).angle_and_jacobian(st)[0]))
