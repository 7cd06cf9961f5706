"""The cascaded torque QP (hqp.solvers.cascade): the projector where no limit binds, strict and
feasible where limits bind, each level against an independent QP solver, extreme cases, warm
start."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import qpsolvers
from conftest import random_configuration, reported_torque

import hqp
from hqp.core.contract import Dynamics, LevelStatus, TorqueLimits
from hqp.core.linalg import row_basis
from hqp.solvers.cascade import PIN_FACTOR, QP_ENGINES, CascadeQPSolver
from hqp.solvers.projector import ProjectorSolver

N = 7
#: the paper's stack (tip, RCM, joint) and others
STACKS = [[3, 1, 7], [3, 2, 7], [3, 1, 3, 7], [6, 1]]


@dataclass
class Term:
    J: np.ndarray  # (m, n)
    F: np.ndarray  # (m,)
    acceleration: np.ndarray | None = None  # (m,) feed-forward a_i, as tasks.base.TaskTerm
    bound: None = None  # (no inequality task here)


def random_inertia(rng: np.random.Generator) -> np.ndarray:
    """SPD M [kg m²] with a 7-DOF arm's spread: M = S C S, C a random correlation matrix and
    S² log-uniform in [3e-4, 2] (the last link ~3e-4 kg m²); cond(M) ~1e2 … 2e4."""
    A = rng.standard_normal((N, N))
    C = A @ A.T / N + 0.3 * np.eye(N)
    c = 1.0 / np.sqrt(np.diag(C))
    s = np.sqrt(np.exp(rng.uniform(np.log(3e-4), np.log(2.0), N)))
    return C * np.outer(c * s, c * s)


def dynamics(M: np.ndarray, h: np.ndarray) -> Dynamics:
    M_inv = np.linalg.inv(M)
    return Dynamics(M, np.linalg.cholesky(M), 0.5 * (M_inv + M_inv.T), h)


def random_problem(rng, dims, force=10.0):
    dyn = dynamics(random_inertia(rng), 10.0 * rng.standard_normal(N))
    terms = [Term(rng.standard_normal((m, N)), force * rng.standard_normal(m)) for m in dims]
    return terms, dyn


def wide_limits(levels, h: np.ndarray) -> TorqueLimits:
    """Limits that bind at no level: every partial sum ĥ + δ_1 + … + δ_i stays inside."""
    mag = np.full(N, 2.0 * (np.abs(h) + np.sum(np.abs(levels), axis=0)).max() + 10.0)
    return TorqueLimits(-mag, mag)


def binding_limits(rng, tau_c: np.ndarray) -> TorqueLimits:
    """Limits at 30–120 % of |tau_c| per joint (+1 N m): most bind."""
    mag = np.abs(tau_c) * rng.uniform(0.3, 1.2, N) + 1.0
    return TorqueLimits(-mag, mag)


def level_boxes(sol, dyn, limits, terms=None, eps_abs=1e-10):
    """Each level's box on δ [N m] from the cascade's own τ_{i−1}: the brief's box, and with
    ``terms`` also the module's pinning of bounds within PIN_FACTOR × (largest tolerance above,
    eps_abs × the level's torque scale) of zero."""
    tau, tol_above = np.zeros(N), 0.0
    for i, delta in enumerate(sol.deltas):
        lb, ub = limits.lower - dyn.h - tau, limits.upper - dyn.h - tau
        if terms is not None:
            pin = PIN_FACTOR * tol_above
            lb, ub = np.where(np.abs(lb) < pin, 0.0, lb), np.where(np.abs(ub) < pin, 0.0, ub)
            g = terms[i].J.T @ terms[i].F
            tol_above = max(tol_above, eps_abs * scale_of(g, lb, ub))
        yield lb, ub
        tau = tau + delta


def level_constraints(terms, dyn, i):
    """A = B M⁻¹ (k, n) of level i, or None at level 1."""
    if i == 0:
        return None
    basis = row_basis(np.vstack([t.J for t in terms[:i]]), dyn.M_chol)
    return basis.B @ dyn.M_inv if basis.rank else None


def unsolved_from(sol) -> int:
    """Index of the first level the cascade did not solve (len(levels) if none)."""
    return next((i for i, s in enumerate(sol.statuses) if s.failed), len(sol.deltas))


def dropped(sol) -> list[int]:
    """Each level's count of dependent rows dropped above it."""
    return [level.rank_dropped for level in sol.levels]


def scale_of(g, lb=None, ub=None) -> float:
    """A level's torque scale [N m]: its own torque or the distance of 0 to its box."""
    s = max(np.abs(g).max(), 1.0)
    return s if lb is None else max(s, np.abs(np.clip(0.0, lb, ub)).max())


