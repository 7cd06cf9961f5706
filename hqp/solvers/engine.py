"""The engines that solve one cascade level's QP (``hqp.solvers.cascade``): the dual active-set
method (``hqp.solvers.active_set``), ProxSuite's dense QP with its objects and settings, and the
polish (``hqp.solvers.polish``) that certifies their answers.

A level's QP (``LevelProblem.qp``, a ``LevelQP``) is solved cold by the active-set method first,
which ends in a few steps at the exact optimum or proves the level's rows infeasible; ProxSuite
solves the levels it cannot decide (a step budget spent, rows that miss only by rounding),
warm-started from its previous result on the next tick where that converged (without the
active-set method), then cold in chunks of COLD_CHUNK outer iterations, each polished to the KKT
point. One dense ProxSuite QP per level and shape, allocated once. How the settings below were
chosen, with the measurements, is in ``bench/README.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from proxsuite import proxqp

from hqp.core.contract import LevelQP, LevelStatus
from hqp.solvers.active_set import INFEASIBLE, SOLVED, dual_active_set
from hqp.solvers.levels import INFINITY, LevelProblem
from hqp.solvers.notes import infeasible_note, not_converged_note
from hqp.solvers.polish import polish, refine

#: Outer-iteration budget of the warm-started attempt before the cold retry (``LevelEngine.solve``).
WARM_MAX_ITER = 20
#: The cold solve runs in chunks of this many outer iterations, each followed by the polish,
#: which certifies the optimum from ProxSuite's iterate as soon as its active set is right:
#: ProxSuite's full budget (max_iter outer iterations) is spent only where that fails.
COLD_CHUNK = 10
#: Inner (Newton) iterations per outer one: with ProxSuite's default (1,500) one stalled warm
#: start can run for very many Newton steps although ``max_iter`` (outer) is bounded.
MAX_ITER_IN = 20
#: The rows are infeasible where their least violation is above this fraction of (1 + the size
#: of the row's terms) on some row; below it, rounding (``LevelEngine.rows_infeasible``).
INFEASIBILITY_TOL = 1e-9

#: ProxSuite's factorisation of each level's KKT system. Its default for these sizes
#: (PrimalDualLDLT, updated row by row as the active set changes) took a median of 400-450
#: Newton steps per tick at random binding states, against 21-35 for PrimalLDLT (refactorised
#: each step: cheap at n = 7), which also left fewer levels unsolved and was faster; the shipped
#: scenarios' results are the same to the digit (the polish makes each level exact). Its row
#: updates also read out of bounds in C++ on one level sequence (an Eigen assertion in a debug
#: build).
DENSE_BACKEND = proxqp.dense.DenseBackend.PrimalLDLT
_DENSE = proxqp.dense.HessianType.Dense
_IG = proxqp.InitialGuess
_SOLVED = proxqp.QPSolverOutput.PROXQP_SOLVED


@dataclass
class LevelResult:
    """What solving one level gave (the cascade turns it into a ``LevelRecord``)."""

    delta: np.ndarray | None  # (n,) [N m]; None: not solved
    status: LevelStatus
    iterations: int = 0
    primal_residual: float = 0.0
    dual_residual: float = 0.0
    note: str = ""
    slack: np.ndarray | None = None  # an inequality level's slack
    proxsuite_status: str = ""  # ProxSuite's last status, where not solved
    infeasible: bool = False  # not solved: the active-set method proved the rows infeasible


def proxsuite_qp(n_var: int, n_eq: int, n_in: int, box: bool) -> proxqp.dense.QP:
    """A dense ProxSuite QP of that shape, with the cascade's settings."""
    qp = proxqp.dense.QP(n_var, n_eq, n_in, box, _DENSE, DENSE_BACKEND)
    s = qp.settings
    s.eps_rel, s.max_iter_in, s.verbose = 0.0, MAX_ITER_IN, False
    # Each level QP is feasible and strictly convex (``hqp.solvers.cascade``), so a certificate
    # of infeasibility is always false; ProxSuite raised PRIMAL_INFEASIBLE on degenerate
    # feasible levels even at eps_primal_inf = 1e-14. A negative tolerance disables it.
    s.eps_primal_inf = s.eps_dual_inf = -1.0
    return qp


def proxsuite_args(qp: LevelQP) -> tuple:
    """``qp`` as ProxSuite's dense ``init`` and ``update`` take it: (P, c, A, b, C, l, u[, lb,
    ub]), the box only where there is one."""
    args = (qp.P, qp.c, qp.A, qp.b, qp.C, qp.l, qp.u)
    return args + ((qp.box_lower, qp.box_upper) if qp.box_lower is not None else ())


