"""An active-set polish of a level QP's solution: ProxSuite's answer made the exact KKT point.

ProxSuite stops at its tolerance on the residuals, and a warm-started solve can stop with δ
some 1e-5 N m away from the optimum where bounds are active (measured on the cascade's levels;
bench/README.md). Where the set of active constraints is right, the optimum is the solution of
one linear system, the KKT conditions with those constraints as equalities:

    [P  Eᵀ] [x]   [−c]        E = [A; G_W]: the equality rows and the active rows (each at
    [E  0 ] [λ] = [ e]        the bound it touches), e their right-hand sides

and it is the QP's optimum if x meets every other constraint and each active row's multiplier
has the sign of the bound it holds (≥ 0 at an upper bound, ≤ 0 at a lower one: ProxSuite's
convention, P x + c + Aᵀy + Cᵀz = 0). ``polish`` starts from the rows x touches (within
``ACTIVE_TOL`` of a bound), and then, as a primal-dual active-set method does, frees the row
with the most wrong multiplier or adds the most violated one, for at most ``MAX_CHANGES``
steps. At a degenerate vertex (more active rows than variables: δ = 0 pinned by the box and
the equalities) the least-norm multipliers may have wrong signs while others do not: bounded
least squares on the multipliers decides there. Where the active rows contradict each other
(rows that only touch their bounds), the one farthest from its bound is freed. It returns None
(keep ProxSuite's answer) if the active set does not settle: then nothing is claimed beyond
ProxSuite's tolerance. The point it returns is feasible to rounding, meets the active rows to
rounding, and has multipliers of the right signs: the certified optimum, whatever point it
started from (the cascade also uses it to finish a level whose ProxSuite solve stalled).
"""

from __future__ import annotations

import numpy as np

from hqp.core.contract import LevelQP

#: a row within this fraction of (1 + |bound|) of a bound starts in the active set
ACTIVE_TOL = 1e-6
#: the polished point may leave a constraint by this fraction of (1 + |bound| + the size of the
#: row's terms): rounding only. A looser tolerance let a row at its bound stay inactive 1e-10
#: beyond it, which moved the other joints' torques by 5e-7 N m through the equalities.
FEASIBILITY_TOL = 1e-12
#: singular values of the active rows below this fraction of the largest count as dependent
RANK_TOL = 1e-12
#: how many rows may enter or leave the active set before the polish gives up
MAX_CHANGES = 8


def polish(qp: LevelQP, rank: int, x: np.ndarray) -> np.ndarray | None:
    """The exact optimum near ``x`` of ``qp``, of which the first ``rank`` rows of A are
    independent; None where the active set does not settle (module docstring)."""
    P, c, A, b = qp.P, qp.c, qp.A, qp.b
    N = P.shape[0]
    G, lo, hi = two_sided_rows(qp)
    if not G.shape[0]:
        return None
    E0, e0 = A[:rank], b[:rank]
    fixed = lo == hi  # a pinned variable or row: always active, its multiplier of either sign
    # the active set: +1 at the upper bound, −1 at the lower one, 0 free
    side = _touching(G @ x, lo, hi, ACTIVE_TOL)
    side[fixed] = 1
    first_box = G.shape[0] - (N if qp.has_box else 0)  # variable j's box is row first_box + j
    point = x  # where the active rows were last chosen
    for _ in range(MAX_CHANGES + 1):
        active = np.flatnonzero(side)
        solved = _kkt(P, c, E0, e0, G, lo, hi, side, active, first_box)
        if solved is None:
            # the active rows cannot all hold (rows that only touch their bounds near a
            # degenerate vertex): free the one farthest from its bound at the last point
            free = active[~fixed[active]]
            if not free.size:
                return None
            g = G[free] @ point
            gap = np.where(side[free] > 0, hi[free] - g, g - lo[free])
            side[free[int(np.argmax(gap / (1.0 + np.abs(g))))]] = 0
            continue
        x_new, multipliers = solved
        point = x_new
        scale = 1.0 + np.abs(multipliers).max(initial=0.0)
        wrong = -side[active] * multipliers  # > 0 where a multiplier has the wrong sign
        wrong[fixed[active]] = -np.inf
        if (
            wrong.size
            and wrong.max() > 1e-12 * scale
            and not _signed_multipliers_exist(
                P @ x_new + c, E0, G[active], side[active], fixed[active]
            )
        ):
            side[active[int(np.argmax(wrong))]] = 0
            continue
        g = G @ x_new
        # each side relative to its own bound (the other may be "infinite", 1e30) and to the
        # size of the row's terms, the scale of its rounding error
        size = 1.0 + np.abs(G) @ np.abs(x_new)
        over = np.maximum((g - hi) / (size + np.abs(hi)), (lo - g) / (size + np.abs(lo)))
        over[active] = -np.inf
        k = int(np.argmax(over))
        if over[k] > FEASIBILITY_TOL:
            side[k] = 1 if g[k] > hi[k] else -1
            continue
        return x_new
    return None


