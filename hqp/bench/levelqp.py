"""The cascade's level QPs, rebuilt, and the reference each is checked against.

In a replay of the cascade, every level's QP is rebuilt from the same inputs with the
formulation of ``hqp.cascade``'s docstring::

    min ½ δᵀ H δ − (H g_i)ᵀ δ    s.t.  A δ = 0,  lb ≤ δ ≤ ub
    H = M⁻¹,  g_i = J_iᵀ F_i,  A = rows B M⁻¹ / σ (``hqp.linalg.row_basis``),
    lb, ub = τ_min − ĥ − τ_{i−1}, τ_max − ĥ − τ_{i−1}   (bounds within PIN_TOL of 0 pinned)

and checked against the cascade's own δ_i. The reference is the closed form N_i g_i when it lies
in the box (it is then the QP's unique optimum), else the KKT point of the active set found by
the QP solvers (``hqp.bench.shootout``), polished by a direct solve and verified (primal
feasibility, multiplier signs).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..controller import Controller
from ..linalg import feedforward_force, row_basis
from ..solver import TorqueLimits
from .ticks import Recording, replay


@dataclass
class LevelQP:
    """One level QP of the cascade at one tick (see the module docstring); n = joints."""

    tick: int
    level: int
    H: np.ndarray  # (n, n) [1/(kg m²)]
    q: np.ndarray  # (n,) linear term −H g [rad/s²]
    A: np.ndarray  # (k, n) independent equality rows, b = 0
    n_eq: int  # the cascade's (zero-padded) equality count for this level
    lb: np.ndarray | None  # (n,) [N m]
    ub: np.ndarray | None
    free: np.ndarray  # (n,) the closed form N_i g_i [N m]
    cascade: np.ndarray  # (n,) the cascade's δ_i in the loop [N m]
    solutions: dict[str, np.ndarray | None] = field(default_factory=dict)
    reference: np.ndarray | None = None
    reference_kind: str = ""


def capture_level_qps(controller: Controller, rec: Recording, warmup: int, ticks: int):
    """Replay the cascade and rebuild every level QP of the timed ticks from the tick's inputs
    (terms, the state's M⁻¹ and Cholesky factor, ĥ, the cascade's τ_{i−1}); see the module
    docstring. Ticks where the cascade reported a level not solved are skipped (their δ is a
    fallback, not a QP solution); returns (QPs, skipped ticks)."""
    from .. import cascade

    pin_tol = getattr(cascade, "PIN_TOL", 1e-6)
    solver = controller.solver
    limits: TorqueLimits | None = getattr(solver, "limits", None)
    rank_tol = solver.rank_tol
    qps: list[LevelQP] = []
    skipped = 0

    def rebuild(k: int, out) -> None:
        nonlocal skipped
        if k < warmup:
            return
        if not out.solution.ok and "not solved" in out.solution.message:
            skipped += 1
            return
        st = controller.state
        H = 0.5 * (st.M_inv + st.M_inv.T)
        n = H.shape[0]
        if limits is not None:
            lo, hi = limits.lower - out.h, limits.upper - out.h
        tau = np.zeros(n)
        rows: list[np.ndarray] = []
        for i, (term, delta) in enumerate(zip(out.terms, out.solution.levels, strict=True)):
            above = np.vstack(rows) if rows else None
            F = feedforward_force(term, above, st.M_chol, rank_tol)
            g = term.J.T @ F
            A, free = np.zeros((0, n)), g
            if above is not None:
                basis = row_basis(above, st.M_chol, rank_tol)
                if basis.rank:
                    A = (basis.B @ H) / basis.sigma[:, None]
                    free = g - basis.B.T @ ((basis.B @ (H @ g)) / basis.sigma**2)
            lb = ub = None
            if limits is not None:
                lb, ub = lo - tau, hi - tau
                pin_lb, pin_ub = np.abs(lb) < pin_tol, np.abs(ub) < pin_tol
                if i == 0:
                    pin_lb, pin_ub = pin_lb & (lb < 0.0), pin_ub & (ub > 0.0)
                lb, ub = np.where(pin_lb, 0.0, lb), np.where(pin_ub, 0.0, ub)
            n_eq = min(sum(r.shape[0] for r in rows), n)
            qps.append(
                LevelQP(k, i, H, -H @ g, A, n_eq, lb, ub, free, np.array(delta, dtype=float))
            )
            tau = tau + delta
            rows.append(term.J)

    replay(controller, rec, warmup + ticks, rebuild)
    return qps, skipped


def _kkt_point(qp: LevelQP, lower: np.ndarray, upper: np.ndarray):
    """The minimiser with the bounds ``lower``/``upper`` (boolean masks) active, by one direct
    KKT solve, and its multipliers r = Hx + q + Aᵀλ on the fixed entries."""
    n = qp.H.shape[0]
    fixed = lower | upper
    x = np.zeros(n)
    x[lower], x[upper] = qp.lb[lower], qp.ub[upper]
    free = ~fixed
    k = qp.A.shape[0]
    Hf = qp.H[np.ix_(free, free)]
    Af = qp.A[:, free]
    K = np.block([[Hf, Af.T], [Af, np.zeros((k, k))]])
    rhs = np.concatenate(
        [-(qp.q[free] + qp.H[np.ix_(free, fixed)] @ x[fixed]), -qp.A[:, fixed] @ x[fixed]]
    )
    sol = np.linalg.lstsq(K, rhs, rcond=None)[0]
    x[free] = sol[: free.sum()]
    lam = sol[free.sum() :]
    r = qp.H @ x + qp.q + qp.A.T @ lam
    return x, r


def _certified(qp: LevelQP, x: np.ndarray, tol: float = 1e-9) -> np.ndarray | None:
    """Polish a candidate solution on its active set and return it if it meets the KKT
    conditions of the (strictly convex, hence uniquely solved) QP; else None."""
    scale = max(1.0, float(np.abs(qp.lb).max()), float(np.abs(qp.ub).max()))
    lower = np.abs(x - qp.lb) <= 1e-7 * scale
    upper = (np.abs(x - qp.ub) <= 1e-7 * scale) & ~lower
    y, r = _kkt_point(qp, lower, upper)
    gscale = max(1.0, float(np.abs(qp.q).max()))
    ok = (
        np.all(y >= qp.lb - tol * scale)
        and np.all(y <= qp.ub + tol * scale)
        and (qp.A.shape[0] == 0 or np.abs(qp.A @ y).max() <= tol * gscale)
        and np.all(np.abs(r[~(lower | upper)]) <= 1e-7 * gscale)  # stationarity where free
        and np.all(r[lower] >= -1e-7 * gscale)  # lower bound pushes up
        and np.all(r[upper] <= 1e-7 * gscale)
    )
    return y if ok else None


def _reference(qp: LevelQP) -> None:
    if qp.lb is None or (np.all(qp.free >= qp.lb) and np.all(qp.free <= qp.ub)):
        qp.reference, qp.reference_kind = qp.free, "closed form"
        return
    for x in qp.solutions.values():
        if x is not None:
            y = _certified(qp, x)
            if y is not None:
                qp.reference, qp.reference_kind = y, "KKT"
                return
    qp.reference_kind = "none"
