"""The compiled tick (hqp._core, hqp/runtime/compiled.py) against the Python tick, its reference.

Open-loop: at 1,000 seeded random states (q within the joint ranges, |q̇| up to the velocity
limits, t over the run) for every task type and reference the compiled tick covers, both RCM
forms and every compensation setting, its τ_c, τ, ĥ, each level's torque and each term (J, F,
error, reference, value, feed-forward) equal the Python tick's within 1e-9 relative (each
level's torque relative to the level's own J_iᵀF_i). Closed
loop: every shipped scenario's whole run with the projector agrees within 1e-8 rad.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from conftest import CONFIGS, reported_torque

import hqp
from hqp.config.build import build_controller, build_robot, initial_state
from hqp.core.contract import LevelStatus
from hqp.core.errors import MeasurementError
from hqp.runtime.compiled import load_core, unsupported

if load_core() is None and os.environ.get("CI") == "true":
    # (in CI the core is built by the install: its absence is a failure, not a skip)
    pytest.fail("hqp._core is not built (CI=true): the compiled tick is untested", pytrace=False)
pytestmark = pytest.mark.skipif(
    load_core() is None,
    reason="hqp._core is not built (pip install -e . builds it); with CI=true this fails",
)

TOLERANCE = 1e-9
STATES = 1000


def _paper(**changes) -> hqp.Scenario:
    """paper.yaml with ``changes`` applied to its data (dotted paths into lists by index)."""
    data = hqp.load_scenario(CONFIGS / "paper.yaml").model_dump()
    for path, value in changes.items():
        node = data
        *head, last = path.split(".")
        for key in head:
            node = node[int(key)] if isinstance(node, list) else node[key]
        node[last if not isinstance(node, list) else int(last)] = value
    return hqp.parse_scenario(data, "variant of paper.yaml")


CIRCLE = {
    "type": "circle", "centre": [-0.02, 0.55, 0.05], "radius": 0.02,
    "normal": [0.0, 0.7071, -0.7071], "period": 3.0, "t_start": 2.0, "t_end": 5.0,
    "phase_deg": 30.0, "ramp": 0.4,
}  # fmt: skip
WAYPOINTS = {
    "type": "min_jerk_waypoints", "points": ["initial", [0.0, 0.55, 0.05], [0.01, 0.55, 0.06]],
    "times": [0.5, 2.0, 3.5],
}  # fmt: skip
SEQUENCE = {
    "type": "sequence",
    "segments": [
        {"type": "min_jerk_line", "start": "initial", "goal": [0.0, 0.55, 0.05], "t_end": 2.0},
        {**CIRCLE, "centre": [-0.02, 0.55, 0.05], "phase_deg": 0.0},
    ],
}
VARIANTS = {
    "paper": {},
    "vector_rcm": {"controller.stack.1.formulation": "vector"},
    "circle_feedforward": {
        "controller.stack.0.reference": CIRCLE, "controller.stack.0.feedforward": True,
    },
    "waypoints": {"controller.stack.0.reference": WAYPOINTS},
    "sequence_feedforward_vector": {
        "controller.stack.0.reference": SEQUENCE, "controller.stack.0.feedforward": True,
        "controller.stack.1.formulation": "vector",
    },
    "constant_fixed_posture": {
        "controller.stack.0.reference": {"type": "constant", "point": [0.0, 0.52, 0.08]},
        "controller.stack.2.reference": {"type": "fixed", "q_deg": [10, 30, 40, 100, -120, 40, 5]},
    },
    "initial_posture_gravity_only": {
        "controller.stack.2.reference": {"type": "initial"},
        "controller.compensation": {"gravity": True, "coriolis": False, "joint_damping": 0.5},
    },
    "coriolis_only": {"controller.compensation": {"gravity": False, "coriolis": True}},
    "no_compensation": {"controller.compensation": {"gravity": False, "coriolis": False}},
    "observer": {
        "controller.external_torque": {"compensate_levels": 2, "observer_gain": 200.0},
        "controller.compensation": {"gravity": True, "coriolis": True, "joint_damping": 0.5},
    },
    "sensor_one_level": {
        "controller.external_torque": {
            "compensate_levels": 1, "observer_gain": 500.0, "estimator": "sensor",
        },
    },
    "avoidance_and_roll": {
        "controller.stack": [
            {"name": "rcm", "type": "rcm", "formulation": "vector", "stiffness": 500.0,
             "damping": 50.0},
            {"name": "tool_tip", "type": "cartesian_impedance", "stiffness": 2000.0,
             "damping": 400.0, "reference": CIRCLE, "feedforward": True},
            {"name": "roll", "type": "tool_roll", "stiffness": 5.0, "damping": 0.5,
             "reference_axis": [0.0, 0.0, 1.0], "roll_deg": 20.0},
            {"name": "limits", "type": "joint_limit_avoidance", "margin_deg": 2.0,
             "zone_deg": 30.0, "hysteresis_deg": 5.0},
            {"name": "posture", "type": "joint_compliance", "stiffness": 100.0,
             "damping_ratio": 30.0, "reference": {"type": "latch", "t_latch": 2.7}},
        ],
    },
    "fixtures": {
        "controller.stack": [
            {"name": "rcm", "type": "rcm", "stiffness": 500.0, "damping": 50.0},
            {"name": "tolerance", "type": "rcm_tolerance", "tolerance": 0.001,
             "activation_margin": 0.3},
            {"name": "tissue", "type": "plane_fixture", "point": [0.0, 0.55, 0.05],
             "normal": [0.0, -0.7071, 0.7071], "activation_margin": 0.5, "hysteresis": 0.1},
            {"name": "workspace", "type": "sphere_fixture", "centre": [0.0, 0.5, 0.1],
             "radius": 0.6, "activation_margin": 0.4},
            {"name": "tool_tip", "type": "cartesian_impedance", "stiffness": 700.0,
             "damping": 70.0, "reference": WAYPOINTS},
            {"name": "posture", "type": "joint_compliance", "stiffness": 100.0,
             "damping_ratio": 30.0, "reference": {"type": "latch", "t_latch": 2.7}},
        ],
    },
    "redundancy": {  # (strong gains: the clip and the joint-limit torque act at random states)
        "controller.stack.2": {"name": "redundancy", "type": "redundancy",
                               "manipulability_gain": 3.0, "limit_gain": 20.0, "zone_deg": 40.0,
                               "max_torque": 5.0, "damping_ratio": 20.0, "t_start": 2.0,
                               "ramp": 1.0},
    },
    # the projector's saturation of the joint limits: at random states most ticks saturate joints
    "projector_saturation": {
        "controller.joint_limits": {"projector": "saturation", "deceleration_deg_s2": 200.0},
    },
    # τ_c clipped often
    "binding_torque_limits": {"robot.torque_limits": {"scale": 0.1, "below_gravity_ok": True}},
    "matrix_gains": {
        "controller.stack.0.stiffness": [[700.0, 50.0, 0.0], [50.0, 600.0, 0.0], [0, 0, 800.0]],
        "controller.stack.2.stiffness": [100, 90, 80, 70, 60, 50, 40],
    },
}  # fmt: skip


def both_backends(scenario: hqp.Scenario):
    """(robot, the Python controller, the compiled one) of ``scenario``."""
    robot = build_robot(scenario.robot)
    python = build_controller(scenario, robot=robot, backend="python")
    compiled = build_controller(scenario, robot=robot, backend="compiled")
    assert python.backend == "python" and compiled.backend == "compiled"
    return robot, python, compiled


def dropped(solution) -> list[int]:
    """Each level's count of dependent rows dropped above it."""
    return [level.rank_dropped for level in solution.levels]


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b), initial=0.0) / max(1.0, np.max(np.abs(a), initial=0.0)))


