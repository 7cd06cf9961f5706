"""Property-based tests (hypothesis) over random states and random stacks.

Deterministic and bounded: ``derandomize=True`` (the examples are a function of the test), no
example database, a fixed number of examples each.
"""

from __future__ import annotations

import copy
import re

import numpy as np
import pytest
import yaml
from conftest import CONFIGS, reported_torque
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_projector import nullspace_projector

import hqp
from hqp.core.linalg import DEFAULT_RANK_TOL as RANK_TOL

PAPER = yaml.safe_load((CONFIGS / "paper.yaml").read_text())
IMPROVED = yaml.safe_load((CONFIGS / "paper_improved.yaml").read_text())
PANDA = yaml.safe_load((CONFIGS / "panda_rcm.yaml").read_text())
#: each robot's base scenario for the random stacks, and a link of its forearm
BASES = {"iiwa7": (PAPER, "link_4"), "panda": (PANDA, "link4")}
SETTINGS = settings(
    max_examples=60,
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

unit = st.floats(0.0, 1.0, allow_nan=False)
states = st.tuples(
    st.lists(unit, min_size=7, max_size=7),  # q, as a fraction of each joint's range
    st.lists(st.floats(-1.0, 1.0), min_size=7, max_size=7),  # qdot, fraction of its limit
    st.floats(0.0, 6.0),  # t [s]
)


def to_state(robot, state, margin: float = 0.02):
    """(q [rad], qdot [rad/s], t [s]) from fractions: q within the limits less ``margin``."""
    fractions, velocity, t = state
    low, high = robot.q_lower + margin, robot.q_upper - margin
    q = low + np.asarray(fractions) * (high - low)
    return q, np.asarray(velocity) * robot.velocity_limits, t


# -- random stacks --------------------------------------------------------------------------
gain = st.floats(0.0, 3000.0)
cartesian = st.fixed_dictionaries(
    {
        "type": st.just("cartesian_impedance"),
        "frame": st.sampled_from(["tool_tip", "flange", "forearm"]),  # (a link: BASES)
        "stiffness": gain,
        "damping": st.floats(0.0, 300.0),
        "reference": st.sampled_from(
            [
                {"type": "constant", "point": "initial"},
                {
                    "type": "min_jerk_line",
                    "start": "initial",
                    "goal": [0.0, 0.55, 0.05],
                    "t_end": 2.0,
                },
            ]
        ),
        "feedforward": st.booleans(),
    }
)
rcm = st.fixed_dictionaries(
    {
        "type": st.just("rcm"),
        "formulation": st.sampled_from(["distance", "vector"]),
        "stiffness": gain,
        "damping": st.floats(0.0, 100.0),
    }
)
joint = st.fixed_dictionaries(
    {
        "type": st.just("joint_compliance"),
        "stiffness": st.floats(0.0, 300.0),
        "damping_ratio": st.floats(0.0, 50.0),
        "reference": st.sampled_from([{"type": "initial"}, {"type": "latch", "t_latch": 1.0}]),
    }
)
stacks = st.lists(st.one_of(cartesian, rcm, joint), min_size=1, max_size=4)


def stack_scenario(
    stack: list[dict], solver: str, scale: float = 1.0, robot: str = "iiwa7"
) -> hqp.Scenario:
    base, forearm = BASES[robot]
    data = copy.deepcopy(base)
    data["controller"]["stack"] = [
        {
            "name": f"level{i}",
            **task,
            **({"frame": forearm} if task.get("frame") == "forearm" else {}),
        }
        for i, task in enumerate(stack)
    ]
    data["controller"]["solver"] = solver
    for key in ("joint_limits", "external_torque"):  # (as in paper.yaml: the solvers alone)
        data["controller"].pop(key, None)
    data["robot"]["torque_limits"] = {"scale": scale, "below_gravity_ok": True}  # (binding at will)
    return hqp.parse_scenario(data, "random stack", CONFIGS)


def assert_strict_hierarchy(out, state, tol: float = 1e-8, floor: float = 0.0) -> None:
    """No level's torque accelerates a higher task: J_A M⁻¹ δ_i = 0, J_A the rows above i.

    Up to what the truncated inverse guarantees (``hqp.core.linalg``): rows of J_A that are
    dependent to within ``rank_tol`` σ₁ are dropped, so the acceleration along them is bounded
    by rank_tol · σ₁(J_A L⁻ᵀ) · ‖L⁻¹ δ_i‖, plus rounding (``tol``). A QP solver meets the
    equalities to its tolerance only, and clipping its answer into the box moves δ by up to
    that much again: ``floor`` [m/s² or rad/s²] absolute on top."""
    L = state.M_chol
    for i, delta in enumerate(out.solution.deltas[1:], start=1):
        J_A = np.vstack([term.J for term in out.terms[:i]])
        accel = np.linalg.norm(J_A @ state.M_inv @ delta)
        whitened = np.linalg.solve(L, J_A.T).T  # J_A L⁻ᵀ
        sigma_1 = np.linalg.norm(whitened, 2)
        reach = sigma_1 * np.linalg.norm(np.linalg.solve(L, delta))  # ≥ ‖J_A M⁻¹ δ‖ for any δ
        bound = 10 * RANK_TOL * reach + tol * (1.0 + reach) + floor
        assert accel <= bound, (i, accel, bound)


#: (solver, backend) pairs: the compiled tick covers the projector (hqp.runtime.compiled)
SOLVER_BACKENDS = [(s, b) for s in ("projector", "cascade_qp") for b in ("python", "compiled")]


@pytest.fixture(scope="module")
def controllers():
    """The shipped scenarios of both robots with both solvers on both backends, built once;
    with their robots."""
    out = {}
    for name, data in (("paper", PAPER), ("paper_improved", IMPROVED), ("panda_rcm", PANDA)):
        scenario = hqp.parse_scenario({**copy.deepcopy(data), "name": name}, name, CONFIGS)
        robot = hqp.build_robot(scenario.robot)
        for solver, backend in SOLVER_BACKENDS:
            c = hqp.build_controller(scenario, solver=solver, robot=robot, backend=backend)
            assert c.backend == backend
            out[(name, solver, backend)] = c, robot
    return out


def model_state(controller, q, v):
    """The controller model's RobotState at (q, q̇): the compiled tick does not update the
    Python one, which the checks read."""
    if controller.backend == "compiled":
        controller.state.update(q, v)
    return controller.state


# -- the properties -------------------------------------------------------------------------
@pytest.mark.parametrize(("solver", "backend"), SOLVER_BACKENDS)
@pytest.mark.parametrize("name", ["paper", "paper_improved", "panda_rcm"])
@SETTINGS
@given(state=states, tau_ext=st.lists(st.floats(-30.0, 30.0), min_size=7, max_size=7))
def test_random_states_give_finite_torques_within_limits(
    controllers, name, solver, backend, state, tau_ext
):
    c, robot = controllers[(name, solver, backend)]
    q, v, t = to_state(robot, state)
    # (an observer on the reported torque gets the last command: the examples are one sequence)
    out = c.compute(t, q, v, np.asarray(tau_ext) if c.external else None, reported_torque(c))
    assert np.all(np.isfinite(out.tau_c)) and np.all(np.isfinite(out.tau))
    assert np.all(out.tau_c >= c.limits.lower) and np.all(out.tau_c <= c.limits.upper)
    for term in out.terms:
        assert np.all(np.isfinite(term.J)) and np.all(np.isfinite(term.F))


@pytest.mark.parametrize("backend", ["python", "compiled"])
@SETTINGS
@given(stack=stacks, state=states)
def test_projector_is_a_strict_hierarchy_on_random_stacks(arm, backend, stack, state):
    scenario = stack_scenario(stack, "projector", robot=arm.name)
    c = hqp.build_controller(scenario, robot=arm, backend=backend)
    assert c.backend == backend
    q, v, t = to_state(arm, state)
    out = c.compute(t, q, v)
    assert np.all(np.isfinite(out.tau_c))
    st_ = model_state(c, q, v)
    assert_strict_hierarchy(out, st_)
    rows = [term.J for term in out.terms]
    for i in range(1, len(rows)):  # eq. (4): J_A M⁻¹ N_i = 0 and N_i is a projector
        J_A = np.vstack(rows[:i])
        N = nullspace_projector(J_A, st_.M)
        assert np.linalg.norm(J_A @ st_.M_inv @ N) <= 1e-9 * (1 + np.linalg.norm(J_A @ st_.M_inv))
        np.testing.assert_allclose(N @ N, N, atol=1e-9 * (1 + np.linalg.norm(N)))


@pytest.mark.parametrize("backend", ["python", "compiled"])
@SETTINGS
@given(stack=stacks, state=states, scale=st.floats(0.1, 1.0))
def test_cascade_stays_within_limits_and_strict_on_random_stacks(arm, backend, stack, state, scale):
    """With limits that bind (down to 10 % of the data sheet's), τ + ĥ is within them without
    clipping, and the hierarchy is still strict.

    A level QP may fail to converge: found here, two joints pinned at their limits under a
    rank-deficient equality took 214 ProxSuite iterations, over the default max_iter = 200.
    Then that level and those below add nothing, which keeps both properties, and the
    message says so."""
    scenario = stack_scenario(stack, "cascade_qp", scale, arm.name)
    c = hqp.build_controller(scenario, robot=arm, backend=backend)
    assert c.backend == backend
    q, v, t = to_state(arm, state)
    out = c.compute(t, q, v)
    raw = out.tau + out.h
    assert np.all(np.isfinite(raw))
    span = c.limits.upper - c.limits.lower
    assert np.all(raw >= c.limits.lower - 1e-6 * span)
    assert np.all(raw <= c.limits.upper + 1e-6 * span)
    # measured: up to 3e-6 m/s² where the box binds hard (25 % limits, level 1 saturated by
    # 200 N m), ~400 x eps_abs·σ₁: ProxSuite checks eps_abs on its preconditioned problem
    assert_strict_hierarchy(out, model_state(c, q, v), floor=1e-5)
    if not out.solution.ok:  # a saturated top level or a QP that did not converge: said so
        message = out.solution.message
        assert re.search(r"level 1 saturated|level \d+ not solved: ProxSuite \w+", message)


@pytest.mark.parametrize("backend", ["python", "compiled"])
@SETTINGS
@given(stack=stacks, state=states)
def test_cascade_is_the_projector_when_no_limit_binds(arm, backend, stack, state):
    """The cascade (Python) against the projector on either backend."""
    q, v, t = to_state(arm, state)
    outs = [
        hqp.build_controller(
            stack_scenario(stack, solver, 1e4, arm.name), robot=arm, backend=b
        ).compute(t, q, v)
        for solver, b in (("projector", backend), ("cascade_qp", "python"))
    ]
    projector, cascade = outs
    assert cascade.solution.ok, cascade.solution.message
    scale = max(np.abs(projector.tau).max(), 1.0)
    np.testing.assert_allclose(cascade.tau, projector.tau, rtol=0, atol=1e-6 * scale)