# 1. Where no limit binds, the cascade is the projector -------------------------------------


def test_agrees_with_the_projector_at_1000_random_problems_without_binding_limits():
    rng = np.random.default_rng(100)
    worst = 0.0
    for p in range(1000):
        dims = STACKS[p % len(STACKS)]
        terms, dyn = random_problem(rng, dims)
        ref = ProjectorSolver(dims).solve(terms, dyn)
        limits = wide_limits(ref.deltas, dyn.h)
        sol = CascadeQPSolver(dims).solve(terms, dyn, limits=limits)
        assert sol.ok, sol.message
        assert dropped(sol) == dropped(ref) and len(sol.iterations) == len(dims)
        err = np.linalg.norm(sol.tau - ref.tau)
        assert err <= 1e-6 * np.linalg.norm(ref.tau) + 1e-9, (p, dims, err)
        worst = max(worst, err / np.linalg.norm(ref.tau))
        for i, (a, b) in enumerate(zip(sol.deltas, ref.deltas, strict=True)):
            g = terms[i].J.T @ terms[i].F
            assert np.linalg.norm(a - b) <= 1e-6 * max(np.linalg.norm(g), 1.0), (p, i)
    print(f"max relative |Δτ| against the projector over 1,000 problems: {worst:.2e}")


@pytest.mark.parametrize("kind", ["rcm_in_tip_span", "rcm_near_tip_span", "zero_rcm_row"])
@pytest.mark.parametrize("dims", [[3, 1, 7], [3, 1, 3, 7]])
def test_agrees_with_the_projector_on_rank_deficient_stacks(kind, dims):
    """The paper's start (RCM row a combination of the tip rows), and D = 0 (a zero row)."""
    rng = np.random.default_rng(101)
    for _ in range(50):
        terms, dyn = random_problem(rng, dims)
        tip = terms[0].J
        if kind == "rcm_in_tip_span":
            terms[1].J = (rng.standard_normal(3) @ tip)[None, :]
        elif kind == "rcm_near_tip_span":  # below rank_tol: dropped by both solvers
            terms[1].J = (rng.standard_normal(3) @ tip + 1e-10 * rng.standard_normal(N))[None]
        else:
            terms[1].J, terms[1].F = np.zeros((1, N)), np.zeros(1)
        ref = ProjectorSolver(dims).solve(terms, dyn)
        sol = CascadeQPSolver(dims).solve(terms, dyn, limits=wide_limits(ref.deltas, dyn.h))
        assert sol.ok, sol.message
        assert dropped(sol) == dropped(ref) and sol.levels[2].rank_dropped == 1
        assert np.linalg.norm(sol.tau - ref.tau) <= 1e-6 * np.linalg.norm(ref.tau) + 1e-9
        g = terms[1].J.T @ terms[1].F  # nothing of it is left: its row is dependent, or zero
        assert np.linalg.norm(sol.deltas[1]) <= 1e-6 * np.linalg.norm(g) + 1e-12


def test_feedforward_accelerations_enter_as_in_the_projector():
    """A task with a feed-forward acceleration a_i uses F_i + Λ_{i|N} a_i in both solvers."""
    rng = np.random.default_rng(103)
    for dims in STACKS:
        terms, dyn = random_problem(rng, dims)
        for term in terms[:2]:
            term.acceleration = 300.0 * rng.standard_normal(term.F.size)  # [m/s²]
        ref = ProjectorSolver(dims).solve(terms, dyn)
        sol = CascadeQPSolver(dims).solve(terms, dyn, limits=wide_limits(ref.deltas, dyn.h))
        plain = ProjectorSolver(dims).solve([Term(t.J, t.F) for t in terms], dyn)
        assert np.linalg.norm(plain.tau - ref.tau) > 1e-3 * np.linalg.norm(ref.tau)
        assert sol.ok and np.linalg.norm(sol.tau - ref.tau) <= 1e-6 * np.linalg.norm(ref.tau)


def test_without_limits_the_cascade_is_the_projector_and_sizes_itself_on_the_first_tick():
    rng = np.random.default_rng(102)
    solver = CascadeQPSolver([3, 1, 7])
    assert solver.n is None
    for _ in range(20):
        terms, dyn = random_problem(rng, [3, 1, 7], force=300.0)
        sol, ref = solver.solve(terms, dyn), ProjectorSolver([3, 1, 7]).solve(terms, dyn)
        assert sol.ok and solver.n == N
        assert np.linalg.norm(sol.tau - ref.tau) <= 1e-6 * np.linalg.norm(ref.tau)
    with pytest.raises(ValueError, match="expected 3 terms"):
        solver.solve(terms[:2], dyn)