def _panda(**changes) -> hqp.Scenario:
    """panda_rcm.yaml with ``changes`` applied (as ``_paper``)."""
    data = hqp.load_scenario(CONFIGS / "panda_rcm.yaml").model_dump()
    for path, value in changes.items():
        node = data
        *head, last = path.split(".")
        for key in head:
            node = node[int(key)] if isinstance(node, list) else node[key]
        node[last if not isinstance(node, list) else int(last)] = value
    return hqp.parse_scenario(data, "variant of panda_rcm.yaml")


#: the Panda's variants (its shipped stack: RCM > tip > posture, the observer): with the
#: projector, the paper's scalar RCM and torque limits at 10 % (τ_c clipped on most states)
PANDA_VARIANTS = {
    "panda_projector": {"controller.solver": "projector"},
    "panda_redundancy": {
        "controller.solver": "projector",
        "controller.stack.2": {"name": "redundancy", "type": "redundancy",
                               "manipulability_gain": 3.0, "limit_gain": 20.0, "zone_deg": 40.0},
    },
    "panda_distance_rcm_clipped": {
        "controller.solver": "projector", "controller.stack.0.formulation": "distance",
        "robot.torque_limits": {"scale": 0.1, "below_gravity_ok": True},
    },
}  # fmt: skip


