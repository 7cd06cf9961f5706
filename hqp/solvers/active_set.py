"""A dual active-set solve of one level QP (Goldfarb and Idnani 1983, "A numerically stable dual
method for solving strictly convex quadratic programs", Mathematical Programming 27), the
cascade's cold solve (``hqp.solvers.cascade``).

    min ½ xᵀ P x + cᵀ x   s.t.  A x = b (its first ``rank`` rows independent),
                                l ≤ C x ≤ u,  lb ≤ x ≤ ub

P must be positive definite (each level's is: M⁻¹, or M⁻¹ plus a task term, or block-diagonal
with the slack's task inertia). The method starts at the unconstrained minimum, meets the
equalities, then adds the most violated inequality row at a time, dropping rows whose
multipliers would change sign, so that every iterate is dual feasible: it ends after finitely
many steps at the optimum, or at a row it cannot meet with the rows already active, which proves
the rows infeasible. That is what a cold level needs and ProxSuite's proximal method cannot
give: on these QPs (7 to 14 variables) a cold solve takes a few active-set steps where ProxSuite
took 50-450 Newton steps, and infeasible rows are found as such instead of by spending its
whole iteration budget (bench/README.md).

The factorisation is the paper's: J = L⁻ᵀ Q with P = L Lᵀ and R upper triangular, such that
the first q columns of J map the q active rows onto R; adding or dropping a row updates J and
R by Givens rotations. The C++ twin is ``include/hqp/active_set.hpp``, step by step the same.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from hqp.core.contract import LevelAnswer, LevelQP
from hqp.solvers.levels import INFINITY
from hqp.solvers.polish import refine

SOLVED, INFEASIBLE, FAILED = "solved", "infeasible", "failed"

#: an inequality row counts as violated where it misses its bound by more than this fraction of
#: (1 + |bound| + the size of the row's terms): the polish (``hqp.solvers.polish``) takes the point
#: to its own, tighter tolerance afterwards
VIOLATION_TOL = 1e-12
#: a row is taken as dependent on the active rows where the part of it outside their span, in
#: P's metric, is below this fraction of the whole (sin² of the angle between them)
DEPENDENCE_TOL = 1e-14
#: a row the method cannot add proves infeasibility only where it is violated by more than this
#: fraction of (1 + |bound| + the size of its terms); below, the row is held to that tolerance
#: already (a lower level's rows widened to contain δ = 0, the levels above accurate to rounding:
#: its feasible set can be that one point) and is left out
INFEASIBILITY_TOL = 1e-9
#: a row left out must be met to this fraction of (1 + |bound| + the size of its terms) at the
#: end. Where the rows are known to have a point (``feasible``: a lower level, whose rows are
#: widened to contain δ = 0), a row the method cannot add is left out however much it misses:
#: that is the rounding of a degenerate vertex (measured: rows missed by 1e-9 to 1e-8 at
#: vertices whose multipliers are 1e7 times the objective's scale, lateral.yaml's random states)
HELD_TOL = 1e-6
#: how many times the solve may start again without a row it left out (``dual_active_set``)
MAX_RESTARTS = 3
#: a bound at or beyond this magnitude is no bound (``hqp.solvers.levels.INFINITY``)
FAR = 0.5 * INFINITY


class Result(NamedTuple):
    """What ``dual_active_set`` found."""

    status: str  # SOLVED, INFEASIBLE or FAILED
    x: np.ndarray | None  # the optimum, where SOLVED
    steps: int  # the active-set steps taken (each a row added or dropped)
    active: np.ndarray  # the active rows, as rows of [C; I] (``hqp.solvers.polish.two_sided_rows``)
    sides: np.ndarray  # +1 where an active row is at its upper bound, −1 at its lower one


def dual_active_set(qp: LevelQP, rank: int, feasible: bool = False) -> Result:
    """(status, x, steps, active rows and their sides) for ``qp``, whose first ``rank`` rows
    of A are independent: status ``SOLVED`` with the optimum x, ``INFEASIBLE`` (x None) where the
    rows cannot all hold, ``FAILED`` (x None) where the method cannot decide (P not positive
    definite, dependent equalities, a step budget spent). ``steps``: the active-set steps taken
    (each a row added or dropped). ``feasible``: the rows are known to have a point (never
    ``INFEASIBLE``; HELD_TOL).

    A row that cannot be added but is met to INFEASIBILITY_TOL is left out; where partial
    steps towards it had already moved the iterate, the solve starts again without it (at most
    MAX_RESTARTS times), and it must still be met to HELD_TOL at the end."""
    P, c, A, b = qp.P, qp.c, qp.A, qp.b
    normals, bounds = inequality_rows(qp)
    origin, origin_side = row_origins(qp)
    none = np.zeros(0, dtype=int)
    try:
        L = np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        return Result(FAILED, None, 0, none, none)
    Linv_t = np.linalg.inv(L).T  # (N, N) L⁻ᵀ
    held: list[int] = []  # rows met to INFEASIBILITY_TOL that cannot be added: left out
    total = 0
    for _ in range(MAX_RESTARTS + 1):
        status, x, steps, restart, active = _solve(
            Linv_t, c, A, b, rank, normals, bounds, held, feasible
        )
        total += steps
        if not restart:
            if status == SOLVED and held and x is not None:
                missed = (bounds[held] - normals[held] @ x) / (
                    1.0 + np.abs(bounds[held]) + np.abs(normals[held]) @ np.abs(x)
                )
                if missed.max() > HELD_TOL:
                    return Result(FAILED, None, total, none, none)
            if status != SOLVED:
                return Result(status, None, total, none, none)
            rows = np.array(active, dtype=int)
            return Result(status, x, total, origin[rows], origin_side[rows])
    return Result(FAILED, None, total, none, none)


class ActiveSetLevels:
    """The dual active-set method as a ``LevelSolver`` (``hqp.core.contract``): cold every time,
    no state across ticks; ``budget`` and ``resume`` do not apply (it ends in one go)."""

    name = "active_set"

    def forget(self, level: int) -> None:
        pass

    def solve(
        self,
        level: int,
        qp: LevelQP,
        rank: int,
        eps: float,
        budget: int | None = None,
        resume: bool = False,
        feasible: bool = False,
    ) -> LevelAnswer:
        """``qp`` by ``dual_active_set`` (``eps`` is not used: the method ends at the exact
        optimum, its KKT point to rounding), refined by one KKT solve on its active set: its
        active box rows exact, its other active rows to rounding, as the polish leaves them (the
        method's own iterate carries the rounding of its updates, up to 1e-9 relative where a
        level's P or rows are ill-conditioned: the slack form's μ M⁻¹ beside the rows' inertia,
        near-dependent rows below binding limits), so that both backends agree to rounding.
        ``feasible``: as ``dual_active_set``'s."""
        if resume:
            return LevelAnswer(None, 0, FAILED)
        status, x, steps, active, sides = dual_active_set(qp, rank, feasible=feasible)
        if status != SOLVED or x is None:
            return LevelAnswer(None, steps, status, infeasible=status == INFEASIBLE)
        exact = refine(qp, rank, active, sides)
        return LevelAnswer(x if exact is None else exact, steps, status, converged=True)