# 2. Where limits bind: within the box, strict, no acceleration of higher tasks ------------


def binding_problems(seed: int, count: int):
    """(dims, terms, dyn, limits) where the projector's τ + ĥ violates the limits."""
    rng = np.random.default_rng(seed)
    found = 0
    while found < count:
        dims = STACKS[found % len(STACKS)]
        terms, dyn = random_problem(rng, dims, force=30.0)
        tau_c = ProjectorSolver(dims).solve(terms, dyn).tau + dyn.h
        limits = binding_limits(rng, tau_c)
        if np.any(tau_c > limits.upper) or np.any(tau_c < limits.lower):
            found += 1
            yield dims, terms, dyn, limits


def test_binding_limits_are_met_and_the_hierarchy_stays_strict():
    worst_box = worst_trunc = worst_accel = 0.0
    for dims, terms, dyn, limits in binding_problems(200, 300):
        sol = CascadeQPSolver(dims).solve(terms, dyn, limits=limits)
        assert np.all(np.isfinite(sol.tau))
        tau_c = sol.tau + dyn.h
        violation = max(np.max(tau_c - limits.upper), np.max(limits.lower - tau_c))
        assert violation <= 1e-9, violation
        worst_box = max(worst_box, violation)
        # a lower level never changes a higher one: the truncated stack gives the same levels
        for k in range(1, len(dims)):
            short = CascadeQPSolver(dims[:k]).solve(terms[:k], dyn, limits=limits)
            for a, b in zip(short.deltas, sol.deltas[:k], strict=True):
                diff = np.linalg.norm(a - b)
                assert diff <= 1e-7 * max(np.linalg.norm(b), 1.0), (dims, k, diff)
                worst_trunc = max(worst_trunc, diff)
        # and causes no acceleration of any higher task: B M⁻¹ δ_i = 0
        for i in range(1, len(dims)):  # (a level not solved has δ = 0, which meets it too)
            A = level_constraints(terms, dyn, i)
            if A is None:
                continue
            g = terms[i].J.T @ terms[i].F
            rel = np.linalg.norm(A @ sol.deltas[i]) / (
                np.linalg.norm(A) * max(np.linalg.norm(g), np.linalg.norm(sol.deltas[i]), 1.0)
            )
            assert rel <= 1e-8, (dims, i, rel)
            worst_accel = max(worst_accel, rel)
    print(
        f"binding: max limit violation {worst_box:.1e} N m, truncated-stack difference "
        f"{worst_trunc:.1e} N m, max relative |B M⁻¹ δ_i| {worst_accel:.1e}"
    )


def test_the_projector_clipped_breaks_the_hierarchy_where_the_cascade_does_not():
    """The point of the comparison: clipping τ_c disturbs the tip task, the cascade does not."""
    broken = 0
    for dims, terms, dyn, limits in binding_problems(201, 100):
        tip = terms[0].J @ dyn.M_inv  # (3, n): tip acceleration per unit torque
        sol = CascadeQPSolver(dims).solve(terms, dyn, limits=limits)
        lower = sol.tau - sol.deltas[0]
        scale = max(np.linalg.norm(t.J.T @ t.F) for t in terms)  # [N m]
        assert np.linalg.norm(tip @ lower) <= 1e-8 * np.linalg.norm(tip) * scale
        ref = ProjectorSolver(dims).solve(terms, dyn)
        clipped = np.clip(ref.tau + dyn.h, limits.lower, limits.upper) - dyn.h
        top = CascadeQPSolver(dims[:1]).solve(terms[:1], dyn, limits=limits).tau
        broken += np.linalg.norm(tip @ (clipped - top)) > 1e-3 * np.linalg.norm(tip @ top)
    assert broken >= 50


# 3. Each level against an independent QP solver --------------------------------------------


def daqp_level(terms, dyn, i, lb, ub):
    """Level i's QP from the brief's formula, solved by daqp (a dual active-set solver)."""
    g = terms[i].J.T @ terms[i].F
    A = level_constraints(terms, dyn, i)
    b = None if A is None else np.zeros(A.shape[0])
    # ½ (δ − g)ᵀ M⁻¹ (δ − g) = ½ δᵀ M⁻¹ δ − (M⁻¹ g)ᵀ δ + const; daqp's tolerances tightened
    # (its default primal_tol, 1e-6, lets its own answer leave a bound by that much)
    x = qpsolvers.solve_qp(
        dyn.M_inv, -dyn.M_inv @ g, A=A, b=b, lb=lb, ub=ub, solver="daqp",
        primal_tol=1e-11, dual_tol=1e-12,
    )  # fmt: skip
    assert x is not None
    return x, scale_of(g, lb, ub)