@pytest.mark.parametrize("name", list(VARIANTS) + list(PANDA_VARIANTS))
def test_the_compiled_tick_equals_the_python_tick_at_random_states(name):
    if name in PANDA_VARIANTS:
        scenario, states = _panda(**PANDA_VARIANTS[name]), STATES
    else:
        scenario, states = _paper(**VARIANTS[name]), STATES
    robot, python, compiled = both_backends(scenario)
    rng = np.random.default_rng(sum(map(ord, name)))
    worst, clipped, saturated = 0.0, 0, 0
    # t increases (a latched posture latches once, at the same state in both)
    for t in np.sort(rng.uniform(0.0, 6.0, states)):
        q = rng.uniform(robot.q_lower, robot.q_upper)
        qdot = rng.uniform(-1.0, 1.0, robot.nq) * robot.velocity_limits
        tau_ext = rng.normal(scale=5.0, size=robot.nq)  # [N m] (read by a sensor estimator)
        # (an observer on the reported torque: each backend's own last command, as in a run)
        a = python.compute(float(t), q, qdot, tau_ext, reported_torque(python))
        b = compiled.compute(float(t), q, qdot, tau_ext, reported_torque(compiled))
        pairs = [(a.tau_c, b.tau_c), (a.tau, b.tau), (a.h, b.h)]
        # each level's torque N_i g_i relative to its own g_i = J_iᵀ F_i: where the levels above
        # leave a level (almost) no freedom, N_i g_i is a small difference of large numbers
        for term, x, y in zip(a.terms, a.solution.deltas, b.solution.deltas, strict=True):
            scale = max(1.0, float(np.max(np.abs(term.J.T @ term.F))))
            pairs.append((x / scale, y / scale))
        for ta, tb in zip(a.terms, b.terms, strict=True):
            pairs += [(ta.J, tb.J), (ta.F, tb.F), (ta.error, tb.error)]
            pairs += [(ta.reference, tb.reference), (ta.value, tb.value)]
            assert (ta.acceleration is None) == (tb.acceleration is None)
            if ta.acceleration is not None:
                pairs.append((ta.acceleration, tb.acceleration))
        if python.external is not None:
            assert compiled.compiled is not None
            pairs.append((python.external.estimate, compiled.compiled.estimate))
        worst = max(worst, *(_relative(x, y) for x, y in pairs))
        assert dropped(a.solution) == dropped(b.solution)
        assert a.clipped == b.clipped
        assert a.solution.statuses == b.solution.statuses
        assert a.solution.message == b.solution.message
        clipped += a.clipped
        saturated += LevelStatus.SATURATED in a.solution.statuses
    assert worst <= TOLERANCE, worst
    if name in ("binding_torque_limits", "panda_distance_rcm_clipped"):
        assert clipped >= states // 2, clipped
    if name == "projector_saturation":
        assert saturated >= states // 2, saturated


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("*.yaml")), ids=lambda p: p.stem)
@pytest.mark.parametrize("solver", ["projector", "cascade_qp"])
def test_every_shipped_scenario_runs_compiled_in_closed_loop_as_in_python(path, solver):
    """The whole run with either solver."""
    from hqp.sim.run import simulate

    scenario = hqp.load_scenario(path)
    runs = {}
    for backend in ("python", "compiled"):
        controller = scenario.controller.model_copy(update={"backend": backend})
        runs[backend] = simulate(
            scenario.model_copy(update={"controller": controller}), solver=solver
        )
        assert runs[backend].summary["backend"] == backend
    python, compiled = runs["python"], runs["compiled"]
    assert python.stop_reason == compiled.stop_reason
    assert python.log["q"].shape == compiled.log["q"].shape
    difference = float(np.max(np.abs(python.log["q"] - compiled.log["q"])))
    assert difference <= 1e-8, difference


def test_online_references_reach_the_compiled_tick():
    scenario = _paper()
    q, qdot = initial_state(scenario)
    controllers = [build_controller(scenario, backend=b) for b in ("python", "compiled")]
    for c in controllers:
        c.set_reference("tool_tip", [0.0, 0.52, 0.08], velocity=[0.0, 0.01, 0.0])
    a, b = (c.compute(1.0, q, qdot) for c in controllers)
    np.testing.assert_allclose(b.terms[0].reference, [0.0, 0.52, 0.08])
    assert _relative(a.tau_c, b.tau_c) <= TOLERANCE
    for c in controllers:
        c.reset()  # back to the configured reference
    a, b = (c.compute(1.0, q, qdot) for c in controllers)
    assert _relative(a.terms[0].reference, b.terms[0].reference) <= TOLERANCE
    assert not np.allclose(b.terms[0].reference, [0.0, 0.52, 0.08])


