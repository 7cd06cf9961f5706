"""The engine that solves one cascade level's QP (``hqp.solvers.cascade``), through the
``LevelSolver`` interface (``hqp.core.contract``): ProxSuite's dense QP
(``hqp.solvers.proxsuite_levels``) and, before it where chosen, another level solver: the dual
active-set method (``hqp.solvers.active_set.ActiveSetLevels``) or any qpsolvers backend
(``hqp.solvers.qpsolvers_levels``).

With the ``proxsuite`` engine every level QP and every least-violation QP (``rows_infeasible``)
is ProxSuite's: warm-started from the level's previous result where that converged, then cold
in chunks, each polished to the KKT point (``hqp.solvers.polish``). With a first solver, a level
is solved by it cold; ProxSuite's cold solve runs only where it cannot decide (a step budget
spent, rows that miss only by rounding). How the settings were chosen, with the measurements,
is in ``bench/README.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hqp.core.contract import LevelAnswer, LevelQP, LevelSolver, LevelStatus
from hqp.solvers.active_set import ActiveSetLevels
from hqp.solvers.levels import INFINITY, LevelProblem
from hqp.solvers.notes import infeasible_note, not_converged_note
from hqp.solvers.proxsuite_levels import ProxSuiteLevels, ProxSuiteSettings

#: The rows are infeasible where their least violation is above this fraction of (1 + the size
#: of the row's terms) on some row; below it, rounding (``LevelEngine.rows_infeasible``).
INFEASIBILITY_TOL = 1e-9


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
    infeasible: bool = False  # not solved: the first solver proved the rows infeasible


def first_solver(engine: str) -> LevelSolver | None:
    """The level solver that runs before ProxSuite for ``controller.qp.engine`` = ``engine``:
    the dual active-set method for ``active_set``, none for ``proxsuite``."""
    return ActiveSetLevels() if engine == "active_set" else None


def _solved(problem: LevelProblem, answer: LevelAnswer) -> LevelResult:
    assert answer.x is not None
    delta, slack = problem.split(answer.x)
    primal, dual = answer.residuals
    return LevelResult(delta, LevelStatus.SOLVED, answer.iterations, primal, dual, slack=slack)


class EngineSolver:
    """The cascade's engine as one ``LevelSolver``: ``first`` (where there is one) cold, then
    ProxSuite (``proxsuite``) where it cannot decide. ``hqp bench``'s QP shoot-out times this
    object, as the cascade runs it."""

    def __init__(self, first: LevelSolver | None, proxsuite: ProxSuiteLevels) -> None:
        self.first, self.proxsuite = first, proxsuite

    @property
    def name(self) -> str:
        """``proxsuite``, or the first solver's name (``active_set``, a qpsolvers backend)."""
        return "proxsuite" if self.first is None else self.first.name

    def forget(self, level: int) -> None:
        self.proxsuite.forget(level)
        if self.first is not None:
            self.first.forget(level)

    def solve(
        self,
        level: int,
        qp: LevelQP,
        rank: int,
        eps: float,
        budget: int | None = None,
        resume: bool = False,
        feasible: bool = False,
        zero_is_feasible: bool | None = None,
    ) -> LevelAnswer:
        """By the first solver where there is one (ProxSuite's last result is then stale); by
        ProxSuite where it cannot decide (neither solved nor, where the rows may be infeasible,
        proved them so) or there is none. ``zero_is_feasible``: ``ProxSuiteLevels.solve``'s."""
        if self.first is not None and not resume:
            answer = self.first.solve(level, qp, rank, eps, budget, feasible=feasible)
            self.proxsuite.forget(level)
            if answer.x is not None or (answer.infeasible and not feasible):
                return answer
        return self.proxsuite.solve(
            level, qp, rank, eps, budget, resume, feasible, zero_is_feasible=zero_is_feasible
        )


