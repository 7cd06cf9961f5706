"""Cascaded torque QP: the strict hierarchy of ``hqp.solvers.projector`` that also respects torque
limits.

Level i (highest priority first) adds the torque δ_i [N m] that solves

    δ_i = argmin_δ ½ (δ − g_i)ᵀ M⁻¹ (δ − g_i),       g_i = J_iᵀ F_i
          s.t.  B M⁻¹ δ = 0                          B: independent rows of [J_1; …; J_{i−1}]
                τ_min − ĥ − τ_{i−1} ≤ δ ≤ τ_max − ĥ − τ_{i−1}
    τ_i = τ_{i−1} + δ_i

(F_i includes the feed-forward Λ_{i|N} a_i of a task that carries an acceleration, through the
projector's ``hqp.core.linalg.feedforward_force``.) ``hqp.solvers.levels`` builds each level's QP
(and the inequality levels of virtual fixtures, which add the least torque that keeps their rows and
whose rows then bind every level below); the cascade and ``hqp bench`` (through
``CascadeQPSolver.recorder``) see the same object.

With joint limits (``Dynamics.acceleration_bounds``: q̈ = M⁻¹ τ + drift within [q̈_min, q̈_max],
``hqp.solvers.joint_limits``) every level also keeps

                q̈_min − drift − M⁻¹ τ_{i−1} ≤ M⁻¹ δ ≤ q̈_max − drift − M⁻¹ τ_{i−1}

as n inequality rows of its QP. Which gives way when they cannot all hold, in this order: the
torque box is physical and always holds; then the joint limits; then the tasks, level by level.
At level 1 the joint rows are widened to contain the acceleration of the box point nearest 0
when the box and the joint rows are incompatible (the message says so): their least violation
over the box (``_rows_infeasible``) decides, once the QP with them has failed for FIRST_CHUNKS;
at each lower level they are widened to contain the acceleration the levels above already
command (δ = 0), so that a lower level never pays for a higher one's saturation and stays
feasible.

M⁻¹(δ − g_i) is the joint acceleration [rad/s²] by which δ misses the level's own torque. With
no limit active the solution is the projector's N_i g_i (Lagrange), so both solvers agree; with
limits active no level accelerates a higher task and τ_c = τ + ĥ stays within the limits.

Feasibility, whatever ĥ and the limits (``TorqueLimits`` ensures τ_min < τ_max):

- level 1 has no equality and a non-empty box: feasible. If g_1 lies outside the box (a large
  force, or ĥ itself outside the limits, e.g. limits below the gravity torque) the QP returns the
  feasible torque nearest g_1 in the M⁻¹ metric: τ + ĥ is within the limits, but the top task is
  not realised: level 1 is ``SATURATED`` (``Solution.ok`` is False) and the message says
  "level 1 saturated: …";
- each δ_i is clipped into its box, so τ_i + ĥ is within the limits and every lower box holds
  δ = 0, which meets every equality: levels 2… are feasible by construction. A saturated lower
  level is the designed behaviour: ``ok`` stays True.

Each level that needs a QP (its unlimited optimum N_i g_i misses a limit) is solved cold by a
dual active-set method (``hqp.solvers.active_set``: Goldfarb and Idnani's), which ends in a few
steps at the exact optimum or proves the level's rows infeasible; ProxSuite solves the levels it
cannot decide (a step budget spent, rows that miss only by rounding), warm-started from its previous
result on the next tick where that converged, polished to the KKT point (``hqp.solvers.polish``).

A level whose QP does not converge (``NOT_CONVERGED``), or whose J, F or acceleration is not
finite (``INVALID_INPUT``), gets the fallback δ = 0 (at level 1: the point of the box nearest 0)
and every level below is ``SKIPPED`` (δ = 0): the higher levels are kept, the command stays
within the limits, and the message names the level and ProxSuite's status. The output is never
NaN. How the settings below were chosen, with the measurements, is in ``bench/README.md``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from proxsuite import proxqp

from hqp.core.contract import Dynamics, LevelStatus, Solution, Term, TorqueLimits
from hqp.core.errors import SolverError
from hqp.core.linalg import DEFAULT_RANK_TOL, AugmentedJacobians
from hqp.solvers.active_set import INFEASIBLE, SOLVED, dual_active_set
from hqp.solvers.levels import (
    INFINITY,
    LevelProblem,
    equality_rows,
    inequality_problem,
    level_box,
    level_problem,
    stacked_rows,
)
from hqp.solvers.polish import polish, refine

__all__ = ["PIN_FACTOR", "CascadeQPSolver", "LevelProblem", "level_problem"]

#: A bound of level ≥ 2 within PIN_FACTOR × (the largest QP tolerance of the levels above) of
#: zero is set to zero: the joint is pinned at its limit. The levels above are only accurate to
#: their tolerance, which leaves slivers like [−5e-8, 5e-9] N m on which ProxQP stalls. Pinning
#: tightens the box, or relaxes it by rounding only (τ_{i−1} is clipped into it), so the limits
#: are still met.
PIN_FACTOR = 1e3
#: Outer-iteration budget of the warm-started attempt before the cold retry (``_solve_level``).
WARM_MAX_ITER = 20
#: The cold solve runs in chunks of this many outer iterations, each followed by the polish,
#: which certifies the optimum from ProxSuite's iterate as soon as its active set is right:
#: ProxSuite's full budget (max_iter outer iterations) is spent only where that fails.
COLD_CHUNK = 10
#: Where a level's rows may be infeasible (level 1's joint rows against the torque box, an
#: inequality level's rows taken as hard rows), the cold solve gets FIRST_CHUNKS chunks; if it
#: fails, the rows' least violation over the box decides (``_rows_infeasible``): infeasible
#: rows are widened or get their slack at once, feasible ones resume the cold solve. ProxSuite
#: does not converge on an infeasible QP: it spent its whole budget first (1,000-2,200 Newton
#: steps, up to 18 ms a tick at random states of lateral.yaml; bench/README.md).
FIRST_CHUNKS = 1
#: The rows are infeasible where their least violation is above this fraction of (1 + the size
#: of the row's terms) on some row; below it, rounding.
INFEASIBILITY_TOL = 1e-9
#: Inner (Newton) iterations per outer one: with ProxSuite's default (1,500) one stalled warm
#: start can run for very many Newton steps although ``max_iter`` (outer) is bounded.
MAX_ITER_IN = 20
#: A level is "saturated" when the limits move δ_i from its unlimited value N_i g_i by more than
#: this fraction of max(‖N_i g_i‖∞, 1 N m); an inequality level, when its slack is above this
#: fraction of max(‖b‖∞, 1).
SATURATION_TOL = 1e-6

#: ProxSuite's factorisation of each level's KKT system. Its default for these sizes
#: (PrimalDualLDLT, updated row by row as the active set changes) took a median of 400-450
#: Newton steps per tick at random binding states, against 21-35 for PrimalLDLT (refactorised
#: each step: cheap at n = 7), which also left fewer levels unsolved (18 against 25 of 300
#: ticks with limits at 10 %) and took 2.3 ms a tick against 6.2 ms; the shipped scenarios'
#: results are the same to the digit (the polish makes each level exact). Its row updates
#: also read out of bounds in C++ on one level sequence (an Eigen assertion in a debug build).
DENSE_BACKEND = proxqp.dense.DenseBackend.PrimalLDLT
_DENSE = proxqp.dense.HessianType.Dense
_IG = proxqp.InitialGuess
_SOLVED = proxqp.QPSolverOutput.PROXQP_SOLVED


@dataclass
class _LevelResult:
    delta: np.ndarray | None  # None: not solved
    status: LevelStatus
    iterations: int = 0
    primal_residual: float = 0.0
    dual_residual: float = 0.0
    note: str = ""
    slack: np.ndarray | None = None  # an inequality level's slack
    proxsuite_status: str = ""  # ProxSuite's last status, where not solved
    infeasible: bool = False  # not solved: the active-set method proved the rows infeasible


class CascadeQPSolver:
    """One dense ProxSuite QP per level, allocated once; ``update`` + warm start every tick.

    Args:
        dims: the dimension m_i of each level, highest priority first.
        limits: box on τ_c = τ + ĥ [N m], or None for no box (then it is the projector).
        rank_tol: relative singular-value threshold of ``hqp.core.linalg.row_basis``.
        max_iter: ProxSuite's outer-iteration bound for a cold solve of one level.
        eps_abs: tolerance of each level QP relative to the level's torque scale s_i =
            max(1 N m, ‖g_i‖∞, distance of its box from 0): ProxSuite's ``eps_abs`` is set to
            eps_abs·s_i on the primal residual [N m] and the dual residual [rad/s²]. eps_rel = 0:
            it scales the primal test by ‖δ‖, no help at δ ≈ 0, the hard case. A fixed
            absolute tolerance hits the floor of double precision where ‖M⁻¹ g_i‖∞ is large.
        task_weight: μ of the ``task`` objective (``hqp.solvers.levels``), or None for ``torque``.
        active_set: solve a cold level by the dual active-set method (``hqp.solvers.active_set``)
            first, ProxSuite only where it cannot decide; False: ProxSuite alone.

    n, the number of joints, comes from ``limits``, else from the first tick. Level i's QP has
    n_eq = min(rows above it, n) ≥ rank B equality rows, fixed: rows beyond rank B are zero with
    zero right-hand side, which ProxQP's proximal steps absorb. A level's QP is reallocated
    only when its shape changes (joint limits or fixtures appear): its rows and variables are
    fixed by the stack. ``Solution.iterations`` counts, per level, the active-set method's
    steps and ProxSuite's Newton steps (``info.iter``) of the tick, warm attempt and cold retry
    together: at most WARM_MAX_ITER·MAX_ITER_IN + max_iter·MAX_ITER_IN of ProxSuite's.

    ``recorder``: if set, called as ``recorder(i, problem, delta)`` after each level i whose
    QP was built this tick (``hqp bench`` rebuilds nothing: it records what the cascade solved).
    """

    name = "cascade_qp"
    short_name = "cascade"
    holds_inequalities = True

    def __init__(
        self,
        dims: Sequence[int],
        limits: TorqueLimits | None = None,
        rank_tol: float = DEFAULT_RANK_TOL,
        max_iter: int = 100,
        eps_abs: float = 1e-10,
        task_weight: float | None = None,
        active_set: bool = True,
    ) -> None:
        self.dims = [int(m) for m in dims]
        if not self.dims or min(self.dims) < 1:
            raise SolverError(f"dims must be a non-empty list of positive sizes, got {dims!r}")
        if max_iter < 1 or not eps_abs > 0.0:
            raise SolverError(f"need max_iter >= 1 and eps_abs > 0, got {max_iter}, {eps_abs}")
        if task_weight is not None and not task_weight > 0.0:
            raise SolverError(f"task_weight must be > 0 (or None), got {task_weight}")
        self.limits, self.rank_tol = limits, rank_tol
        self.max_iter, self.eps_abs = int(max_iter), float(eps_abs)
        self.task_weight = task_weight
        self.active_set = active_set
        self.n: int | None = None if limits is None else limits.lower.size
        self.recorder: Callable[[int, LevelProblem, np.ndarray], None] | None = None
        self._qps: list[proxqp.dense.QP | None] = [None] * len(self.dims)
        self._shapes: list[tuple[int, int, int] | None] = [None] * len(self.dims)
        self._warm = [False] * len(self.dims)  # level i's last result converged: warm-start
        self._phase_qps: dict[tuple, proxqp.dense.QP] = {}  # (level, shape): _rows_infeasible's

    @classmethod
    def from_config(cls, dims: Sequence[int], limits: TorqueLimits, config: Any) -> CascadeQPSolver:
        return cls(
            dims,
            limits,
            rank_tol=config.rank_tolerance,
            max_iter=config.qp.max_iter,
            eps_abs=config.qp.eps_abs,
            task_weight=config.qp.task_weight if config.qp.objective == "task" else None,
        )

    def n_eq(self, i: int) -> int:
        """Level i's (fixed, zero-padded) number of equality rows."""
        assert self.n is not None
        return int(min(sum(self.dims[:i]), self.n))

    def _qp(self, i: int, problem: LevelProblem) -> proxqp.dense.QP:
        """Level i's ProxSuite QP for the shape of ``problem`` (allocated on first use)."""
        shape = (problem.n_var, problem.A.shape[0], problem.n_in)
        qp = self._qps[i]
        if qp is None or self._shapes[i] != shape:
            qp = proxqp.dense.QP(*shape, self.limits is not None, _DENSE, DENSE_BACKEND)
            s = qp.settings
            s.eps_rel, s.max_iter_in, s.verbose = 0.0, MAX_ITER_IN, False
            # Each level QP is feasible and strictly convex (module docstring), so a certificate
            # of infeasibility is always false; ProxSuite raised PRIMAL_INFEASIBLE on degenerate
            # feasible levels even at eps_primal_inf = 1e-14. A negative tolerance disables it.
            s.eps_primal_inf = s.eps_dual_inf = -1.0
            self._qps[i], self._shapes[i], self._warm[i] = qp, shape, False
        return qp

    def reset(self) -> None:
        """Forget the warm starts: the next tick solves every level cold."""
        self._warm = [False] * len(self.dims)

    def augmented_jacobians(self, terms: Sequence[Term], M_chol: np.ndarray) -> AugmentedJacobians:
        """The equality levels' J: an inequality level binds the levels below by its rows."""
        return equality_rows(terms, M_chol, self.rank_tol)

    def solve(
        self, terms: Sequence[Term], dynamics: Dynamics, rows: AugmentedJacobians | None = None
    ) -> Solution:
        """The hierarchy's τ within the box; ``rows``: the tick's augmented Jacobians (of the
        equality levels: an inequality level's rows bind the levels below as inequalities)."""
        n = dynamics.M.shape[0]
        if self.n is None:
            self.n = n
        if n != self.n or len(terms) != len(self.dims):
            raise SolverError(
                f"expected {len(self.dims)} terms for n = {self.n}, got {len(terms)} for n = {n}"
            )
        H = 0.5 * (dynamics.M_inv + dynamics.M_inv.T)  # (n, n) [1/(kg m²)]
        if not all(np.all(np.isfinite(a)) for a in (H, dynamics.M_chol, dynamics.h)):
            return _invalid_dynamics(n, len(self.dims))
        if rows is None:
            rows = equality_rows(terms, dynamics.M_chol, self.rank_tol)
        lo = hi = None
        if self.limits is not None:  # box on τ, (n,) [N m]
            lo, hi = self.limits.lower - dynamics.h, self.limits.upper - dynamics.h
        return self._cascade(terms, dynamics, rows, H, lo, hi)

    def _cascade(self, terms, dynamics, rows, H, lo, hi) -> Solution:
        """The levels in order (``solve``); see the module docstring."""
        n = H.shape[0]
        bounds = dynamics.acceleration_bounds
        drift = np.zeros(n) if bounds is None else bounds.drift
        inequalities: list[tuple[np.ndarray, np.ndarray]] = []  # (K, required) of those above
        tau = np.zeros(n)
        results: list[_LevelResult] = []
        dropped: list[int] = []
        tol_above, failed = 0.0, False  # the largest QP tolerance of the levels above [N m]
        for i, term in enumerate(terms):
            box = None if lo is None else level_box(lo, hi, tau, PIN_FACTOR * tol_above)
            problem = None
            if failed:
                result = _LevelResult(None, LevelStatus.SKIPPED)
            else:
                level_rows = stacked_rows(bounds, inequalities, H, tau, i)
                problem = self._problem(i, term, rows, H, dynamics, box, level_rows, drift, tau)
                result = self._solve(i, problem, lo, hi)
            if problem is not None:
                tol_above = max(tol_above, self.eps_abs * problem.scale)
            if result.delta is None:  # the fallback: keeps the levels above, meets the box
                failed = True
                result.delta = np.zeros(n) if box is None else np.clip(0.0, *box)
            if problem is not None and problem.slack is not None and result.slack is not None:
                s = problem.slack  # its rows, as far as it met them, bind every level below
                inequalities.append((s.K, s.b - result.slack + s.K @ tau))
            if problem is not None and self.recorder is not None:
                self.recorder(i, problem, result.delta)
            results.append(result)
            dropped.append(problem.dropped if problem is not None else 0)
            tau += result.delta
        return _solution(tau, results, dropped)

    def _problem(self, i, term, rows, H, dynamics, box, level_rows, drift, tau):
        """Level i's QP: an inequality level where the term has a bound, else an equality one."""
        n_eq = self.n_eq(i)
        basis = rows.basis(i)
        bound = term.bound
        if bound is None:
            return level_problem(
                term, basis, H, dynamics.M_chol, n_eq, box, level_rows, self.task_weight
            )
        # J q̈ ≥ lower, q̈ = M⁻¹ (τ_{i−1} + δ) + drift  ⇒  (J M⁻¹) δ ≥ lower − J (drift + M⁻¹ τ_{i−1})
        b = bound.lower - bound.J @ (drift + H @ tau)
        return inequality_problem(bound.J, b, basis, H, dynamics.M_chol, n_eq, box, level_rows)

    def _solve(self, i: int, problem: LevelProblem | None, lo, hi) -> _LevelResult:
        """Level i's δ: the closed form where it meets every constraint, else ProxSuite's."""
        if problem is None:
            return _LevelResult(None, LevelStatus.INVALID_INPUT, note=invalid_note(i))
        if problem.free_is_feasible():
            # the unlimited optimum meets every constraint: it is the QP's exact solution (the
            # constraints only remove points), so ProxSuite is not needed this tick; its next
            # solve starts cold (its previous result is stale)
            self._warm[i] = False
            slack = None if problem.slack is None else np.zeros(problem.slack.b.size)
            return _LevelResult(problem.free, LevelStatus.SOLVED, slack=slack)
        eps = self.eps_abs * problem.scale
        if problem.slack is not None:  # an inequality: its rows hard first, slack if it must
            hard = self._solve_maybe_infeasible(i, problem.hard(), eps)
            if hard.delta is not None:
                hard.slack = np.zeros(problem.slack.b.size)
                return hard
        if i == 0 and problem.C is not None:
            result = self._solve_maybe_infeasible(0, problem, eps)
            if result.delta is None:
                result = self._widened(problem, result)
        else:
            result = self._solve_level(i, problem, eps)
        if result.delta is not None and result.status is LevelStatus.SOLVED:
            result.status, result.note = _saturation(i, problem, result, lo, hi)
        return result

    def _active_set(
        self, i: int, problem: LevelProblem, args: tuple, may_be_infeasible: bool
    ) -> _LevelResult | None:
        """Level i's QP by the dual active-set method (``hqp.solvers.active_set``), which ends at
        the exact optimum (its KKT point to rounding, as the polish's is): the result, or None
        where ProxSuite's cold solve is to go on (the method could not decide, or found rows
        infeasible that cannot be: rounding). Rows it proves infeasible, where they can be,
        give an unsolved result marked ``infeasible``."""
        # (rows that cannot be infeasible: a lower level's, widened to contain δ = 0; level 1's
        # widened; a slack form)
        status, x, steps, active, sides = dual_active_set(
            args, problem.rank, feasible=not may_be_infeasible
        )
        self._warm[i] = False  # (ProxSuite's last result is stale)
        if status == INFEASIBLE and may_be_infeasible:
            note = infeasible_note(i, steps)
            return _LevelResult(None, LevelStatus.NOT_CONVERGED, steps, note=note, infeasible=True)
        if status != SOLVED or x is None:
            return None
        # one KKT solve on the method's active set: its active box rows exact, its other active
        # rows to rounding, as the polish leaves them (the method's own iterate carries the
        # rounding of its updates, up to 1e-9 relative where a level's P or rows are
        # ill-conditioned: the slack form's μ M⁻¹ beside the rows' inertia, near-dependent
        # rows below binding limits), so that both backends agree to rounding
        exact = refine(args, problem.rank, active, sides)
        delta, slack = problem.split(x if exact is None else exact)
        return _LevelResult(delta, LevelStatus.SOLVED, steps, slack=slack)

    def _solve_maybe_infeasible(self, i: int, problem: LevelProblem, eps: float) -> _LevelResult:
        """Level i's QP where its rows C may be infeasible: FIRST_CHUNKS of the cold solve,
        then, if that failed, the rest of it only where the rows' least violation says they can
        hold (the failed result, with the Newton steps of all attempts, otherwise)."""
        first = self._solve_level(i, problem, eps, budget=FIRST_CHUNKS)
        if first.infeasible:
            return first  # (proved by the active-set method)
        if first.delta is not None or -(-self.max_iter // COLD_CHUNK) <= FIRST_CHUNKS:
            return first  # (solved, or nothing left to resume)
        infeasible, steps = self._rows_infeasible(i, problem, eps)
        first.iterations += steps
        if infeasible:
            first.note = not_converged_note(i, first.proxsuite_status, first.iterations)
            return first
        rest = self._solve_level(i, problem, eps, resume=True)
        rest.iterations += first.iterations
        if rest.delta is None:
            rest.note = not_converged_note(i, rest.proxsuite_status, rest.iterations)
        return rest

    def _rows_infeasible(self, i: int, problem: LevelProblem, eps: float) -> tuple[bool, int]:
        """(whether the rows l ≤ C δ ≤ u of ``problem``, which has no slack, cannot hold within
        its box and equalities; the Newton steps spent): the least violation

            min ½ ‖s‖²  s.t.  A δ = 0,  l ≤ C δ + s ≤ u,  lb ≤ δ ≤ ub

        always feasible, solved cold by ProxSuite and polished. Infeasible where some
        |s_j| > INFEASIBILITY_TOL (1 + |C_j| |δ|); undecided (False: the caller goes on) where
        this QP is not solved either."""
        P, _, A, b, C, l, u, lb, ub = problem.qp_arrays()
        N, k = P.shape[0], C.shape[0]
        P1 = np.zeros((N + k, N + k))
        P1[N:, N:] = np.eye(k)
        far = np.full(k, INFINITY)
        arrays = (
            P1, np.zeros(N + k), np.hstack([A, np.zeros((A.shape[0], k))]), b,
            np.hstack([C, np.eye(k)]), l, u, np.concatenate([lb, -far]), np.concatenate([ub, far]),
        )  # fmt: skip
        shape = (N + k, A.shape[0], k)
        qp = self._phase_qps.get((i, shape))
        if qp is None:
            qp = proxqp.dense.QP(*shape, True, _DENSE, DENSE_BACKEND)
            s = qp.settings
            s.eps_rel, s.max_iter_in, s.verbose = 0.0, MAX_ITER_IN, False
            s.eps_primal_inf = s.eps_dual_inf = -1.0  # (feasible by construction)
            self._phase_qps[(i, shape)] = qp
        qp.settings.eps_abs = eps
        qp.settings.max_iter = self.max_iter
        qp.settings.initial_guess = _IG.EQUALITY_CONSTRAINED_INITIAL_GUESS
        qp.cleanup()  # (cold: nothing of an earlier solve carries over)
        qp.init(*arrays)
        qp.solve()
        x, steps = qp.results.x, int(qp.results.info.iter)
        if not np.all(np.isfinite(x)):
            return False, steps
        exact = polish(arrays, problem.rank, x)
        if exact is None and qp.results.info.status != _SOLVED:
            return False, steps
        z = x if exact is None else exact
        delta, violation = z[:N], np.abs(z[N:])
        size = 1.0 + np.abs(C) @ np.abs(delta)
        return bool(np.any(violation > INFEASIBILITY_TOL * size)), steps

    def _widened(self, problem: LevelProblem, failed: _LevelResult) -> _LevelResult:
        """Level 1 after a failed solve with rows: the torque box and the joint rows may be
        incompatible; the box holds, the rows widen to the box point nearest 0."""
        near = np.zeros_like(problem.g)
        if problem.lb is not None and problem.ub is not None:
            near = np.clip(near, problem.lb, problem.ub)
        retry = self._solve_level(0, problem.widened_to(near), self.eps_abs * problem.scale)
        if retry.delta is None or problem.C is None or problem.l is None or problem.u is None:
            return failed
        a = problem.C @ near
        excess = max(float(np.max(problem.l - a)), float(np.max(a - problem.u)), 0.0)
        retry.iterations += failed.iterations
        retry.status = LevelStatus.SATURATED
        retry.note = widened_note(excess)
        return retry

    def _solve_level(
        self, i: int, problem: LevelProblem, eps: float, budget: int | None = None,
        resume: bool = False,
    ) -> _LevelResult:  # fmt: skip
        """Solve level i's QP: with ``active_set``, by the dual active-set method first
        (``_active_set``), ProxSuite's cold solve only where that cannot decide; without it, by
        ProxSuite alone, warm-started from the previous tick's result for
        WARM_MAX_ITER outer iterations (where that result converged), then cold after
        ``cleanup`` (without it a failed warm attempt fails the cold solve as well).
        WARM_START_WITH_PREVIOUS_RESULT needs a few Newton steps where the problem moves
        little between ticks, but can stall where it jumps; box duals cannot be passed as a
        warm start. After each attempt the active-set polish (``hqp.solvers.polish``) makes the
        answer the exact KKT point where its active set settles; it also accepts a stalled attempt's
        answer when that makes it the certified optimum (feasible, multipliers of the right
        signs), so the cold retry runs only where it does not. ``budget``: at most that many
        chunks of the cold solve; ``resume``: the chunks after FIRST_CHUNKS only, from where the
        budgeted call stopped (``_solve_maybe_infeasible``)."""
        qp = self._qp(i, problem)
        args = problem.qp_arrays()
        qp.settings.eps_abs = eps
        its, status, tried_zero, residuals = 0, "", resume, (0.0, 0.0)
        # the attempts: warm (where the last result converged), then cold in chunks of
        # COLD_CHUNK outer iterations up to max_iter, each chunk resuming from the last
        chunks = -(-self.max_iter // COLD_CHUNK)
        if resume:
            attempts = ["resume"] * max(chunks - FIRST_CHUNKS, 0)
        else:
            # (with the active-set method the cold solve comes first: it is cheaper than
            # ProxSuite's warm start, a few steps where the state moved little)
            warm = self._warm[i] and not self.active_set
            attempts = (["warm"] if warm else []) + ["cold"] + ["resume"] * (chunks - 1)
            if budget is not None:
                attempts = attempts[: int(warm) + budget]
        for attempt in attempts:
            if attempt == "cold" and self.active_set:
                found = self._active_set(i, problem, args, budget is not None)
                if found is not None:
                    found.iterations += its
                    return found
            if attempt == "warm":
                # the preconditioner of the previous tick is kept: the matrices change little
                # from one tick to the next (bench/README.md)
                qp.update(*args, update_preconditioner=False)
                qp.settings.initial_guess = _IG.WARM_START_WITH_PREVIOUS_RESULT
                qp.settings.max_iter = WARM_MAX_ITER
            elif attempt == "cold":
                qp.cleanup()
                qp.init(*args)
                qp.settings.initial_guess = _IG.EQUALITY_CONSTRAINED_INITIAL_GUESS
                qp.settings.max_iter = min(COLD_CHUNK, self.max_iter)
            else:  # the cold solve goes on from where its last chunk stopped
                qp.settings.initial_guess = _IG.WARM_START_WITH_PREVIOUS_RESULT
                qp.settings.max_iter = COLD_CHUNK
            qp.solve()
            info, x = qp.results.info, qp.results.x
            its, status = its + int(info.iter), info.status.name
            self._warm[i] = info.status == _SOLVED and bool(np.all(np.isfinite(x)))
            residuals = float(info.pri_res), float(info.dua_res)
            if not np.all(np.isfinite(x)):
                continue
            # the KKT point, where the active set settles: from a converged answer a refinement;
            # from a stalled one (its iteration budget spent) still the exact optimum, certified
            # by the KKT conditions, so that ProxSuite goes on only where that fails
            exact = polish(args, problem.rank, x)
            if self._warm[i] or exact is not None:
                delta, slack = problem.split(x if exact is None else exact)
                return _LevelResult(delta, LevelStatus.SOLVED, its, *residuals, slack=slack)
            if i > 0 and problem.slack is None and not tried_zero:
                # δ = 0 is feasible below level 1 (the rows are widened to contain it), and
                # where the limits pin joints at zero it can be the only feasible point, the
                # vertex ProxSuite stalls at: the polish from there, once
                tried_zero = True
                exact = polish(args, problem.rank, np.zeros(problem.n_var))
                if exact is not None:
                    delta, slack = problem.split(exact)
                    return _LevelResult(delta, LevelStatus.SOLVED, its, *residuals, slack=slack)
        note = not_converged_note(i, status, its)
        return _LevelResult(
            None, LevelStatus.NOT_CONVERGED, its, *residuals, note=note, proxsuite_status=status
        )


def _saturation(i: int, problem: LevelProblem, result: _LevelResult, lo, hi) -> tuple:
    """(status, note) of a solved level: SATURATED where the limits moved it (an equality level)
    or it could not meet its rows (an inequality level)."""
    assert result.delta is not None
    if problem.slack is not None:
        slack = result.slack if result.slack is not None else np.zeros(0)
        if slack.size and slack.max() > SATURATION_TOL * max(np.abs(problem.slack.b).max(), 1.0):
            return LevelStatus.SATURATED, missed_bound_note(i, slack.max())
        return LevelStatus.SOLVED, ""
    change = result.delta - problem.free
    if np.abs(change).max() > SATURATION_TOL * max(np.abs(problem.free).max(), 1.0):
        return LevelStatus.SATURATED, saturation_note(i, np.abs(change).max(), lo, hi)
    return LevelStatus.SOLVED, ""


def _solution(tau: np.ndarray, results: list[_LevelResult], dropped: list[int]) -> Solution:
    levels = [r.delta for r in results if r.delta is not None]  # each has its δ or fallback
    return Solution(
        tau,
        levels,
        [r.status for r in results],
        [r.iterations for r in results],
        [r.primal_residual for r in results],
        [r.dual_residual for r in results],
        dropped,
        "; ".join(r.note for r in results if r.note),
    )


def _invalid_dynamics(n: int, levels: int) -> Solution:
    status = [LevelStatus.INVALID_INPUT] + [LevelStatus.SKIPPED] * (levels - 1)
    message = INVALID_DYNAMICS_NOTE
    zeros = [0] * levels
    return Solution(
        np.zeros(n), [np.zeros(n) for _ in range(levels)], status, zeros,
        [0.0] * levels, [0.0] * levels, zeros, message,
    )  # fmt: skip


# The levels' notes, one function each: the compiled cascade (hqp.runtime.compiled) writes its notes
# with these too.

INVALID_DYNAMICS_NOTE = "level 1 not solved: non-finite dynamics (M⁻¹, its factor or ĥ)"


def invalid_note(i: int) -> str:
    return f"level {i + 1} not solved: non-finite J, F, acceleration or bound"


def not_converged_note(i: int, status: str, iterations: int) -> str:
    return f"level {i + 1} not solved: ProxSuite {status} after {iterations} it"


def infeasible_note(i: int, steps: int) -> str:
    return f"level {i + 1} not solved: its rows cannot all hold (active set, {steps} steps)"


def missed_bound_note(i: int, slack: float) -> str:
    return f"level {i + 1} saturated: its bound is missed by up to {slack:.3g}"


def widened_note(excess: float) -> str:
    return (
        "level 1: the torque limits and the joint limits are incompatible: the joint-"
        f"acceleration bounds widened by up to {excess:.3g} rad/s²"
    )


def saturation_note(i: int, change: float, lo, hi) -> str:
    """How much (``change`` [N m]) the limits moved level i's torque; at level 1, also where ĥ
    alone is outside (``lo``, ``hi``: the box on τ, τ_min − ĥ and τ_max − ĥ)."""
    note = f"level {i + 1} saturated: the limits move its torque by {change:.3g} N m"
    if lo is None or hi is None:
        return note
    outside = np.maximum(lo, -hi)  # (n,) [N m], > 0 where ĥ alone is outside a limit
    if i == 0 and np.any(outside > 0.0):
        joints = [int(j) + 1 for j in np.flatnonzero(outside > 0.0)]
        note += f"; ĥ alone is outside the limits at joints {joints}, by {outside.max():.3g} N m"
    return note