def test_a_bad_measurement_is_refused_with_the_python_tick_s_error():
    scenario = _paper()
    q, qdot = initial_state(scenario)
    errors = []
    for backend in ("python", "compiled"):
        controller = build_controller(scenario, backend=backend)
        bad = qdot.copy()
        bad[2] = 10.0  # [rad/s]: over twice A3's limit
        with pytest.raises(MeasurementError) as error:
            controller.compute(0.0, q, bad)
        errors.append(str(error.value))
        with pytest.raises(MeasurementError, match="non-finite"):
            controller.compute(0.0, q, np.full(7, np.nan))
        with pytest.raises(hqp.StateError):
            controller.compute(0.0, q[:3], qdot)
    assert errors[0] == errors[1]


def test_an_external_torque_beyond_the_sensor_s_range_is_refused_alike():
    """A measured |τ_ext| over 10x the joint's rated torque is refused by both backends with the
    same MeasurementError naming the joint; 10x less than that is a reading (paper.yaml with the
    sensor estimate, which needs τ_ext)."""
    sensor = {"compensate_levels": 1, "estimator": "sensor"}
    scenario = _paper(**{"controller.external_torque": sensor})
    q, qdot = initial_state(scenario)
    errors = []
    for backend in ("python", "compiled"):
        controller = build_controller(scenario, backend=backend)
        limit = controller.ranges.torque
        tau_ext = np.zeros(7)
        tau_ext[3] = 10.0 * limit[3] * (1.0 + 1e-12)  # (A4: 110 N m rated)
        with pytest.raises(MeasurementError, match="A4") as error:
            controller.compute(0.0, q, qdot, tau_ext)
        errors.append(str(error.value))
        assert error.value.quantity == "tau_ext"
        tau_ext[3] = 10.0 * limit[3]
        assert np.all(np.isfinite(controller.compute(0.0, q, qdot, tau_ext).tau_c))
        tau_ext[3] = 1e308  # (overflows a backend's arithmetic, not the refusal's message)
        with pytest.raises(MeasurementError):
            controller.compute(0.0, q, qdot, tau_ext)
    assert errors[0] == errors[1]
    assert "1100 N m" in errors[0]


def test_the_compiled_row_basis_spans_the_python_one_and_drops_the_same_rows():
    """projector.hpp's row basis (a QR where it certifies full rank, else the truncated SVD)
    against hqp.core.linalg.row_basis (the SVD) on random whitened rows whose condition number
    sweeps through the rank threshold: the same rank and the same projections P = Bᵀ diag(σ⁻²) B M⁻¹
    to 1e-12 relative where the rows are independent with room to spare, to 1e-9 near the
    threshold (the SVD's own rounding); the QR taken (σ = 1) exactly where certified."""
    from hqp.core.linalg import row_basis

    core = load_core()
    rng = np.random.default_rng(11)
    tol = 1e-6
    took_qr = took_svd = dropped = 0
    for trial in range(400):
        n = 7
        m = int(rng.integers(1, 10))
        A = rng.normal(size=(n, n))
        M = A @ A.T + n * np.eye(n)
        L = np.linalg.cholesky(M)
        # rows with singular values from 1 down to 10^-e (whitened), e in [0, 8]
        U, _ = np.linalg.qr(rng.normal(size=(m, m)))
        V, _ = np.linalg.qr(rng.normal(size=(n, n)))
        k = min(m, n)
        s = np.logspace(0.0, -rng.uniform(0.0, 8.0), k)
        W = U[:, :k] @ np.diag(s) @ V[:, :k].T
        J = W @ L.T  # (J L^-T = W)
        ref = row_basis(J, L, tol)
        B, sigma, drop = core.row_basis(J, L, tol)
        assert drop == ref.dropped, (trial, drop, ref.dropped, s[-1])
        dropped += drop > 0
        M_inv = np.linalg.inv(M)
        P, P_ref = (b.T @ np.diag(x**-2.0) @ b @ M_inv for b, x in ((B, sigma), (ref.B, ref.sigma)))
        certified = drop == 0 and np.array_equal(sigma, np.ones(m))
        took_qr += certified
        took_svd += not certified
        # s_min / s_max within a factor 2 m of the threshold: the QR may not certify it
        if s[-1] > 2.0 * m * 2.0 * tol and m <= n:
            assert certified, (trial, s[-1])
        bound = 1e-12 if s[-1] > 1e-3 else 1e-9
        assert np.linalg.norm(P - P_ref) <= bound * np.linalg.norm(P_ref), (trial, s[-1])
    assert took_qr > 100 and took_svd > 50 and dropped > 20, (took_qr, took_svd, dropped)