def refine(qp: LevelQP, rank: int, active: np.ndarray, sides: np.ndarray) -> np.ndarray | None:
    """The KKT point of ``qp`` with the rows ``active`` of [C; I] held at their
    bounds (``sides``: +1 the upper, −1 the lower one) as equalities, for an active set known
    to be right and independent (``hqp.solvers.active_set``'s): the active box rows fix their
    variables exactly, as in the polish; the other active rows E x = e are met by a QR factorisation
    of Eᵀ, and the objective minimised over E's null space. None where the rows are dependent or
    the reduced objective is not positive definite."""
    P, c, C, l, u = qp.P, qp.c, qp.C, qp.l, qp.u
    N, k = qp.n_var, qp.n_in
    x, free = np.zeros(N), np.ones(N, dtype=bool)
    rows, values = [qp.A[:rank]], [qp.b[:rank]]
    for r, s in zip(active, sides, strict=True):
        if r >= k:  # a box row
            assert qp.box_lower is not None and qp.box_upper is not None  # (only with a box)
            x[r - k] = qp.box_upper[r - k] if s > 0 else qp.box_lower[r - k]
            free[r - k] = False
        else:
            assert C is not None and l is not None and u is not None  # (r < k: C has rows)
            rows.append(C[r][None])
            values.append(np.array([u[r] if s > 0 else l[r]]))
    E = np.vstack(rows)
    e = np.concatenate(values) - E[:, ~free] @ x[~free]
    Ef, Pf = E[:, free], P[np.ix_(free, free)]
    cf = c[free] + P[np.ix_(free, ~free)] @ x[~free]
    m, nf = Ef.shape
    if m > nf:
        return None
    Q, R = np.linalg.qr(Ef.T, mode="complete")  # Efᵀ = Q [R₁; 0]
    d = np.abs(np.diag(R[:m]))
    if m and not d.min() > RANK_TOL * d.max():
        return None
    xf = Q[:, :m] @ np.linalg.solve(R[:m].T, e)  # E_f x_f = R₁ᵀ Q₁ᵀ x_f = e
    Z = Q[:, m:]
    if Z.shape[1]:
        try:
            L = np.linalg.cholesky(Z.T @ Pf @ Z)
        except np.linalg.LinAlgError:
            return None
        w = np.linalg.solve(L.T, np.linalg.solve(L, -(Z.T @ (Pf @ xf + cf))))
        xf = xf + Z @ w
    x[free] = xf
    return x


def two_sided_rows(qp: LevelQP) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(G, lo, hi): every inequality of ``qp`` as a row with its two bounds, C's then the
    box's (the rows of [C; I])."""
    N = qp.n_var
    rows, low, high = [np.zeros((0, N))], [np.zeros(0)], [np.zeros(0)]
    if qp.C is not None and qp.l is not None and qp.u is not None and qp.C.shape[0]:
        rows.append(qp.C)
        low.append(qp.l)
        high.append(qp.u)
    if qp.box_lower is not None and qp.box_upper is not None:
        rows.append(np.eye(N))
        low.append(qp.box_lower)
        high.append(qp.box_upper)
    return np.vstack(rows), np.concatenate(low), np.concatenate(high)