def _solve(Linv_t, c, A, b, rank, normals, bounds, held, feasible):
    """(status, x, steps, restart, active rows) of one pass of the method (``dual_active_set``),
    ``held`` rows left out; ``restart``: a row was added to ``held`` after partial steps
    towards it."""
    N = Linv_t.shape[0]
    J = Linv_t.copy()  # L⁻ᵀ, then J Q
    R = np.zeros((N, N))
    mult = np.zeros(N)  # the active rows' multipliers, in the order they were added
    active: list[int] = []  # the active inequality rows (the equalities come first in R)
    x = _equalities(J, R, mult, -J @ (J.T @ c), A, b, rank)  # from the unconstrained minimum
    if x is None:
        return FAILED, None, 0, False, active
    q = rank
    steps, budget = 0, 4 * (bounds.size + N) + 10
    size = 1.0 + np.abs(bounds)
    while True:
        scale = size + np.abs(normals) @ np.abs(x)
        violation = (normals @ x - bounds) / scale
        violation[active] = np.inf
        violation[held] = np.inf
        p = int(np.argmin(violation)) if violation.size else -1
        if p < 0 or violation[p] >= -VIOLATION_TOL:
            return SOLVED, x, steps, False, active
        n, added = normals[p], 0.0
        while True:  # add row p, dropping the rows whose multipliers would change sign
            steps += 1
            if steps > budget:
                return FAILED, None, steps, False, active
            d = J.T @ n
            z = J[:, q:] @ d[q:]
            r = _back_substitute(R, d, q)
            t1, drop = np.inf, -1  # the partial step: the first active inequality to leave
            for j in range(rank, q):
                if r[j] > 0.0 and mult[j] / r[j] < t1:
                    t1, drop = mult[j] / r[j], j
            nz = float(z @ n)
            full = nz > DEPENDENCE_TOL * float(d @ d)
            if not full and drop < 0:
                missed = (bounds[p] - n @ x) / (size[p] + np.abs(n) @ np.abs(x))
                if missed > INFEASIBILITY_TOL and not feasible:
                    return INFEASIBLE, None, steps, False, active
                held.append(p)
                if added > 0.0:  # (partial steps towards it moved x: start again without it)
                    return FAILED, None, steps, True, active
                break
            t2 = (bounds[p] - n @ x) / nz if full else np.inf
            t = min(t1, t2)
            if full:
                x = x + t * z
            mult[:q] -= t * r
            added += t
            if full and t2 <= t1:
                q = _add(J, R, d, q)
                mult[q - 1] = added
                active.append(p)
                break
            q = _drop(J, R, mult, active, drop - rank, rank, q)