def _start(qp: proxqp.dense.QP, attempt: str, args: tuple, max_iter: int) -> None:
    """Set ``qp`` up for one attempt: ``warm`` (the previous tick's result, WARM_MAX_ITER outer
    iterations), ``cold`` (after ``cleanup``: without it a failed warm attempt fails the cold
    solve as well; the first chunk) or ``resume`` (the cold solve's next chunk)."""
    if attempt == "warm":
        # the preconditioner of the previous tick is kept: the matrices change little from one
        # tick to the next (bench/README.md)
        qp.update(*args, update_preconditioner=False)
        qp.settings.initial_guess = _IG.WARM_START_WITH_PREVIOUS_RESULT
        qp.settings.max_iter = WARM_MAX_ITER
    elif attempt == "cold":
        qp.cleanup()
        qp.init(*args)
        qp.settings.initial_guess = _IG.EQUALITY_CONSTRAINED_INITIAL_GUESS
        qp.settings.max_iter = min(COLD_CHUNK, max_iter)
    else:  # the cold solve goes on from where its last chunk stopped
        qp.settings.initial_guess = _IG.WARM_START_WITH_PREVIOUS_RESULT
        qp.settings.max_iter = COLD_CHUNK


def _solved(
    problem: LevelProblem, x: np.ndarray, iterations: int, residuals: tuple[float, float]
) -> LevelResult:
    delta, slack = problem.split(x)
    primal, dual = residuals
    return LevelResult(delta, LevelStatus.SOLVED, iterations, primal, dual, slack=slack)