def compare_levels_with_daqp(sol, terms, dyn, limits):
    """Per solved level: (error against daqp on the module's pinned box, / on the brief's box)
    relative to the level's torque scale, and whether a bound is active."""
    boxes = zip(level_boxes(sol, dyn, limits, terms), level_boxes(sol, dyn, limits), strict=True)
    for i, ((lb, ub), (lb0, ub0)) in enumerate(boxes):
        if i >= unsolved_from(sol):
            return  # the fallback is tested below
        if i:  # τ_{i−1} + ĥ is within the limits up to rounding: the box holds δ = 0
            assert np.all(lb0 <= 1e-9) and np.all(ub0 >= -1e-9)
            lb0, ub0 = np.minimum(lb0, 0.0), np.maximum(ub0, 0.0)
        x, scale = daqp_level(terms, dyn, i, lb, ub)
        x0, _ = daqp_level(terms, dyn, i, lb0, ub0)
        active = np.any(np.isclose(x, lb, atol=1e-9) | np.isclose(x, ub, atol=1e-9))
        yield (
            np.abs(x - sol.deltas[i]).max() / scale,
            np.abs(x0 - sol.deltas[i]).max() / scale,
            active,
        )


@pytest.mark.parametrize("engine", QP_ENGINES)
@pytest.mark.parametrize("binding", [True, False])
def test_each_level_matches_an_independent_qp_solver(binding, engine):
    """Each level's QP, rebuilt from the cascade's own τ_{i−1}, solved by daqp through qpsolvers.
    Against the brief's box the error can be larger where a pinned sliver of the box (below
    PIN_FACTOR × the tolerance above) lets δ move; it is printed, not asserted."""
    rng = np.random.default_rng(300 + binding)
    worst = worst_brief = 0.0
    checked = bound = 0
    for p in range(200):
        dims = STACKS[p % len(STACKS)]
        terms, dyn = random_problem(rng, dims, force=30.0)
        ref = ProjectorSolver(dims).solve(terms, dyn)
        tau_c = ref.tau + dyn.h
        limits = binding_limits(rng, tau_c) if binding else wide_limits(ref.deltas, dyn.h)
        sol = CascadeQPSolver(dims, qp_engine=engine).solve(terms, dyn, limits=limits)
        for err, err_brief, active in compare_levels_with_daqp(sol, terms, dyn, limits):
            # the KKT point (hqp.solvers.polish), not only ProxSuite's tolerance on the residuals
            assert err <= 1e-9, (p, dims, err)
            worst, worst_brief = max(worst, err), max(worst_brief, err_brief)
            checked, bound = checked + 1, bound + active
    assert checked >= 500
    assert (bound >= 200) if binding else (bound == 0)
    print(
        f"binding={binding}: {checked} levels, {bound} with a bound active, max error "
        f"{worst:.1e} (against the brief's unpinned box {worst_brief:.1e}) of the torque scale"
    )


@pytest.mark.parametrize("engine", QP_ENGINES)
def test_on_the_papers_robot(paper_scenario, engine):
    """Real M, J, F and limits. At the paper's start the RCM row is nearly in the tip rows' span
    (σ_min/σ_max ≈ 3e-6): the cascade is the projector. At random states (most saturate the
    joint task; each a jump for the warm start) each level matches daqp."""
    controller = hqp.build_controller(paper_scenario, solver="projector", backend="python")
    dims, limits = [task.dim for task in controller.tasks], controller.limits
    cascade = CascadeQPSolver(dims, qp_engine=engine)  # the defaults, not the scenario's
    q0, v0 = hqp.initial_state(paper_scenario)
    out = controller.compute(0.0, q0, v0)
    st = controller.state
    sol = cascade.solve(out.terms, Dynamics(st.M, st.M_chol, st.M_inv, out.h), limits=limits)
    assert sol.ok, sol.message
    assert np.linalg.norm(sol.tau - out.tau) <= 1e-6 * np.linalg.norm(out.tau)
    robot = hqp.build_robot(paper_scenario.robot)
    rng = np.random.default_rng(302)
    checked = saturated = 0
    for _ in range(60):
        q, v = random_configuration(robot, rng), rng.normal(scale=0.5, size=N)
        out = controller.compute(rng.uniform(0, 6), q, v)
        dyn = Dynamics(st.M, st.M_chol, st.M_inv, out.h)
        sol = cascade.solve(out.terms, dyn, limits=limits)
        saturated += "saturated" in sol.message
        for err, _, _ in compare_levels_with_daqp(sol, out.terms, dyn, limits):
            assert err <= 1e-9, err
            checked += 1
    assert checked >= 150 and saturated >= 30


