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
least squares on the multipliers decides there. It returns None (keep ProxSuite's answer) if
the active set does not settle: then nothing is claimed beyond ProxSuite's tolerance.
"""

from __future__ import annotations

import numpy as np

#: a row within this fraction of (1 + |bound|) of a bound starts in the active set
ACTIVE_TOL = 1e-6
#: the polished point may leave a constraint by this fraction of (1 + |bound|) (rounding)
FEASIBILITY_TOL = 1e-9
#: how many rows may enter or leave the active set before the polish gives up
MAX_CHANGES = 8


def polish(arrays: tuple, rank: int, x: np.ndarray) -> np.ndarray | None:
    """The exact optimum near ``x`` of the QP of ``arrays`` (``LevelProblem.qp_arrays``:
    P, c, A, b, C, l, u[, lb, ub]), of which the first ``rank`` rows of A are independent;
    None where the active set does not settle (module docstring)."""
    P, c, A, b, C, l, u, *box = arrays
    N = P.shape[0]
    rows, low, high = [], [], []  # every inequality as a row with its two bounds
    if C is not None and C.shape[0]:
        rows.append(C)
        low.append(l)
        high.append(u)
    if box:
        rows.append(np.eye(N))
        low.append(box[0])
        high.append(box[1])
    if not rows:
        return None
    G, lo, hi = np.vstack(rows), np.concatenate(low), np.concatenate(high)
    E0, e0 = A[:rank], b[:rank]
    fixed = lo == hi  # a pinned variable or row: always active, its multiplier of either sign
    # the active set: +1 at the upper bound, −1 at the lower one, 0 free
    side = _touching(G @ x, lo, hi, ACTIVE_TOL)
    side[fixed] = 1
    for _ in range(MAX_CHANGES + 1):
        active = np.flatnonzero(side)
        E = np.vstack([E0, G[active]])
        e = np.concatenate([e0, np.where(side[active] > 0, hi[active], lo[active])])
        m = E.shape[0]
        K = np.block([[P, E.T], [E, np.zeros((m, m))]])
        rhs = np.concatenate([-c, e])
        # least squares: active rows may depend on each other or on A's (a pinned joint, a
        # row in the span of the equalities); x is still unique (P is positive definite),
        # the multipliers are then the least-norm ones
        solution = np.linalg.lstsq(K, rhs, rcond=None)[0]
        if np.abs(K @ solution - rhs).max() > 1e-9 * (1.0 + np.abs(rhs).max()):
            return None  # inconsistent: the active rows cannot all hold
        x_new, multipliers = solution[:N], solution[N + E0.shape[0] :]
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
        # each side relative to its own bound (the other may be "infinite", 1e30)
        over = np.maximum((g - hi) / (1.0 + np.abs(hi)), (lo - g) / (1.0 + np.abs(lo)))
        over[active] = -np.inf
        k = int(np.argmax(over))
        if over[k] > FEASIBILITY_TOL:
            side[k] = 1 if g[k] > hi[k] else -1
            continue
        return x_new
    return None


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