class LevelEngine:
    """The QP engines of a cascade of ``levels`` levels, with their state across ticks: one
    ProxSuite QP per level (reallocated only when the level's shape changes), whether each
    level's last result converged (a warm start), the least-violation QPs.

    Args:
        levels: how many levels.
        max_iter: ProxSuite's outer-iteration bound for a cold solve of one level.
        active_set: solve a cold level by the dual active-set method first, ProxSuite only where
            it cannot decide; False: ProxSuite alone.
    """

    def __init__(self, levels: int, max_iter: int, active_set: bool) -> None:
        self.max_iter, self.active_set = max_iter, active_set
        self._qps: list[proxqp.dense.QP | None] = [None] * levels
        self._shapes: list[tuple[int, int, int, bool] | None] = [None] * levels
        self._warm = [False] * levels  # level i's last result converged: warm-start
        self._phase_qps: dict[tuple, proxqp.dense.QP] = {}  # (level, shape): rows_infeasible's

    @property
    def chunks(self) -> int:
        """How many chunks of COLD_CHUNK outer iterations the cold solve has."""
        return -(-self.max_iter // COLD_CHUNK)

    def reset(self) -> None:
        """Forget the warm starts: the next tick solves every level cold."""
        self._warm = [False] * len(self._warm)

    def forget(self, i: int) -> None:
        """Level i was solved without ProxSuite: its previous result is stale."""
        self._warm[i] = False

    def _qp(self, i: int, problem: LevelProblem) -> proxqp.dense.QP:
        """Level i's ProxSuite QP for the shape of ``problem`` (allocated on first use)."""
        shape = (problem.n_var, problem.A.shape[0], problem.n_in, problem.lb is not None)
        qp = self._qps[i]
        if qp is None or self._shapes[i] != shape:
            qp = proxsuite_qp(*shape)
            self._qps[i], self._shapes[i], self._warm[i] = qp, shape, False
        return qp

    def _attempts(self, i: int, budget: int | None, skip: int) -> list[str]:
        """The attempts of ``solve``: warm (where the last result converged, ProxSuite alone),
        then cold in chunks of COLD_CHUNK outer iterations up to max_iter, each chunk resuming
        from the last; ``skip`` > 0: the chunks after the first ``skip`` only."""
        if skip:
            return ["resume"] * max(self.chunks - skip, 0)
        # (with the active-set method the cold solve comes first: it is cheaper than
        # ProxSuite's warm start, a few steps where the state moved little)
        warm = self._warm[i] and not self.active_set
        attempts = (["warm"] if warm else []) + ["cold"] + ["resume"] * (self.chunks - 1)
        return attempts if budget is None else attempts[: int(warm) + budget]

    def solve(
        self, i: int, problem: LevelProblem, eps: float, budget: int | None = None, skip: int = 0
    ) -> LevelResult:
        """Solve level i's QP to ProxSuite's tolerance ``eps`` (``eps_abs``): with
        ``active_set``, by the dual active-set method first (``_active_set``), ProxSuite's cold
        solve only where that cannot decide; without it, by ProxSuite alone (``_attempts``).
        WARM_START_WITH_PREVIOUS_RESULT needs a few Newton steps where the problem moves little
        between ticks, but can stall where it jumps; box duals cannot be passed as a warm start.
        After each attempt the polish makes the answer the exact KKT point where its active set
        settles; it also accepts a stalled attempt's answer when that makes it the certified
        optimum (feasible, multipliers of the right signs), so the cold retry runs only where it
        does not. ``budget``: at most that many chunks of the cold solve; ``skip``: the chunks
        after the first ``skip`` only, from where a budgeted call stopped."""
        qp = self._qp(i, problem)
        level = problem.qp()
        args = proxsuite_args(level)
        qp.settings.eps_abs = eps
        its, status, tried_zero, residuals = 0, "", skip > 0, (0.0, 0.0)
        for attempt in self._attempts(i, budget, skip):
            if attempt == "cold" and self.active_set:
                found = self._active_set(i, problem, level, budget is not None)
                if found is not None:
                    found.iterations += its
                    return found
            _start(qp, attempt, args, self.max_iter)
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
            exact = polish(level, problem.rank, x)
            if self._warm[i] or exact is not None:
                return _solved(problem, x if exact is None else exact, its, residuals)
            if i > 0 and problem.slack is None and not tried_zero:
                # δ = 0 is feasible below level 1 (the rows are widened to contain it), and
                # where the limits pin joints at zero it can be the only feasible point, the
                # vertex ProxSuite stalls at: the polish from there, once
                tried_zero = True
                exact = polish(level, problem.rank, np.zeros(problem.n_var))
                if exact is not None:
                    return _solved(problem, exact, its, residuals)
        note = not_converged_note(i, status, its)
        return LevelResult(
            None, LevelStatus.NOT_CONVERGED, its, *residuals, note=note, proxsuite_status=status
        )

    def _active_set(
        self, i: int, problem: LevelProblem, level: LevelQP, may_be_infeasible: bool
    ) -> LevelResult | None:
        """Level i's QP by the dual active-set method, which ends at the exact optimum (its KKT
        point to rounding, as the polish's is): the result, or None where ProxSuite's cold
        solve is to go on (the method could not decide, or found rows infeasible that cannot
        be: rounding). Rows it proves infeasible, where they can be, give an unsolved result
        marked ``infeasible``."""
        # (rows that cannot be infeasible: a lower level's, widened to contain δ = 0; level 1's
        # widened; a slack form)
        status, x, steps, active, sides = dual_active_set(
            level, problem.rank, feasible=not may_be_infeasible
        )
        self._warm[i] = False  # (ProxSuite's last result is stale)
        if status == INFEASIBLE and may_be_infeasible:
            note = infeasible_note(i, steps)
            return LevelResult(None, LevelStatus.NOT_CONVERGED, steps, note=note, infeasible=True)
        if status != SOLVED or x is None:
            return None
        # one KKT solve on the method's active set: its active box rows exact, its other active
        # rows to rounding, as the polish leaves them (the method's own iterate carries the
        # rounding of its updates, up to 1e-9 relative where a level's P or rows are
        # ill-conditioned: the slack form's μ M⁻¹ beside the rows' inertia, near-dependent
        # rows below binding limits), so that both backends agree to rounding
        exact = refine(level, problem.rank, active, sides)
        delta, slack = problem.split(x if exact is None else exact)
        return LevelResult(delta, LevelStatus.SOLVED, steps, slack=slack)

    def rows_infeasible(self, i: int, problem: LevelProblem, eps: float) -> tuple[bool, int]:
        """(whether the rows l ≤ C δ ≤ u of ``problem``, which has no slack, cannot hold within
        its box and equalities; the Newton steps spent): the least violation

            min ½ ‖s‖²  s.t.  A δ = 0,  l ≤ C δ + s ≤ u,  lb ≤ δ ≤ ub

        always feasible, solved cold by ProxSuite and polished. Infeasible where some
        |s_j| > INFEASIBILITY_TOL (1 + |C_j| |δ|); undecided (False: the caller goes on) where
        this QP is not solved either."""
        qp_ = problem.qp()
        assert qp_.C is not None  # (a level with rows)
        N, k, C = qp_.n_var, qp_.n_in, qp_.C
        P1 = np.zeros((N + k, N + k))
        P1[N:, N:] = np.eye(k)
        far = np.full(k, INFINITY)
        lb = np.full(N, -INFINITY) if qp_.box_lower is None else qp_.box_lower
        ub = np.full(N, INFINITY) if qp_.box_upper is None else qp_.box_upper
        phase = LevelQP(
            P1, np.zeros(N + k), np.hstack([qp_.A, np.zeros((qp_.A.shape[0], k))]), qp_.b,
            np.hstack([C, np.eye(k)]), qp_.l, qp_.u, np.concatenate([lb, -far]),
            np.concatenate([ub, far]),
        )  # fmt: skip
        shape = (N + k, qp_.A.shape[0], k)
        qp = self._phase_qps.get((i, shape))
        if qp is None:
            qp = self._phase_qps[(i, shape)] = proxsuite_qp(*shape, True)
        qp.settings.eps_abs = eps
        qp.settings.max_iter = self.max_iter
        qp.settings.initial_guess = _IG.EQUALITY_CONSTRAINED_INITIAL_GUESS
        qp.cleanup()  # (cold: nothing of an earlier solve carries over)
        qp.init(*proxsuite_args(phase))
        qp.solve()
        x, steps = qp.results.x, int(qp.results.info.iter)
        if not np.all(np.isfinite(x)):
            return False, steps
        exact = polish(phase, problem.rank, x)
        if exact is None and qp.results.info.status != _SOLVED:
            return False, steps
        z = x if exact is None else exact
        delta, violation = z[:N], np.abs(z[N:])
        size = 1.0 + np.abs(C) @ np.abs(delta)
        return bool(np.any(violation > INFEASIBILITY_TOL * size)), steps
