"""hqp.solvers.polish: ProxSuite's answer of a QP made the exact KKT point, checked against an
independent solve (daqp, a dual active-set solver, with tight tolerances) and against the KKT
conditions themselves."""

from __future__ import annotations

import numpy as np
import qpsolvers
from proxsuite import proxqp

from hqp.core.contract import LevelQP
from hqp.solvers.levels import INFINITY
from hqp.solvers.polish import polish


def random_qp(rng, n=7, n_eq=2, n_in=3):
    """A strictly convex QP with equalities, two-sided and one-sided rows and a box, whose
    optimum has some bounds active (its unconstrained optimum lies outside the box)."""
    R = rng.normal(size=(n, n))
    P = R @ R.T + 0.1 * np.eye(n)
    c = rng.normal(scale=10.0, size=n)
    A = rng.normal(size=(n_eq, n))
    b = np.zeros(n_eq)
    C = rng.normal(size=(n_in, n))
    l = np.array([-0.5, -INFINITY, -1.0][:n_in])
    u = np.array([0.5, 0.3, INFINITY][:n_in])
    lb, ub = -np.ones(n), np.ones(n)
    return P, c, A, b, C, l, u, lb, ub


def proxsuite_solution(arrays, eps: float) -> tuple[np.ndarray, np.ndarray]:
    P, c, A, b, C, l, u, lb, ub = arrays
    qp = proxqp.dense.QP(P.shape[0], A.shape[0], C.shape[0], True)
    qp.settings.eps_abs, qp.settings.eps_rel, qp.settings.verbose = eps, 0.0, False
    qp.init(P, c, A, b, C, l, u, lb, ub)
    qp.solve()
    return qp.results.x.copy(), qp.results.z.copy()


def daqp_solution(arrays) -> np.ndarray:
    P, c, A, b, C, l, u, lb, ub = arrays
    G = np.vstack([C, -C])
    h = np.concatenate([u, -l])
    keep = np.abs(h) < 1e29  # daqp takes the one-sided rows as given
    x = qpsolvers.solve_qp(
        P, c, G=G[keep], h=h[keep], A=A, b=b, lb=lb, ub=ub, solver="daqp",
        primal_tol=1e-12, dual_tol=1e-12,
    )  # fmt: skip
    assert x is not None
    return x


def test_the_polished_point_is_the_optimum_from_a_loose_proxsuite_answer():
    rng = np.random.default_rng(0)
    settled = 0
    for _ in range(200):
        arrays = random_qp(rng)
        x, _ = proxsuite_solution(arrays, eps=1e-5)  # a loose answer, as a warm start gives
        reference = daqp_solution(arrays)
        exact = polish(LevelQP(*arrays), rank=2, x=x)
        if exact is None:
            continue
        settled += 1
        scale = 1.0 + np.abs(reference).max()
        assert np.abs(exact - reference).max() <= 1e-9 * scale
    assert settled >= 190


def test_the_polished_point_meets_the_kkt_conditions():
    """Feasible, and stationary with multipliers of the right signs on the rows it touches
    (found here by bounded least squares, independently of the polish's own active set)."""
    from scipy.optimize import lsq_linear

    rng = np.random.default_rng(1)
    for _ in range(100):
        arrays = random_qp(rng)
        P, c, A, b, C, l, u, lb, ub = arrays
        x, _ = proxsuite_solution(arrays, eps=1e-6)
        exact = polish(LevelQP(*arrays), rank=2, x=x)
        if exact is None:
            continue
        assert np.abs(A @ exact - b).max() <= 1e-10
        g = C @ exact
        assert np.all(g <= u + 1e-10) and np.all(g >= l - 1e-10)
        assert np.all(exact <= ub + 1e-10) and np.all(exact >= lb - 1e-10)
        # the rows that touch a bound, and the sign their multiplier must have
        rows = [A]
        lower, upper = [np.full(A.shape[0], -np.inf)], [np.full(A.shape[0], np.inf)]
        for G, lo, hi, value in ((C, l, u, g), (np.eye(len(exact)), lb, ub, exact)):
            for k in range(G.shape[0]):
                if abs(value[k] - hi[k]) <= 1e-9:
                    rows.append(G[k : k + 1])
                    lower.append([0.0])
                    upper.append([np.inf])
                elif abs(value[k] - lo[k]) <= 1e-9:
                    rows.append(G[k : k + 1])
                    lower.append([-np.inf])
                    upper.append([0.0])
        E = np.vstack(rows)
        fit = lsq_linear(
            E.T, -(P @ exact + c), bounds=(np.concatenate(lower), np.concatenate(upper))
        )
        residual = np.abs(P @ exact + c + E.T @ fit.x).max()
        assert residual <= 1e-8 * (1.0 + np.abs(c).max()), residual


def test_an_answer_without_active_bounds_stays_as_the_unconstrained_optimum():
    rng = np.random.default_rng(2)
    P, c, A, b, C, l, u, lb, ub = random_qp(rng)
    far = (P, 1e-3 * c, A, b, C, l - 1e3, u + 1e3, lb - 1e3, ub + 1e3)
    x, _ = proxsuite_solution(far, eps=1e-6)
    exact = polish(LevelQP(*far), rank=2, x=x)
    assert exact is not None
    np.testing.assert_allclose(exact, daqp_solution(far), atol=1e-12)
