"""The dual active-set solve (hqp.solvers.active_set): the exact optimum of random level-shaped QPs,
checked by its KKT conditions independently of the method; infeasible rows proved so where an
independent least-violation solve finds them infeasible, and never where it does not."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import compiled_core
from scipy.optimize import linprog

from hqp.core.contract import LevelQP
from hqp.solvers.active_set import FAILED, INFEASIBLE, SOLVED, dual_active_set, inequality_rows
from hqp.solvers.levels import INFINITY
from hqp.solvers.polish import refine


def random_qp(rng: np.random.Generator, infeasible: bool = False) -> tuple[LevelQP, int]:
    """A QP shaped like a level's: P positive definite (condition up to 1e5, as M⁻¹), a few
    independent equalities through 0, two-sided and one-sided rows, a box around 0 with a
    pinned variable now and then; ``infeasible``: rows pushed away from 0."""
    N = int(rng.integers(3, 12))
    me = int(rng.integers(0, N - 1))
    k = int(rng.integers(0, 2 * N))
    Q, _ = np.linalg.qr(rng.normal(size=(N, N)))
    P = Q @ np.diag(np.logspace(0, rng.uniform(0, 5), N)) @ Q.T
    c = rng.normal(size=N) * 10.0
    A = rng.normal(size=(me, N))
    C = rng.normal(size=(k, N))
    l, u = -rng.uniform(0, 2, k), rng.uniform(0, 2, k)
    u[: k // 3] = INFINITY  # one-sided rows
    if infeasible:
        l = l + rng.uniform(2, 6)
    lb, ub = -rng.uniform(0.1, 2, N), rng.uniform(0.1, 2, N)
    if rng.random() < 0.2:
        lb[0] = ub[0] = 0.0
    return LevelQP(P, c, A, np.zeros(me), C, l, u, lb, ub), me


def kkt_residual(qp: LevelQP, x: np.ndarray) -> tuple[float, float]:
    """(the largest violation of a constraint, the KKT stationarity residual with the best
    multipliers of the right signs on the rows active at x), by bounded least squares."""
    from scipy.optimize import lsq_linear

    P, c, A, b = qp.P, qp.c, qp.A, qp.b
    G, f = inequality_rows(qp)  # G x ≥ f
    violation = max(np.max(f - G @ x, initial=0.0), np.abs(A @ x - b).max(initial=0.0))
    active = np.abs(G @ x - f) <= 1e-9 * (1.0 + np.abs(f))
    E = np.vstack([A, G[active]])
    lower = np.concatenate([np.full(A.shape[0], -np.inf), np.zeros(int(active.sum()))])
    gradient = P @ x + c  # = Eᵀ y with y ≥ 0 on the active inequalities
    if E.shape[0] == 0:
        return violation, float(np.abs(gradient).max())
    fit = lsq_linear(E.T, gradient, bounds=(lower, np.full(E.shape[0], np.inf)))
    return violation, float(np.abs(E.T @ fit.x - gradient).max())


def rows_feasible(qp: LevelQP) -> bool:
    """Whether the constraints have a point, by an LP (an independent method)."""
    P, A, b, lb, ub = qp.P, qp.A, qp.b, qp.box_lower, qp.box_upper
    G, f = inequality_rows(LevelQP(P, qp.c, A, b, qp.C, qp.l, qp.u))  # (the rows C only)
    result = linprog(
        np.zeros(P.shape[0]), A_ub=-G if G.size else None, b_ub=-f if G.size else None,
        A_eq=A if A.size else None, b_eq=b if A.size else None,
        bounds=list(zip(lb, ub, strict=True)), method="highs",
    )  # fmt: skip
    return result.status == 0


@pytest.mark.parametrize("seed", range(4))
def test_the_solution_is_the_kkt_point(seed):
    rng = np.random.default_rng(seed)
    solved = 0
    for _ in range(150):
        qp, rank = random_qp(rng)
        status, x, steps, active, sides = dual_active_set(qp, rank)
        assert status in (SOLVED, INFEASIBLE, FAILED)
        if status != SOLVED:
            continue
        solved += 1
        assert x is not None and steps >= 0
        scale = 1.0 + np.abs(qp.c).max() + np.abs(qp.P @ x).max()
        violation, stationarity = kkt_residual(qp, x)
        assert violation <= 1e-9 * (1.0 + np.abs(x).max())
        assert stationarity <= 1e-8 * scale
        # its active set, solved once more as the KKT system (the cascade's refinement): the
        # same point, with its active box rows exactly at their bounds
        exact = refine(qp, rank, active, sides)
        assert exact is not None
        np.testing.assert_allclose(exact, x, rtol=0, atol=1e-8 * (1.0 + np.abs(x).max()))
        N, k = x.size, qp.n_in
        at_box = active >= k
        assert qp.box_lower is not None and qp.box_upper is not None
        bounds = np.where(
            sides[at_box] > 0, qp.box_upper[active[at_box] - k], qp.box_lower[active[at_box] - k]
        )
        assert np.array_equal(exact[active[at_box] - k], bounds) and N == qp.P.shape[0]
    assert solved >= 100


def test_infeasible_only_where_no_point_exists():
    rng = np.random.default_rng(7)
    proved = 0
    for k in range(300):
        qp, rank = random_qp(rng, infeasible=k % 2 == 0)
        status, *_ = dual_active_set(qp, rank)
        feasible = rows_feasible(qp)
        if status == INFEASIBLE:
            proved += 1
            assert not feasible
        elif status == SOLVED:
            assert feasible
    assert proved >= 50


def test_it_refuses_what_it_cannot_solve():
    P = np.diag([1.0, -1.0])  # not positive definite
    qp = LevelQP(P, np.zeros(2), np.zeros((0, 2)), np.zeros(0))
    assert dual_active_set(qp, 0)[:3] == (FAILED, None, 0)
    P = np.eye(2)
    A = np.array([[1.0, 0.0], [2.0, 0.0]])  # dependent equalities
    qp = LevelQP(P, np.zeros(2), A, np.zeros(2))
    assert dual_active_set(qp, 2)[0] == FAILED


def test_without_constraints_it_is_the_unconstrained_minimum():
    rng = np.random.default_rng(3)
    X = rng.normal(size=(5, 5))
    P, c = X @ X.T + np.eye(5), rng.normal(size=5)
    qp = LevelQP(P, c, np.zeros((0, 5)), np.zeros(0))
    status, x, steps, *_ = dual_active_set(qp, 0)
    assert status == SOLVED and steps == 0
    np.testing.assert_allclose(x, np.linalg.solve(P, -c), rtol=1e-12, atol=1e-12)


def test_a_box_alone_gives_the_clipped_minimum_of_a_diagonal_objective():
    P, c = np.diag([1.0, 2.0, 4.0]), np.array([-3.0, 1.0, -0.2])
    lb, ub = np.array([-1.0, -0.25, -1.0]), np.array([1.0, 1.0, 1.0])
    qp = LevelQP(P, c, np.zeros((0, 3)), np.zeros(0), box_lower=lb, box_upper=ub)
    status, x, steps, *_ = dual_active_set(qp, 0)
    assert status == SOLVED and steps == 2
    np.testing.assert_allclose(x, np.clip(-c / np.diag(P), lb, ub), atol=1e-15)


@pytest.mark.parametrize(("bound", "expected"), [(-5e-10, SOLVED), (-5e-9, INFEASIBLE)])
def test_a_row_missed_by_rounding_at_a_vertex_is_left_out(bound, expected):
    """x₁ pinned at 0 by its box, and a row x₁ ≤ bound dependent on that bound: missed by
    rounding (a lower level's rows widened to contain δ = 0 by the levels above, which are exact
    to rounding only) it is left out and the vertex is the answer; missed by more than
    INFEASIBILITY_TOL, the rows are infeasible. (The row is added first, at x₁ = bound; the
    box's x₁ ≥ 0 is then the one that cannot be added.)"""
    P, c = np.eye(2), np.array([-1.0, -1.0])
    C, l, u = np.array([[1.0, 0.0]]), np.array([-INFINITY]), np.array([bound])
    lb, ub = np.array([0.0, -1.0]), np.array([0.0, 0.5])
    qp = LevelQP(P, c, np.zeros((0, 2)), np.zeros(0), C, l, u, lb, ub)
    status, x, *_ = dual_active_set(qp, 0)
    assert status == expected
    if expected == SOLVED:
        assert x is not None
        np.testing.assert_allclose(x, [bound, 0.5], atol=1e-15)


def test_the_compiled_method_is_the_python_one():
    """hqp/solvers/active_set.py and include/hqp/active_set.hpp, step by step the same method: the
    same statuses on random level-shaped QPs; where solved, the same steps, active rows and optimum
    to rounding, before and after the refinement. (Where the rows are infeasible, the steps
    through dependent rows before the proof differ by rounding: measured ±1-14 of 1,000.)"""
    core = compiled_core()
    rng = np.random.default_rng(11)
    compared = 0
    for k in range(300):
        qp, rank = random_qp(rng, infeasible=k % 3 == 0)
        feasible = k % 5 == 0
        ours = dual_active_set(qp, rank, feasible=feasible)
        status, x, steps, active, sides, refined = core.dual_active_set(
            qp.P, qp.c, qp.A, qp.b, qp.C, qp.l, qp.u, qp.box_lower, qp.box_upper, rank, feasible
        )
        assert (SOLVED, INFEASIBLE, FAILED)[status] == ours.status
        if ours.status != SOLVED:
            continue
        compared += 1
        assert steps == ours.steps
        assert ours.x is not None
        assert list(active) == list(ours.active) and list(sides) == list(ours.sides)
        size = 1.0 + np.abs(ours.x).max()
        np.testing.assert_allclose(x, ours.x, rtol=0, atol=1e-10 * size)
        exact = refine(qp, rank, ours.active, ours.sides)
        assert (refined is None) == (exact is None)
        if exact is not None:
            np.testing.assert_allclose(refined, exact, rtol=0, atol=1e-11 * size)
    assert compared >= 150