def _equalities(J, R, mult, x: np.ndarray, A, b, rank: int) -> np.ndarray | None:
    """The first ``rank`` rows of A x = b made active from x (J, R and the multipliers updated
    in place), each with a full step; None where one depends on those before it."""
    for q in range(rank):  # (never dropped)
        n = A[q]
        d = J.T @ n
        z = J[:, q:] @ d[q:]
        r = _back_substitute(R, d, q)
        nz = float(z @ n)
        if not nz > DEPENDENCE_TOL * float(d @ d):
            return None
        t = (b[q] - n @ x) / nz
        x = x + t * z
        mult[:q] -= t * r
        _add(J, R, d, q)
        mult[q] = t
    return x


def inequality_rows(qp: LevelQP) -> tuple[np.ndarray, np.ndarray]:
    """Every finite bound of ``qp`` as a row nᵀ x ≥ f: C's lower bounds, C's upper ones
    (negated), then the box's (the infinite ones, ``FAR``, left out)."""
    C, l, u, lb, ub = qp.C, qp.l, qp.u, qp.box_lower, qp.box_upper
    rows, values = [np.zeros((0, qp.n_var))], [np.zeros(0)]
    if C is not None and l is not None and u is not None and C.shape[0]:
        lower, upper = l > -FAR, u < FAR
        rows += [C[lower], -C[upper]]
        values += [l[lower], -u[upper]]
    if lb is not None and ub is not None:
        eye = np.eye(qp.n_var)
        lower, upper = lb > -FAR, ub < FAR
        rows += [eye[lower], -eye[upper]]
        values += [lb[lower], -ub[upper]]
    return np.vstack(rows), np.concatenate(values)


def row_origins(qp: LevelQP) -> tuple[np.ndarray, np.ndarray]:
    """For each row of ``inequality_rows``, in its order: its row of [C; I] (C's rows, then
    the box's), and +1 where it is that row's upper bound, −1 its lower one."""
    k, l, u, lb, ub = qp.n_in, qp.l, qp.u, qp.box_lower, qp.box_upper
    index, side = [np.zeros(0, dtype=int)], [np.zeros(0, dtype=int)]
    if k and l is not None and u is not None:
        for mask, s in ((l > -FAR, -1), (u < FAR, 1)):
            index.append(np.flatnonzero(mask))
            side.append(np.full(int(mask.sum()), s))
    if lb is not None and ub is not None:
        for mask, s in ((lb > -FAR, -1), (ub < FAR, 1)):
            index.append(k + np.flatnonzero(mask))
            side.append(np.full(int(mask.sum()), s))
    return np.concatenate(index), np.concatenate(side)


def _back_substitute(R: np.ndarray, d: np.ndarray, q: int) -> np.ndarray:
    """R[:q, :q]⁻¹ d[:q] (R upper triangular)."""
    r = np.zeros(q)
    for j in range(q - 1, -1, -1):
        r[j] = (d[j] - R[j, j + 1 : q] @ r[j + 1 :]) / R[j, j]
    return r


def _rotation(a: float, b: float) -> tuple[float, float, float]:
    """(h, c, s) with [c s; −s c] (a, b) = (h, 0)."""
    h = float(np.hypot(a, b))
    return (h, 1.0, 0.0) if h == 0.0 else (h, a / h, b / h)


def _rotate_columns(J: np.ndarray, j: int, k: int, c: float, s: float) -> None:
    """J's columns j, k ← c J_j + s J_k, −s J_j + c J_k."""
    first = J[:, j].copy()
    J[:, j] = c * first + s * J[:, k]
    J[:, k] = c * J[:, k] - s * first


def _add(J: np.ndarray, R: np.ndarray, d: np.ndarray, q: int) -> int:
    """Row with d = Jᵀ n made active: d[q+1:] rotated into d[q] (and J with it), d[:q+1]
    becomes R's column q. Returns the new q."""
    d = d.copy()
    for j in range(d.size - 1, q, -1):
        h, c, s = _rotation(d[j - 1], d[j])
        d[j - 1], d[j] = h, 0.0
        _rotate_columns(J, j - 1, j, c, s)
    R[: q + 1, q] = d[: q + 1]
    return q + 1


def _drop(J, R, mult, active: list[int], k: int, rank: int, q: int) -> int:
    """The k-th active inequality (column rank + k of R) made inactive: its column removed and
    R made triangular again by rotations of its rows (and J's columns). Returns the new q."""
    j0 = rank + k
    R[:, j0 : q - 1] = R[:, j0 + 1 : q]
    R[:, q - 1] = 0.0
    mult[j0 : q - 1] = mult[j0 + 1 : q]
    mult[q - 1] = 0.0
    del active[k]
    for j in range(j0, q - 1):
        h, c, s = _rotation(R[j, j], R[j + 1, j])
        top = R[j, j:q].copy()
        R[j, j:q] = c * top + s * R[j + 1, j:q]
        R[j + 1, j:q] = c * R[j + 1, j:q] - s * top
        R[j + 1, j] = 0.0
        R[j, j] = h
        _rotate_columns(J, j, j + 1, c, s)
    return q - 1