@pytest.mark.parametrize("engine", QP_ENGINES)
def test_warm_started_levels_with_active_bounds_are_the_kkt_points(paper_scenario, engine):
    """Along a smooth path (each tick a warm start from the previous one) with limits at 15 %
    of the data sheet, so that bounds are active on most ticks: every level is daqp's answer to
    1e-9 of its torque scale. Before the polish (hqp.solvers.polish) warm-started levels were seen
    up to 4e-5 N m from it."""
    controller = hqp.build_controller(paper_scenario, solver="projector", backend="python")
    dims = [task.dim for task in controller.tasks]
    nominal = controller.limits
    limits = TorqueLimits(0.15 * nominal.lower, 0.15 * nominal.upper)
    cascade = CascadeQPSolver(dims, qp_engine=engine)
    q0, _ = hqp.initial_state(paper_scenario)
    st = controller.state
    checked = active = 0
    for k in range(150):
        t = 0.002 * k
        q = q0 + 0.2 * np.sin(3.0 * t + np.arange(N))
        v = 0.6 * np.cos(3.0 * t + np.arange(N))
        out = controller.compute(t, q, v)
        dyn = Dynamics(st.M, st.M_chol, st.M_inv, out.h)
        sol = cascade.solve(out.terms, dyn, limits=limits)
        for err, _, bound in compare_levels_with_daqp(sol, out.terms, dyn, limits):
            assert err <= 1e-9, (k, err)
            checked, active = checked + 1, active + bound
    assert checked >= 300 and active >= 100, (checked, active)


# 4. Extreme and infeasible cases ------------------------------------------------------------


def test_limits_below_the_gravity_torque_give_the_nearest_feasible_torque_and_say_so():
    rng = np.random.default_rng(400)
    for _ in range(30):
        dims = [3, 1, 7]
        terms, dyn = random_problem(rng, dims)
        h = np.clip(dyn.h, -15.0, 15.0)
        h[1], h[3] = 60.0, -45.0  # shoulder and elbow hold more than their limits allow
        dyn = dynamics(dyn.M, h)
        limits = TorqueLimits(np.full(N, -20.0), np.full(N, 20.0))
        sol = CascadeQPSolver(dims).solve(terms, dyn, limits=limits)
        tau_c = sol.tau + dyn.h
        assert np.all(np.isfinite(sol.tau))
        assert np.all(tau_c <= limits.upper + 1e-9) and np.all(tau_c >= limits.lower - 1e-9)
        assert not sol.ok and sol.message.startswith("level 1 saturated")
        assert sol.statuses[0] is LevelStatus.SATURATED and sol.solved
        assert "ĥ alone is outside the limits at joints [2, 4]" in sol.message
        assert "not solved" not in sol.message
        # level 1: the box point nearest g_1 in the M⁻¹ metric
        g = terms[0].J.T @ terms[0].F
        lb, ub = limits.lower - h, limits.upper - h
        x = qpsolvers.solve_qp(dyn.M_inv, -dyn.M_inv @ g, lb=lb, ub=ub, solver="daqp")
        assert np.abs(x - sol.deltas[0]).max() <= 1e-6 * scale_of(g, lb, ub)
        for i in (1, 2):  # the lower levels are still strict
            A = level_constraints(terms, dyn, i)
            assert np.linalg.norm(A @ sol.deltas[i]) <= 1e-8 * np.linalg.norm(A) * scale_of(g)


def test_saturated_lower_levels_are_reported_but_ok():
    rng = np.random.default_rng(401)
    terms, dyn = random_problem(rng, [3, 1, 7])
    terms[2].F *= 1e3  # the joint task asks for far more than the limits allow
    limits = wide_limits(ProjectorSolver([3, 1]).solve(terms[:2], dyn).deltas, dyn.h)
    sol = CascadeQPSolver([3, 1, 7]).solve(terms, dyn, limits=limits)
    assert sol.ok and sol.message.startswith("level 3 saturated"), sol.message
    assert sol.statuses == (LevelStatus.SOLVED, LevelStatus.SOLVED, LevelStatus.SATURATED)