def _kkt(P, c, E0, e0, G, lo, hi, side, active, first_box):
    """(x, the active rows' multipliers) of the KKT system with the active rows as equalities,
    or None if the active rows cannot all hold.

    The active box rows fix their variables exactly at their bounds and are eliminated: near a
    vertex the whole KKT matrix can be ill-conditioned (cond 1e10 measured), and solving it
    whole left a bound 1e-10 off, which moved other variables by 5e-7 through the equalities.
    The other active rows E x = e are then solved by a null-space method: a particular solution
    (to rounding, or the rows contradict each other: e.g. more rows than variables at a vertex,
    where least squares would return a compromise that holds none of them), then the objective
    over E's null space; x is unique where P is positive definite on it. Where the rows depend
    on each other the multipliers are the least-norm ones."""
    N = P.shape[0]
    value = np.where(side[active] > 0, hi[active], lo[active])
    at_box = active >= first_box
    fixed_vars = active[at_box] - first_box
    free = np.ones(N, dtype=bool)
    free[fixed_vars] = False
    x = np.zeros(N)
    x[fixed_vars] = value[at_box]
    E = np.vstack([E0, G[active[~at_box]]])  # the equalities and the active general rows
    e = np.concatenate([e0, value[~at_box]]) - E[:, ~free] @ x[~free]
    Ef = E[:, free]
    Pf = P[np.ix_(free, free)]
    cf = c[free] + P[np.ix_(free, ~free)] @ x[~free]  # (n_f,) the linear term on the free ones
    U, sigma, Vt = np.linalg.svd(Ef)  # (full: Vt's last rows span the null space)
    r = int(np.sum(sigma > RANK_TOL * sigma[0])) if sigma.size and sigma[0] > 0.0 else 0
    xf = Vt[:r].T @ ((U[:, :r].T @ e) / sigma[:r])
    held = 1e-12 * (1.0 + np.abs(Ef) @ np.abs(xf) + np.abs(e))
    if np.any(np.abs(Ef @ xf - e) > held):
        return None
    Z = Vt[r:].T  # (n_f, n_f − r)
    if Z.shape[1]:
        # (least squares: P is only semidefinite on an inequality level's slack whose row
        # has no inertia, J = 0)
        reduced = Z.T @ Pf @ Z
        xf = xf + Z @ np.linalg.lstsq(reduced, -(Z.T @ (Pf @ xf + cf)), rcond=None)[0]
    gradient = Pf @ xf + cf
    y = -(U[:, :r] @ ((Vt[:r] @ gradient) / sigma[:r]))  # Efᵀ y = −gradient, least norm
    if np.abs(Ef.T @ y + gradient).max(initial=0.0) > 1e-9 * (
        1.0 + np.abs(gradient).max(initial=0.0)
    ):
        return None
    x[free] = xf
    multipliers = np.zeros(active.size)
    multipliers[~at_box] = y[E0.shape[0] :]
    # a box row's multiplier balances the gradient of its variable
    multipliers[at_box] = -(P @ x + c + E.T @ y)[fixed_vars]
    return x, multipliers


def _touching(g: np.ndarray, lo: np.ndarray, hi: np.ndarray, tol: float) -> np.ndarray:
    """+1 where g is within tol (1 + |bound|) of hi, −1 of lo (the nearer one), else 0."""
    up = (hi - g) <= tol * (1.0 + np.abs(hi))
    down = (g - lo) <= tol * (1.0 + np.abs(lo))
    side = np.zeros(g.size, dtype=int)
    side[down] = -1
    side[up & ~(down & ((g - lo) < (hi - g)))] = 1
    return side


def _signed_multipliers_exist(
    gradient: np.ndarray, E0: np.ndarray, G: np.ndarray, side: np.ndarray, fixed: np.ndarray
) -> bool:
    """Whether gradient + E0ᵀ y + Gᵀ z = 0 has a solution with each z of its row's sign (≥ 0
    at an upper bound, ≤ 0 at a lower one, free where pinned): where the active rows are
    dependent (a degenerate vertex: more of them than variables) the least-norm multipliers
    may have wrong signs while others do not. Bounded least squares decides."""
    from scipy.optimize import lsq_linear

    E = np.vstack([E0, G])
    lower = np.concatenate([np.full(E0.shape[0], -np.inf), np.where(side > 0, 0.0, -np.inf)])
    upper = np.concatenate([np.full(E0.shape[0], np.inf), np.where(side < 0, 0.0, np.inf)])
    lower[E0.shape[0] :][fixed] = -np.inf
    upper[E0.shape[0] :][fixed] = np.inf
    fit = lsq_linear(E.T, -gradient, bounds=(lower, upper), method="bvls")
    residual = float(np.abs(E.T @ fit.x + gradient).max())
    return residual <= 1e-9 * (1.0 + float(np.abs(gradient).max()))
