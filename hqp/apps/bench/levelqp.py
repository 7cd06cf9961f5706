"""The cascade's level QPs, as the cascade built and solved them, and the reference each is
checked against.

In a replay of the cascade, ``CascadeQPSolver.recorder`` hands over every level's QP as the
cascade built it (``hqp.solvers.cascade.level_problem``: nothing is rebuilt here)::

    min ½ δᵀ H δ − (H g_i)ᵀ δ    s.t.  A δ = 0,  lb ≤ δ ≤ ub
    H = M⁻¹,  g_i = J_iᵀ F_i,  A = rows B M⁻¹ / σ (``hqp.core.linalg.row_basis``),
    lb, ub = τ_min − ĥ − τ_{i−1}, τ_max − ĥ − τ_{i−1}   (the cascade's pinning included)

with the cascade's own δ_i. The reference is the closed form N_i g_i when it lies in the box
(it is then the QP's unique optimum), else the KKT point of the active set found by the QP
solvers (``hqp.apps.bench.shootout``), polished by a direct solve and verified (primal
feasibility, multiplier signs).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hqp.apps.bench.settings import BenchError
from hqp.apps.bench.ticks import Recording, replay
from hqp.core.contract import LevelQP
from hqp.runtime.controller import Controller, ControlOutput
from hqp.solvers.cascade import CascadeQPSolver, LevelProblem


@dataclass
class CapturedQP:
    """One level QP of the cascade at one tick (see the module docstring); n = joints."""

    tick: int
    level: int
    #: P = H (n, n) [1/(kg m²)], c = −H g [rad/s²], A the (k, n) independent equality rows with
    #: b = 0, the box (n,) [N m] or None; no inequality rows
    problem: LevelQP
    n_eq: int  # the cascade's (zero-padded) equality count for this level
    free: np.ndarray  # (n,) the closed form N_i g_i [N m]
    cascade: np.ndarray  # (n,) the cascade's δ_i in the loop [N m]
    #: the level as the cascade built it
    source: LevelProblem | None = None
    #: its QP as every solver of the shoot-out gets it (``LevelSolver.solve``): the cascade's,
    #: with its zero-padded equality rows, the first ``rank`` independent
    level_qp: LevelQP | None = None
    rank: int = 0
    solutions: dict[str, np.ndarray | None] = field(default_factory=dict)
    reference: np.ndarray | None = None
    reference_kind: str = ""


def capture_level_qps(
    controller: Controller, rec: Recording, warmup: int, ticks: int
) -> tuple[list[CapturedQP], int]:
    """Replay the cascade and keep every level QP of the timed ticks as the cascade solved it.
    Ticks where a level was not solved are skipped (their δ is a fallback, not a QP solution);
    returns (QPs, skipped ticks)."""
    solver = controller.solver
    if not isinstance(solver, CascadeQPSolver):
        raise BenchError(f"capturing level QPs needs the cascade, got {solver.name}")
    qps: list[CapturedQP] = []
    pending: list[tuple[int, LevelProblem, np.ndarray]] = []
    skipped = 0

    def record(level: int, problem: LevelProblem, delta: np.ndarray) -> None:
        pending.append((level, problem, np.array(delta, dtype=float)))

    def close_tick(k: int, out: ControlOutput) -> None:
        nonlocal skipped
        if k >= warmup and not out.solution.solved:
            skipped += 1
        elif k >= warmup:  # (the shoot-out covers levels with a box and equalities only)
            qps.extend(
                _level_qp(k, level, p, delta)
                for level, p, delta in pending
                if p.C is None and p.slack is None
            )
        pending.clear()

    solver.recorder = record
    try:
        replay(controller, rec, warmup + ticks, close_tick)
    finally:
        solver.recorder = None
    return qps, skipped


def _level_qp(tick: int, level: int, p: LevelProblem, delta: np.ndarray) -> CapturedQP:
    H = p.H.copy()
    A = p.A[: p.rank].copy()
    lb = None if p.lb is None else p.lb.copy()
    ub = None if p.ub is None else p.ub.copy()
    problem = LevelQP(H, -H @ p.g, A, np.zeros(p.rank), box_lower=lb, box_upper=ub)
    return CapturedQP(
        tick, level, problem, p.A.shape[0], p.free.copy(), delta, p, level_qp=p.qp(), rank=p.rank
    )


def _kkt_point(qp: CapturedQP, lower: np.ndarray, upper: np.ndarray):
    """The minimiser with the bounds ``lower``/``upper`` (boolean masks) active, by one direct
    KKT solve, and its multipliers r = Hx + q + Aᵀλ on the fixed entries."""
    p = qp.problem
    H, q, A, lb, ub = p.P, p.c, p.A, p.box_lower, p.box_upper
    assert lb is not None and ub is not None  # (only QPs with a box get here)
    n = H.shape[0]
    fixed = lower | upper
    x = np.zeros(n)
    x[lower], x[upper] = lb[lower], ub[upper]
    free = ~fixed
    k = A.shape[0]
    Hf = H[np.ix_(free, free)]
    Af = A[:, free]
    K = np.block([[Hf, Af.T], [Af, np.zeros((k, k))]])
    rhs = np.concatenate([-(q[free] + H[np.ix_(free, fixed)] @ x[fixed]), -A[:, fixed] @ x[fixed]])
    sol = np.linalg.lstsq(K, rhs, rcond=None)[0]
    x[free] = sol[: free.sum()]
    lam = sol[free.sum() :]
    r = H @ x + q + A.T @ lam
    return x, r


def _certified(qp: CapturedQP, x: np.ndarray, tol: float = 1e-9) -> np.ndarray | None:
    """Polish a candidate solution on its active set and return it if it meets the KKT
    conditions of the (strictly convex, hence uniquely solved) QP; else None."""
    p = qp.problem
    q, A, lb, ub = p.c, p.A, p.box_lower, p.box_upper
    assert lb is not None and ub is not None  # (only QPs with a box get here)
    scale = max(1.0, float(np.abs(lb).max()), float(np.abs(ub).max()))
    lower = np.abs(x - lb) <= 1e-7 * scale
    upper = (np.abs(x - ub) <= 1e-7 * scale) & ~lower
    y, r = _kkt_point(qp, lower, upper)
    gscale = max(1.0, float(np.abs(q).max()))
    ok = (
        np.all(y >= lb - tol * scale)
        and np.all(y <= ub + tol * scale)
        and (A.shape[0] == 0 or np.abs(A @ y).max() <= tol * gscale)
        and np.all(np.abs(r[~(lower | upper)]) <= 1e-7 * gscale)  # stationarity where free
        and np.all(r[lower] >= -1e-7 * gscale)  # lower bound pushes up
        and np.all(r[upper] <= 1e-7 * gscale)
    )
    return y if ok else None


def attach_reference(qp: CapturedQP) -> None:
    lb, ub = qp.problem.box_lower, qp.problem.box_upper
    if lb is None or (np.all(qp.free >= lb) and np.all(qp.free <= ub)):
        qp.reference, qp.reference_kind = qp.free, "closed form"
        return
    for x in qp.solutions.values():
        if x is not None:
            y = _certified(qp, x)
            if y is not None:
                qp.reference, qp.reference_kind = y, "KKT"
                return
    qp.reference_kind = "none"