@pytest.mark.parametrize("limited", [True, False])
def test_zero_rows_and_zero_levels_are_finite_and_agree(limited):
    """D = 0: the RCM row and its force are zero; also a zero top level and a full-rank one."""
    rng = np.random.default_rng(402)
    for dims, zero in [([3, 1, 7], 1), ([3, 1, 7], 0), ([7, 3, 1], None)]:
        terms, dyn = random_problem(rng, dims)
        if zero is not None:
            terms[zero].J[:] = 0.0
            terms[zero].F[:] = 0.0
        ref = ProjectorSolver(dims).solve(terms, dyn)
        limits = wide_limits(ref.deltas, dyn.h) if limited else None
        sol = CascadeQPSolver(dims).solve(terms, dyn, limits=limits)
        assert sol.ok, sol.message
        assert np.all(np.isfinite(sol.tau)) and dropped(sol) == dropped(ref)
        assert np.linalg.norm(sol.tau - ref.tau) <= 1e-6 * np.linalg.norm(ref.tau) + 1e-9
        if zero is not None:
            assert np.abs(sol.deltas[zero]).max() <= 1e-9
        if dims[0] == N:  # J_1 = I takes every direction: nothing left below
            assert np.abs(sol.deltas[1]).max() <= 1e-9 and np.abs(sol.deltas[2]).max() <= 1e-9


@pytest.mark.parametrize("level", [0, 1])
@pytest.mark.parametrize("what", ["J", "F"])
def test_non_finite_input_falls_back_safely(what, level):
    for dims, terms, dyn, limits in binding_problems(403, 12):
        good = CascadeQPSolver(dims).solve(terms, dyn, limits=limits)
        bad = getattr(terms[level], what)
        bad[0] = np.inf if what == "J" else np.nan
        sol = CascadeQPSolver(dims).solve(terms, dyn, limits=limits)
        assert not sol.ok and f"level {level + 1} not solved: non-finite" in sol.message
        assert sol.statuses[level] is LevelStatus.INVALID_INPUT and not sol.solved
        assert all(s is LevelStatus.SKIPPED for s in sol.statuses[level + 1 :])
        assert all(not s.failed for s in sol.statuses[:level])
        assert np.all(np.isfinite(sol.tau)) and len(sol.levels) == len(dims)
        for a, b in zip(sol.deltas[:level], good.deltas[:level], strict=True):
            np.testing.assert_array_equal(a, b)  # the levels above are kept
        lb0, ub0 = limits.lower - dyn.h, limits.upper - dyn.h
        fallback = np.clip(0.0, lb0, ub0) if level == 0 else np.zeros(N)
        np.testing.assert_allclose(sol.deltas[level], fallback, atol=1e-9)
        for delta in sol.deltas[level + 1 :]:
            assert np.abs(delta).max() <= 1e-9  # δ = 0 below: the box holds 0 there
        tau_c = sol.tau + dyn.h
        assert np.all(tau_c <= limits.upper + 1e-9) and np.all(tau_c >= limits.lower - 1e-9)


def test_non_finite_dynamics_give_zero_torque_and_say_so():
    terms, dyn = random_problem(np.random.default_rng(404), [3, 1, 7])
    M_inv = dyn.M_inv.copy()
    M_inv[2, 2] = np.nan
    sol = CascadeQPSolver([3, 1, 7]).solve(terms, Dynamics(dyn.M, dyn.M_chol, M_inv, dyn.h))
    assert not sol.ok and "non-finite dynamics" in sol.message
    assert sol.statuses == (LevelStatus.INVALID_INPUT, LevelStatus.SKIPPED, LevelStatus.SKIPPED)
    np.testing.assert_array_equal(sol.tau, 0.0)


def test_a_level_that_does_not_converge_names_itself_and_keeps_the_output_within_limits(
    monkeypatch,
):
    # ProxSuite alone (no active-set solve first), one iteration, and no polish to certify its
    # answer or rescue it
    monkeypatch.setattr("hqp.solvers.proxsuite_levels.polish", lambda qp, rank, x: None)
    failures = 0
    for dims, terms, dyn, limits in binding_problems(405, 60):
        solver = CascadeQPSolver(dims, max_iter=1, qp_engine="proxsuite")
        sol = solver.solve(terms, dyn, limits=limits)
        assert np.all(np.isfinite(sol.tau))
        tau_c = sol.tau + dyn.h
        assert np.all(tau_c <= limits.upper + 1e-9) and np.all(tau_c >= limits.lower - 1e-9)
        if sol.solved:
            assert "not solved" not in sol.message
            continue
        failures += 1
        assert not sol.ok and "ProxSuite PROXQP_MAX_ITER_REACHED" in sol.message
        first = unsolved_from(sol)
        assert sol.statuses[first] is LevelStatus.NOT_CONVERGED
        assert sol.iterations[first] > 0 and sol.levels[first].primal_residual > 0.0
        assert all(s is LevelStatus.SKIPPED for s in sol.statuses[first + 1 :])
        lb0 = limits.lower - dyn.h
        fallback = np.clip(0.0, lb0, limits.upper - dyn.h) if first == 0 else np.zeros(N)
        np.testing.assert_allclose(sol.deltas[first], fallback, atol=1e-9)
        for delta in sol.deltas[first + 1 :]:
            assert np.abs(delta).max() <= 1e-9
    assert failures >= 10


