"""Cascaded torque QP: the strict hierarchy of ``hqp.projector`` that also respects torque limits.

Level i (highest priority first) adds the torque δ_i [N m] that solves

    δ_i = argmin_δ ½ (δ − g_i)ᵀ M⁻¹ (δ − g_i),       g_i = J_iᵀ F_i
          s.t.  B M⁻¹ δ = 0                          B: independent rows of [J_1; …; J_{i−1}]
                τ_min − ĥ − τ_{i−1} ≤ δ ≤ τ_max − ĥ − τ_{i−1}
    τ_i = τ_{i−1} + δ_i

(F_i includes the feed-forward Λ_{i|N} a_i of a task that carries an acceleration, through the
projector's ``hqp.linalg.feedforward_force``.)

M⁻¹(δ − g_i) is the joint acceleration [rad/s²] by which δ misses the level's own torque. With
no limit active the solution is the projector's N_i g_i (Lagrange), so both solvers agree; with
limits active no level accelerates a higher task and τ_c = τ + ĥ stays within the limits.

Feasibility, whatever ĥ and the limits (``TorqueLimits`` ensures τ_min < τ_max):

- level 1 has no equality and a non-empty box: feasible. If g_1 lies outside the box (a large
  force, or ĥ itself outside the limits, e.g. limits below the gravity torque) the QP returns the
  feasible torque nearest g_1 in the M⁻¹ metric: τ + ĥ is within the limits, but the top task is
  not realised, so ``Solution.ok`` is False and the message says "level 1 saturated: …";
- each δ_i is clipped into its box, so τ_i + ĥ is within the limits and every lower box holds
  δ = 0, which meets every equality: levels 2… are feasible by construction. A saturated lower
  level is the designed behaviour: it is listed in the message, ``ok`` stays True.

A level whose QP does not converge, or whose J, F or acceleration is not finite, gets the
fallback δ = 0 for itself and every level below (at level 1: the point of the box nearest 0):
the higher levels are kept, the command stays within the limits, ``ok`` is False and the message
names the level and ProxSuite's status. The output is never NaN.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from proxsuite import proxqp

from .linalg import DEFAULT_RANK_TOL, feedforward_force, row_basis
from .solver import Dynamics, Solution, Term, TorqueLimits

#: A bound of level ≥ 2 within PIN_FACTOR × (the largest QP tolerance of the levels above) of
#: zero is set to zero: the joint is pinned at its limit. The levels above are only accurate to
#: their tolerance, which leaves slivers like [−5e-8, 5e-9] N m; on them ProxQP stalled (70 of
#: 3,600 random binding ticks unsolved; 1 once pinned). Pinning tightens the box, or relaxes it
#: by rounding only (τ_{i−1} is clipped into it), so the limits are still met.
PIN_FACTOR = 1e3
#: Outer-iteration budget of the warm-started attempt before the cold retry (``_solve_level``).
WARM_MAX_ITER = 20
#: Inner (Newton) iterations per outer one. ProxSuite's default, 1,500, let one stalled warm
#: start run ~2.5e5 Newton steps with ``max_iter`` (outer) bounded.
MAX_ITER_IN = 20
#: A level is "saturated" when the limits move δ_i from its unlimited value N_i g_i by more than
#: this fraction of max(‖N_i g_i‖∞, 1 N m).
SATURATION_TOL = 1e-6

_IG = proxqp.InitialGuess
_SOLVED = proxqp.QPSolverOutput.PROXQP_SOLVED


class CascadeQPSolver:
    """One dense ProxSuite QP per level, allocated once; ``update`` + warm start every tick.

    Args:
        dims: the dimension m_i of each level, highest priority first.
        limits: box on τ_c = τ + ĥ [N m], or None for no box (then it is the projector).
        rank_tol: relative singular-value threshold of ``hqp.linalg.row_basis``.
        max_iter: ProxSuite's outer-iteration bound for a cold solve of one level.
        eps_abs: tolerance of each level QP relative to the level's torque scale s_i =
            max(1 N m, ‖g_i‖∞, distance of its box from 0): ProxSuite's ``eps_abs`` is set to
            eps_abs·s_i on the primal residual [N m] and the dual residual [rad/s²] (eps_rel =
            0: it scales the primal test by ‖δ‖, no help at δ ≈ 0, the hard case). A fixed
            absolute 1e-9 hit the floor of double precision where ‖M⁻¹ g_i‖∞ reached 1e6–1e8
            rad/s²: levels stalled, and passed or failed with the memory alignment of the
            rounding. Measured error of δ_i against daqp, relative to s_i, on degenerate levels
            of the paper's robot: 3e-6 at 1e-9, 3e-7 at 1e-10, 1e-8 at 1e-11; unsolved ticks
            and iterations hardly change from 1e-9 to 1e-11.

    n, the number of joints, comes from ``limits``, else from the first tick. Level i's QP has
    n_eq = min(rows above it, n) ≥ rank B equality rows, fixed: rows beyond rank B are zero with
    zero right-hand side, which ProxQP's proximal steps absorb. ``Solution.iterations`` counts
    ProxSuite's Newton steps (``info.iter``) of the tick, warm attempt and cold retry together:
    at most WARM_MAX_ITER·MAX_ITER_IN + max_iter·MAX_ITER_IN per level.
    """

    name = "cascade_qp"

    def __init__(
        self,
        dims: Sequence[int],
        limits: TorqueLimits | None = None,
        rank_tol: float = DEFAULT_RANK_TOL,
        max_iter: int = 100,
        eps_abs: float = 1e-10,
    ) -> None:
        self.dims = [int(m) for m in dims]
        if not self.dims or min(self.dims) < 1:
            raise ValueError(f"dims must be a non-empty list of positive sizes, got {dims!r}")
        if max_iter < 1 or not eps_abs > 0.0:
            raise ValueError(f"need max_iter >= 1 and eps_abs > 0, got {max_iter}, {eps_abs}")
        self.limits, self.rank_tol = limits, rank_tol
        self.max_iter, self.eps_abs = int(max_iter), float(eps_abs)
        self.n: int | None = None
        self._qps: list[proxqp.dense.QP] = []
        self._warm: list[bool] = []  # level i's last result converged: warm-start from it
        if limits is not None:
            self._allocate(limits.lower.size)

    def _allocate(self, n: int) -> None:
        self.n = n
        for above in np.cumsum([0, *self.dims[:-1]]):
            qp = proxqp.dense.QP(n, int(min(above, n)), 0, self.limits is not None)
            s = qp.settings
            s.eps_rel, s.max_iter_in, s.verbose = 0.0, MAX_ITER_IN, False
            # Each level QP is feasible and strictly convex (module docstring), so a certificate
            # of infeasibility is always false; ProxSuite raised PRIMAL_INFEASIBLE on degenerate
            # feasible levels even at eps_primal_inf = 1e-14. A negative tolerance disables it.
            s.eps_primal_inf = s.eps_dual_inf = -1.0
            self._qps.append(qp)
            self._warm.append(False)

    def solve(self, terms: Sequence[Term], dynamics: Dynamics) -> Solution:
        n = dynamics.M.shape[0]
        if self.n is None:
            self._allocate(n)
        if n != self.n or len(terms) != len(self.dims):
            raise ValueError(
                f"expected {len(self.dims)} terms for n = {self.n}, got {len(terms)} for n = {n}"
            )
        H = 0.5 * (dynamics.M_inv + dynamics.M_inv.T)  # (n, n) [1/(kg m²)]
        zeros = [np.zeros(n) for _ in self.dims]
        if not all(np.all(np.isfinite(a)) for a in (H, dynamics.M_chol, dynamics.h)):
            message = "level 1 not solved: non-finite dynamics (M⁻¹, its factor or ĥ)"
            return Solution(np.zeros(n), zeros, False, message, [0] * len(zeros), [0] * len(zeros))
        box = self.limits is not None
        if box:  # box on τ, (n,) [N m]
            lo, hi = self.limits.lower - dynamics.h, self.limits.upper - dynamics.h
        tau = np.zeros(n)
        levels, iterations, dropped, notes = [], [], [], []
        ok, failed = True, False
        rows: list[np.ndarray] = []  # the J_j above, (m_j, n) each
        tol_above = 0.0  # the largest QP tolerance of the levels above [N m]
        for i, (term, qp) in enumerate(zip(terms, self._qps, strict=True)):
            lb, ub = _level_box(lo, hi, tau, PIN_FACTOR * tol_above) if box else (None, None)
            level = None if failed else self._level(term, rows, qp.model.n_eq, dynamics, H, tau)
            rows.append(term.J)
            g, A, free, k_dropped = level if level else (None, None, None, 0)
            delta, its = None, 0
            if level:
                scale = _torque_scale(g, lb, ub)  # [N m]
                tol_above = max(tol_above, self.eps_abs * scale)
            if not failed and level is None:
                notes.append(f"level {i + 1} not solved: non-finite J, F or acceleration")
            elif not failed and (not box or np.all((free >= lb) & (free <= ub))):
                # the unlimited optimum N_i g_i meets the box: it is the QP's exact solution
                # (the box only removes points), so ProxSuite is not needed this tick; its next
                # solve starts cold (its previous result is stale)
                delta, its, self._warm[i] = free, 0, False
            elif not failed:
                delta, its, status = self._solve_level(i, H, g, A, lb, ub, self.eps_abs * scale)
                if delta is None:
                    notes.append(f"level {i + 1} not solved: ProxSuite {status} after {its} it")
                elif box and np.abs(delta - free).max() > SATURATION_TOL * max(
                    np.abs(free).max(), 1.0
                ):
                    notes.append(_saturation_note(i, delta - free, lo, hi))
                    ok = ok and i > 0  # the top task not realised: say so in ok too
            if delta is None:  # the fallback: keeps the levels above, meets the box
                ok, failed = False, True
                delta = np.zeros(n) if not box else np.clip(0.0, lb, ub)
            levels.append(delta)
            iterations.append(its)
            dropped.append(k_dropped)
            tau += delta
        return Solution(tau, levels, ok, "; ".join(notes), iterations, dropped)

    def _level(self, term: Term, rows: list[np.ndarray], n_eq: int, dynamics, H, tau):
        """Level data: g (n,) [N m], A (n_eq, n) = rows B M⁻¹/σ zero-padded (A M Aᵀ = I), the
        unlimited solution N_i g (n,) [N m] and the dropped rows; None if an input is not finite."""
        a = getattr(term, "acceleration", None)
        # one reduction instead of one per array: a NaN or inf anywhere makes the sum non-finite
        # (the rows above were checked at their own level)
        total = term.J.sum() + term.F.sum() + (0.0 if a is None else a.sum())
        if not np.isfinite(total):
            return None
        above = np.vstack(rows) if rows else None  # (Σ m_j, n)
        F = feedforward_force(term, above, dynamics.M_chol, self.rank_tol)  # (m,)
        g = term.J.T @ F
        A, free, dropped = np.zeros((n_eq, H.shape[0])), g, 0
        if above is not None:
            basis = row_basis(above, dynamics.M_chol, self.rank_tol)
            k, dropped = basis.rank, basis.dropped
            if k:
                A[:k] = (basis.B @ H) / basis.sigma[:, None]
                free = g - basis.B.T @ ((basis.B @ (H @ g)) / basis.sigma**2)
        return g, A, free, dropped

    def _solve_level(
        self, i: int, H: np.ndarray, g: np.ndarray, A: np.ndarray, lb, ub, eps: float
    ) -> tuple[np.ndarray | None, int, str]:
        """Solve level i's QP; return (δ, or None if not converged; Newton steps; status).

        Initial guess, chosen on measured iterations (12 random binding sequences × 300 ticks
        per stack): WARM_START_WITH_PREVIOUS_RESULT needs a median of 2–6 Newton steps per level
        against 7–11 for a cold EQUALITY_CONSTRAINED_INITIAL_GUESS, but where the problem jumps
        between ticks it stalled (2% of ticks unsolved, one solve ~2.5e5 steps). So the warm
        start gets WARM_MAX_ITER outer iterations, then the level is solved cold after
        ``cleanup`` (without it the failed attempt's penalties failed the cold solve as well:
        39 against 3 unsolved ticks of 3,600). WARM_START with the previous x, y was no better
        than cold, and the box duals z cannot be passed (ProxSuite takes n_in = 0 of them).
        """
        qp = self._qps[i]
        args = (H, -H @ g, A, np.zeros(A.shape[0]), None, None, None)
        args += (lb, ub) if lb is not None else ()
        qp.settings.eps_abs = eps
        its, status = 0, ""
        for warm in (True, False) if self._warm[i] else (False,):
            if warm:
                # the preconditioner of the previous tick is kept: the matrices change little
                # from one tick to the next (32 → 5 us a level, same accuracy, measured)
                qp.update(*args, update_preconditioner=False)
                qp.settings.initial_guess = _IG.WARM_START_WITH_PREVIOUS_RESULT
                qp.settings.max_iter = WARM_MAX_ITER
            else:
                qp.cleanup()
                qp.init(*args)
                qp.settings.initial_guess = _IG.EQUALITY_CONSTRAINED_INITIAL_GUESS
                qp.settings.max_iter = self.max_iter
            qp.solve()
            info, x = qp.results.info, qp.results.x
            its, status = its + int(info.iter), info.status.name
            self._warm[i] = info.status == _SOLVED and bool(np.all(np.isfinite(x)))
            if self._warm[i]:
                return (x.copy() if lb is None else np.clip(x, lb, ub)), its, status
        return None, its, status


def _level_box(lo: np.ndarray, hi: np.ndarray, tau: np.ndarray, pin: float):
    """A level's box on δ [N m], ``lo − τ_{i−1} ≤ δ ≤ hi − τ_{i−1}``, with bounds within ``pin``
    of zero (or beyond it by rounding) set to zero; ``pin`` = 0 at level 1."""
    lb, ub = lo - tau, hi - tau  # (n,)
    if pin > 0.0:
        lb, ub = np.where(np.abs(lb) < pin, 0.0, lb), np.where(np.abs(ub) < pin, 0.0, ub)
    return lb, ub


def _torque_scale(g: np.ndarray, lb, ub) -> float:
    """A level's torque scale [N m]: its own torque g, or how far its box is from δ = 0."""
    return max(1.0, np.abs(g).max(), 0.0 if lb is None else np.abs(np.clip(0.0, lb, ub)).max())


def _saturation_note(i: int, change: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> str:
    """How much the limits moved level i's torque; at level 1, also where ĥ alone is outside."""
    note = f"level {i + 1} saturated: the limits move its torque by {np.abs(change).max():.3g} N m"
    outside = np.maximum(lo, -hi)  # (n,) [N m], > 0 where ĥ alone is outside a limit
    if i == 0 and np.any(outside > 0.0):
        joints = [int(j) + 1 for j in np.flatnonzero(outside > 0.0)]
        note += f"; ĥ alone is outside the limits at joints {joints}, by {outside.max():.3g} N m"
    return note