class LevelEngine:
    """The QP engine of a cascade of ``levels`` levels, with its solvers' state across ticks.

    Args:
        levels: how many levels.
        max_iter: ProxSuite's outer-iteration bound for a cold solve of one level.
        first: the level solver that solves a cold level before ProxSuite (``first_solver``),
            ProxSuite only where it cannot decide; None: ProxSuite alone.
    """

    def __init__(self, levels: int, max_iter: int, first: LevelSolver | None = None) -> None:
        self.levels, self.max_iter = levels, max_iter
        self._rows_failed: set[int] = set()  # levels whose rows did not hold at their last solve
        self.solver = EngineSolver(first, ProxSuiteLevels(ProxSuiteSettings(max_iter=max_iter)))
        # the least-violation QPs: cold, one chunk of the whole budget, polished
        self._least_violation = ProxSuiteLevels(
            ProxSuiteSettings(max_iter=max_iter, chunk=None, warm=False)
        )

    @property
    def name(self) -> str:
        return self.solver.name

    @property
    def first(self) -> LevelSolver | None:
        return self.solver.first

    @first.setter
    def first(self, solver: LevelSolver | None) -> None:
        self.solver.first = solver

    @property
    def chunks(self) -> int:
        """How many chunks of outer iterations ProxSuite's cold solve has."""
        return self.solver.proxsuite.settings.chunks

    def reset(self) -> None:
        """Forget the warm starts and the rows' last outcomes: the next tick solves every level
        cold."""
        self.solver.proxsuite.reset()
        self._rows_failed.clear()

    def rows_held(self, i: int) -> bool:
        """Whether level i's rows that may be infeasible held at its last solve (True before
        its first: ``hqp.solvers.infeasibility``)."""
        return i not in self._rows_failed

    def note_rows(self, i: int, held: bool) -> None:
        """Level i's rows held (or not) this tick."""
        if held:
            self._rows_failed.discard(i)
        else:
            self._rows_failed.add(i)

    def forget(self, i: int) -> None:
        """Level i was solved without a QP: the solvers' previous results are stale."""
        self.solver.forget(i)

    def solve(
        self,
        i: int,
        problem: LevelProblem,
        eps: float,
        budget: int | None = None,
        resume: bool = False,
        feasible: bool = True,
    ) -> LevelResult:
        """Level i's QP to the tolerance ``eps`` by ``EngineSolver.solve``. ``budget``: at most
        that many chunks of ProxSuite's cold solve; ``resume``: the chunks a budgeted call
        left; ``feasible``: the rows are known to have a point (False: they may be infeasible,
        which the first solver may prove)."""
        zero = i > 0 and problem.slack is None  # (below level 1 the rows contain δ = 0)
        answer = self.solver.solve(
            i, problem.qp(), problem.rank, eps, budget, resume, feasible, zero_is_feasible=zero
        )
        if answer.x is not None:
            return _solved(problem, answer)
        if answer.infeasible:
            note = infeasible_note(i, answer.iterations)
            status = LevelStatus.NOT_CONVERGED
            return LevelResult(None, status, answer.iterations, note=note, infeasible=True)
        note = not_converged_note(i, answer.status, answer.iterations)
        return LevelResult(
            None, LevelStatus.NOT_CONVERGED, answer.iterations, *answer.residuals, note=note,
            proxsuite_status=answer.status,
        )  # fmt: skip

    def rows_infeasible(self, i: int, problem: LevelProblem, eps: float) -> tuple[bool, int]:
        """(whether the rows l ≤ C δ ≤ u of ``problem``, which has no slack, cannot hold within
        its box and equalities; the Newton steps spent): the least violation

            min ½ ‖s‖²  s.t.  A δ = 0,  l ≤ C δ + s ≤ u,  lb ≤ δ ≤ ub

        always feasible, solved cold by ProxSuite and polished. Infeasible where some
        |s_j| > INFEASIBILITY_TOL (1 + |C_j| |δ|); undecided (False: the caller goes on) where
        this QP is not solved either."""
        qp_ = problem.qp()
        assert qp_.C is not None  # (a level with rows)
        N, C = qp_.n_var, qp_.C
        answer = self._least_violation.solve(i, least_violation(qp_), problem.rank, eps)
        if answer.x is None:
            return False, answer.iterations
        delta, violation = answer.x[:N], np.abs(answer.x[N:])
        size = 1.0 + np.abs(C) @ np.abs(delta)
        return bool(np.any(violation > INFEASIBILITY_TOL * size)), answer.iterations


def least_violation(qp: LevelQP) -> LevelQP:
    """The least violation of ``qp``'s rows C (``LevelEngine.rows_infeasible``), over (δ, s)."""
    assert qp.C is not None and qp.l is not None and qp.u is not None
    N, k = qp.n_var, qp.n_in
    P = np.zeros((N + k, N + k))
    P[N:, N:] = np.eye(k)
    far = np.full(k, INFINITY)
    lb = np.full(N, -INFINITY) if qp.box_lower is None else qp.box_lower
    ub = np.full(N, INFINITY) if qp.box_upper is None else qp.box_upper
    return LevelQP(
        P, np.zeros(N + k), np.hstack([qp.A, np.zeros((qp.A.shape[0], k))]), qp.b,
        np.hstack([qp.C, np.eye(k)]), qp.l, qp.u, np.concatenate([lb, -far]),
        np.concatenate([ub, far]),
    )  # fmt: skip