def test_rejects_bad_sizes():
    with pytest.raises(ValueError):
        CascadeQPSolver([])
    with pytest.raises(ValueError):
        CascadeQPSolver([3, 0])
    limits = TorqueLimits(-np.ones(N), np.ones(N))
    solver = CascadeQPSolver([3])
    terms, dyn = random_problem(np.random.default_rng(406), [3])
    small = Dynamics(dyn.M[:6, :6], dyn.M_chol[:6, :6], dyn.M_inv[:6, :6], dyn.h[:6])
    with pytest.raises(ValueError, match="n = 7"):
        solver.solve([Term(terms[0].J[:, :6], terms[0].F)], small, limits=limits)


# 5. Warm start ------------------------------------------------------------------------------


def inertia_from(C0: np.ndarray, C1: np.ndarray, s: np.ndarray, c: float) -> np.ndarray:
    """M = S C S as in ``random_inertia``, with C from A = C0 + c C1."""
    A = C0 + c * C1
    C = A @ A.T / N + 0.3 * np.eye(N)
    d = 1.0 / np.sqrt(np.diag(C))
    return C * np.outer(d * s, d * s)


def varying_sequence(rng, dims, ticks: int, speed: float, bind: float, dt: float = 1e-3):
    """1 kHz ticks where M, J, F and ĥ vary as base + amplitude · sin(ω t + φ), ω = speed ·
    U(0.5, 3) rad/s, and limits at bind · U(0.5, 1.5) of the first tick's |τ_c| (+1 N m)."""
    s = np.sqrt(np.exp(rng.uniform(np.log(3e-4), np.log(2.0), N)))
    C0, C1 = rng.standard_normal((N, N)), rng.standard_normal((N, N))
    J0, J1 = ([rng.standard_normal((m, N)) for m in dims] for _ in range(2))
    F0, F1 = ([30.0 * rng.standard_normal(m) for m in dims] for _ in range(2))
    h0, h1 = 10.0 * rng.standard_normal(N), 5.0 * rng.standard_normal(N)
    omega, phase = speed * rng.uniform(0.5, 3.0, 4), rng.uniform(0.0, 2.0 * np.pi, 4)
    ticks_ = []
    for k in range(ticks):
        a = np.sin(omega * k * dt + phase)
        dyn = dynamics(inertia_from(C0, C1, s, 0.3 * a[0]), h0 + a[1] * h1)
        terms = [Term(J0[j] + 0.2 * a[2] * J1[j], F0[j] + a[3] * F1[j]) for j in range(len(dims))]
        ticks_.append((terms, dyn))
    tau_c = ProjectorSolver(dims).solve(*ticks_[0]).tau + ticks_[0][1].h
    mag = np.abs(tau_c) * rng.uniform(0.5 * bind, 1.5 * bind, N) + 1.0
    return ticks_, TorqueLimits(-mag, mag)


def test_warm_start_is_used_on_a_slowly_varying_sequence():
    rng = np.random.default_rng(500)
    dims = [3, 1, 7]
    ticks, limits = varying_sequence(rng, dims, 300, speed=1.0, bind=0.7)
    # (ProxSuite alone: with the active-set method first, ProxSuite only finishes what that
    # cannot decide, and cold)
    warm_solver = CascadeQPSolver(dims, qp_engine="proxsuite")
    warm, cold, bound = [], [], 0
    for k, (terms, dyn) in enumerate(ticks):
        sol = warm_solver.solve(terms, dyn, limits=limits)
        fresh = CascadeQPSolver(dims, qp_engine="proxsuite").solve(terms, dyn, limits=limits)  # new
        assert "not solved" not in sol.message, sol.message
        assert np.linalg.norm(sol.tau - fresh.tau) <= 1e-6 * max(np.linalg.norm(fresh.tau), 1)
        bound += "saturated" in sol.message
        if k:
            warm.append(sol.iterations)
            cold.append(fresh.iterations)
    warm, cold = np.array(warm), np.array(cold)
    print(
        f"Newton steps per level over {len(warm)} ticks ({bound} with a limit binding): "
        f"warm median {np.median(warm, 0)} max {warm.max(0)}; "
        f"cold median {np.median(cold, 0)} max {cold.max(0)}"
    )
    assert bound >= 100
    assert np.all(np.median(warm, 0) < np.median(cold, 0))
    assert np.median(warm, 0).sum() <= 0.6 * np.median(cold, 0).sum()