def test_a_stack_the_compiled_tick_does_not_cover_runs_in_python_with_one_notice(capsys):
    """A task type with no compiled twin (here a subclass of one that has one, as a new task
    would be): the controller runs wholly in Python, and says so once per process."""
    from hqp.config import build
    from hqp.tasks.joint_compliance import JointCompliance

    class NewPosture(JointCompliance):
        pass

    build._NOTICES.clear()
    scenario = hqp.load_scenario(CONFIGS / "lateral.yaml")  # cascade, observer, limits
    assert build_controller(scenario).backend == "compiled"
    for _ in range(3):
        controller = build_controller(scenario, backend="python")
        controller.tasks[-1].__class__ = NewPosture
        build.use_compiled(controller)
        assert controller.backend == "python"
    assert "NewPosture" in (unsupported(controller) or "")
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hqp: the tick runs in Python: "), lines


def test_a_stack_beyond_the_compiled_sizes_runs_in_python_with_one_notice(capsys):
    """The compiled tick's matrices have a maximum size (hqp._core.MAX_SIZE rows): paper.yaml's
    stack with seven more postures (11 + 49 rows) runs wholly in Python, says why, and its tick
    is the Python tick's."""
    import copy

    from hqp.config import build

    core = load_core()
    # (tick.hpp's required_size: the rows, and the cascade's largest polish 3n + 2 Σm + 3 max m)
    assert core.required_size(7, [3, 1, 7], [False] * 3, False) == 11
    assert core.required_size(7, [3, 1, 2, 7], [False, False, True, False], True) == 21 + 4 + 6
    data = hqp.load_scenario(CONFIGS / "paper.yaml").model_dump()
    posture = data["controller"]["stack"][-1]
    data["controller"]["stack"] += [
        {**copy.deepcopy(posture), "name": f"posture_{k}"} for k in range(7)
    ]
    scenario = hqp.parse_scenario(data, "paper with seven more postures")
    build._NOTICES.clear()
    controller = build_controller(scenario)
    assert controller.backend == "python"
    assert f"more than the compiled tick's {core.MAX_SIZE}" in (unsupported(controller) or "")
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "the stack needs 60 rows" in lines[0], lines
    reference = build_controller(scenario, backend="python")
    q, qdot = initial_state(scenario)
    tau_c = controller.compute(0.0, q, qdot).tau_c
    assert np.array_equal(tau_c, reference.compute(0.0, q, qdot).tau_c)


def test_the_torque_inputs_of_any_layout_or_dtype_give_the_float64_torque():
    """tau_ext and tau_applied go to the C++ as the caller's arrays where they are contiguous
    float64; a strided view, float32, an int array or a big-endian one is converted first, and
    each gives the torque of the contiguous float64 input (a converted copy that a view into it
    outlived would give another)."""
    data = hqp.load_scenario(CONFIGS / "paper_improved.yaml").model_dump()
    data["controller"]["external_torque"]["estimator"] = "sensor"  # (tau_ext is used too)
    sensed = hqp.parse_scenario(data, "sensor")
    q0, qdot0 = initial_state(sensed)
    qdot = qdot0 + np.linspace(-0.2, 0.2, qdot0.size)
    tau_ext, applied = np.linspace(-3.0, 3.0, q0.size), np.linspace(-10.0, 10.0, q0.size)
    wide = np.empty((q0.size, 2))

    def strided(x):
        wide[:, 0] = x
        return wide[:, 0]

    layouts = [strided, lambda x: x.astype(np.float32), lambda x: x.astype(">f8"),
               lambda x: np.round(x).astype(np.int64)]  # fmt: skip
    for scenario in (hqp.load_scenario(CONFIGS / "paper_improved.yaml"), sensed):
        for change in layouts:
            want, got = (build_controller(scenario, backend="compiled") for _ in range(2))
            for k in range(3):  # (the second tick on integrates tau_applied)
                t, q = 0.5 + 1e-3 * k, q0 + 1e-4 * k
                e, a = change(tau_ext), change(applied)
                expected = want.compute(
                    t, q, qdot, np.array(e, np.float64), np.array(a, np.float64)
                )
                np.testing.assert_array_equal(got.compute(t, q, qdot, e, a).tau_c, expected.tau_c)