def test_fast_varying_binding_sequences_rarely_leave_a_level_unsolved():
    """Sequences 100× faster (each tick nearly a jump for the warm start) with limits binding:
    the cold retry after ``cleanup``, the pinned slivers and the disabled infeasibility test
    keep unsolved ticks rare (measured 1 of 2,400; without ``cleanup`` 21, with ProxSuite's
    infeasibility test 19). The output always stays within the limits."""
    rng = np.random.default_rng(501)
    unsolved = total = 0
    for dims in ([3, 2, 7], [3, 1, 3, 7]):
        for bind in (0.3, 0.6, 0.9, 1.2):
            ticks, limits = varying_sequence(rng, dims, 300, speed=300.0, bind=bind)
            solver = CascadeQPSolver(dims)
            for terms, dyn in ticks:
                sol = solver.solve(terms, dyn, limits=limits)
                tau_c = sol.tau + dyn.h
                assert np.all(tau_c <= limits.upper + 1e-9)
                assert np.all(tau_c >= limits.lower - 1e-9)
                unsolved += not sol.solved
                total += 1
    print(f"fast sequences: {unsolved} of {total} ticks with a level not solved")
    assert unsolved <= 0.003 * total


def test_warm_start_recovers_from_a_jump():
    """A new random problem after a slow sequence: the warm start fails over to a cold solve."""
    rng = np.random.default_rng(502)
    dims = [3, 1, 7]
    ticks, limits = varying_sequence(rng, dims, 50, speed=1.0, bind=0.7)
    solver = CascadeQPSolver(dims)
    for terms, dyn in ticks:
        solver.solve(terms, dyn, limits=limits)
    agreed = 0
    for _ in range(20):
        terms, dyn = random_problem(rng, dims, force=30.0)
        sol = solver.solve(terms, dyn, limits=limits)
        fresh = CascadeQPSolver(dims).solve(terms, dyn, limits=limits)
        tau_c = sol.tau + dyn.h
        assert np.all(tau_c <= limits.upper + 1e-9) and np.all(tau_c >= limits.lower - 1e-9)
        if sol.solved and fresh.solved:
            assert np.linalg.norm(sol.tau - fresh.tau) <= 1e-6 * max(np.linalg.norm(fresh.tau), 1)
            agreed += 1
    assert agreed >= 18


def test_infeasible_joint_rows_are_found_and_widened_at_once(monkeypatch):
    """Where level 1's joint rows and the torque box cannot both hold (random states of
    lateral.yaml: joints near their limits at speed), the rows' least violation says so after
    one chunk of the cold solve, and before any where the rows did not hold at the last solve,
    and the level widens at once: the same torques, statuses and messages as when every chunk
    is spent first (FIRST_CHUNKS beyond the budget is the behaviour without the check) or one
    chunk always is, in fewer Newton steps than either. (ProxSuite alone: the active-set
    method, which comes first otherwise, proves such rows infeasible itself.)"""
    from pathlib import Path

    import hqp.solvers.infeasibility as infeasibility

    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[1] / "bench"))
    from worst_case import states  # (bench/worst_case.py's random states)

    scenario = hqp.load_scenario(Path(__file__).resolve().parents[1] / "configs" / "lateral.yaml")
    robot = hqp.build_robot(scenario.robot)

    def run():
        controller = hqp.build_controller(scenario, "cascade_qp", robot=robot, backend="python")
        controller.solver.qp_engine = "proxsuite"
        rng = np.random.default_rng(3)
        samples = states("random", robot, scenario, rng, 12)
        # (the observer integrates the torque the drives report: as in a run, the last command)
        return [
            controller.compute(t, q, v, np.zeros(robot.nq), reported_torque(controller))
            for t, q, v in samples
        ]

    checked = run()
    monkeypatch.setattr(infeasibility, "FIRST_CHUNKS_AFTER_INFEASIBLE", 1)
    one_chunk = run()
    monkeypatch.setattr(infeasibility, "FIRST_CHUNKS", 10**6)
    monkeypatch.setattr(infeasibility, "FIRST_CHUNKS_AFTER_INFEASIBLE", 10**6)
    exhaustive = run()
    widened, steps, steps_one = 0, 0, 0
    for a, c, b in zip(checked, one_chunk, exhaustive, strict=True):
        for x in (a, c):
            assert np.abs(x.tau_c - b.tau_c).max() <= 1e-12 * np.abs(b.tau_c).max()
            assert x.solution.statuses == b.solution.statuses
            assert x.solution.solved and x.solution.message == b.solution.message
        if "widened" in b.solution.message:
            widened += 1
            assert a.solution.iterations[0] < b.solution.iterations[0] / 3
            steps += a.solution.iterations[0]
            steps_one += c.solution.iterations[0]
    assert widened >= 3  # (the states exercise the check)
    assert steps < 0.7 * steps_one, (steps, steps_one)  # (measured: 409 against 854)
