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
over the box decides, once the QP with them has failed for a first chunk
(``hqp.solvers.infeasibility``);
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

Each level that needs a QP (its unlimited optimum N_i g_i misses a limit) is solved by
``hqp.solvers.engine``, by one of two engines (``qp_engine``): ``proxsuite``, the default,
ProxSuite's dense QP, warm-started from the level's previous result, polished to the KKT point
(``hqp.solvers.polish``); or ``active_set``, cold by a dual active-set method
(``hqp.solvers.active_set``: Goldfarb and Idnani's), which ends in a bounded number of exact
steps at the optimum or proves the level's rows infeasible, ProxSuite solving only the levels
it cannot decide. Rows that may be infeasible are decided by their least violation
(``hqp.solvers.infeasibility``), a QP ProxSuite solves.

A level whose QP does not converge (``NOT_CONVERGED``), or whose J, F or acceleration is not
finite (``INVALID_INPUT``), gets the fallback δ = 0 (at level 1: the point of the box nearest 0)
and every level below is ``SKIPPED`` (δ = 0): the higher levels are kept, the command stays
within the limits, and the message names the level and ProxSuite's status. The output is never
NaN. How the settings were chosen, with the measurements, is in ``bench/README.md``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from hqp.core.contract import (
    Dynamics,
    LevelRecord,
    LevelSolver,
    LevelStatus,
    Solution,
    Term,
    TorqueLimits,
    augmented_jacobians,
)
from hqp.core.errors import SolverError
from hqp.core.linalg import DEFAULT_RANK_TOL, AugmentedJacobians
from hqp.solvers.engine import LevelEngine, LevelResult, first_solver
from hqp.solvers.infeasibility import solve_maybe_infeasible, widened
from hqp.solvers.levels import (
    LevelProblem,
    inequality_problem,
    level_box,
    level_problem,
    stacked_rows,
)
from hqp.solvers.notes import (
    INVALID_DYNAMICS_NOTE,
    SATURATION_TOL,
    invalid_note,
    missed_bound_note,
    saturation_note,
)

__all__ = [
    "PIN_FACTOR",
    "SATURATION_TOL",
    "CascadeOptions",
    "CascadeQPSolver",
    "LevelProblem",
    "level_problem",
]

#: A bound of level ≥ 2 within PIN_FACTOR × (the largest QP tolerance of the levels above) of
#: zero is set to zero: the joint is pinned at its limit. The levels above are only accurate to
#: their tolerance, which leaves slivers like [−5e-8, 5e-9] N m on which ProxQP stalls. Pinning
#: tightens the box, or relaxes it by rounding only (τ_{i−1} is clipped into it), so the limits
#: are still met.
PIN_FACTOR = 1e3


@dataclass(frozen=True)
class CascadeOptions:
    """The cascade's options (``CascadeQPSolver``'s arguments of the same names; the YAML's
    ``controller.qp`` section and ``controller.rank_tolerance``)."""

    rank_tol: float = DEFAULT_RANK_TOL
    max_iter: int = 100
    eps_abs: float = 1e-10
    task_weight: float | None = None
    qp_engine: str = "proxsuite"

    @property
    def keeps_joint_limits(self) -> bool:
        return True  # (the bounds bind every level's QP)


#: what solves a level's QP (``CascadeQPSolver``'s ``qp_engine``; ``controller.qp.engine``)
QP_ENGINES = ("proxsuite", "active_set")


class CascadeQPSolver:
    """One dense ProxSuite QP per level, allocated once; ``update`` + warm start every tick.

    Args:
        dims: the dimension m_i of each level, highest priority first.
        rank_tol: relative singular-value threshold of ``hqp.core.linalg.row_basis``.
        max_iter: ProxSuite's outer-iteration bound for a cold solve of one level.
        eps_abs: tolerance of each level QP relative to the level's torque scale s_i =
            max(1 N m, ‖g_i‖∞, distance of its box from 0): ProxSuite's ``eps_abs`` is set to
            eps_abs·s_i on the primal residual [N m] and the dual residual [rad/s²]. eps_rel = 0:
            it scales the primal test by ‖δ‖, no help at δ ≈ 0, the hard case. A fixed
            absolute tolerance hits the floor of double precision where ‖M⁻¹ g_i‖∞ is large.
        task_weight: μ of the ``task`` objective (``hqp.solvers.levels``), or None for ``torque``.
        qp_engine: ``proxsuite`` (ProxSuite's dense QP alone: warm-started, its least violation
            deciding infeasible rows) or ``active_set`` (a cold level by the dual active-set
            method, ``hqp.solvers.active_set``, first; ProxSuite only where it cannot decide).
        level_solver: any ``LevelSolver`` (``hqp.core.contract``; e.g. a qpsolvers backend,
            ``hqp.solvers.qpsolvers_levels.QpsolversLevels``) to solve a cold level first in
            place of ``qp_engine``'s, ProxSuite only where it fails; the Python tick only.

    The torque box is the caller's, given at each ``solve`` (without one, the cascade is the
    projector). n, the number of joints, comes from the first tick (its box, or its M). Level
    i's QP has n_eq = min(rows above it, n) ≥ rank B equality rows, fixed: rows beyond rank B
    are zero with zero right-hand side, which ProxQP's proximal steps absorb. A level's QP is
    reallocated only when its shape changes (joint limits or fixtures appear): its rows and
    variables are fixed by the stack. ``LevelRecord.iterations`` counts the active-set method's
    steps and ProxSuite's Newton steps (``info.iter``) of the tick, warm attempt and cold retry
    together: at most WARM_MAX_ITER·MAX_ITER_IN + max_iter·MAX_ITER_IN of ProxSuite's
    (``hqp.solvers.engine``).

    ``recorder``: if set, called as ``recorder(i, problem, delta)`` after each level i whose
    QP was built this tick (``hqp bench`` rebuilds nothing: it records what the cascade solved).
    """

    name = "cascade_qp"
    short_name = "cascade"
    holds_inequalities = True
    keeps_joint_limits = True  # (CascadeOptions.keeps_joint_limits)
    #: an inequality level's rows bind the levels below as inequalities, not as equality rows
    equality_rows_only = True

    def __init__(
        self,
        dims: Sequence[int],
        rank_tol: float = DEFAULT_RANK_TOL,
        max_iter: int = 100,
        eps_abs: float = 1e-10,
        task_weight: float | None = None,
        qp_engine: str = "proxsuite",
        level_solver: LevelSolver | None = None,
    ) -> None:
        self.dims = [int(m) for m in dims]
        if not self.dims or min(self.dims) < 1:
            raise SolverError(f"dims must be a non-empty list of positive sizes, got {dims!r}")
        if max_iter < 1 or not eps_abs > 0.0:
            raise SolverError(f"need max_iter >= 1 and eps_abs > 0, got {max_iter}, {eps_abs}")
        if task_weight is not None and not task_weight > 0.0:
            raise SolverError(f"task_weight must be > 0 (or None), got {task_weight}")
        self.rank_tol, self.eps_abs, self.task_weight = rank_tol, float(eps_abs), task_weight
        self.n: int | None = None
        self.recorder: Callable[[int, LevelProblem, np.ndarray], None] | None = None
        if qp_engine not in QP_ENGINES:
            raise SolverError(f"unknown QP engine {qp_engine!r}: {' or '.join(QP_ENGINES)}")
        first = level_solver if level_solver is not None else first_solver(qp_engine)
        self.engine = LevelEngine(len(self.dims), int(max_iter), first)

    @classmethod
    def from_config(cls, dims: Sequence[int], options: CascadeOptions) -> CascadeQPSolver:
        return cls(
            dims,
            rank_tol=options.rank_tol,
            max_iter=options.max_iter,
            eps_abs=options.eps_abs,
            task_weight=options.task_weight,
            qp_engine=options.qp_engine,
        )

    @property
    def max_iter(self) -> int:
        """ProxSuite's outer-iteration bound for a cold solve of one level."""
        return self.engine.max_iter

    @property
    def qp_engine(self) -> str:
        """What solves a level's QP: ``proxsuite``, ``active_set`` (the class docstring) or a
        ``level_solver``'s name."""
        return self.engine.name

    @qp_engine.setter
    def qp_engine(self, value: str) -> None:
        if value not in QP_ENGINES:
            raise SolverError(f"unknown QP engine {value!r}: {' or '.join(QP_ENGINES)}")
        self.engine.first = first_solver(value)
        self.engine.reset()

    @property
    def active_set(self) -> bool:
        """Whether a cold level is solved by the dual active-set method first."""
        return self.engine.name == "active_set"

    def n_eq(self, i: int) -> int:
        """Level i's (fixed, zero-padded) number of equality rows."""
        assert self.n is not None
        return int(min(sum(self.dims[:i]), self.n))

    def reset(self) -> None:
        """Forget the warm starts: the next tick solves every level cold."""
        self.engine.reset()

    def solve(
        self,
        terms: Sequence[Term],
        dynamics: Dynamics,
        rows: AugmentedJacobians | None = None,
        limits: TorqueLimits | None = None,
    ) -> Solution:
        """The hierarchy's τ with τ + ĥ within ``limits`` (None: no box); ``rows``: the tick's
        augmented Jacobians (``augmented_jacobians``: of the equality levels, an inequality
        level's rows bind the levels below as inequalities), computed here if None."""
        n = dynamics.M.shape[0]
        if self.n is None:  # (the first tick: the box's size, or M's)
            self.n = n if limits is None else limits.lower.size
        if n != self.n or len(terms) != len(self.dims):
            raise SolverError(
                f"expected {len(self.dims)} terms for n = {self.n}, got {len(terms)} for n = {n}"
            )
        if limits is not None and limits.lower.shape != (n,):
            raise SolverError(f"expected torque limits for n = {n}, got {limits.lower.shape}")
        H = 0.5 * (dynamics.M_inv + dynamics.M_inv.T)  # (n, n) [1/(kg m²)]
        if not all(np.all(np.isfinite(a)) for a in (H, dynamics.M_chol, dynamics.h)):
            return _invalid_dynamics(n, len(self.dims))
        if rows is None:
            rows = augmented_jacobians(self, terms, dynamics.M_chol)
        lo = hi = None
        if limits is not None:  # box on τ, (n,) [N m]
            lo, hi = limits.lower - dynamics.h, limits.upper - dynamics.h
        return self._cascade(terms, dynamics, rows, H, lo, hi)

    def _cascade(self, terms, dynamics, rows, H, lo, hi) -> Solution:
        """The levels in order (``solve``); see the module docstring."""
        n = H.shape[0]
        bounds = dynamics.acceleration_bounds
        drift = np.zeros(n) if bounds is None else bounds.drift
        inequalities: list[tuple[np.ndarray, np.ndarray]] = []  # (K, required) of those above
        tau = np.zeros(n)
        results: list[LevelResult] = []
        dropped: list[int] = []
        tol_above, failed = 0.0, False  # the largest QP tolerance of the levels above [N m]
        for i, term in enumerate(terms):
            box = None if lo is None else level_box(lo, hi, tau, PIN_FACTOR * tol_above)
            problem = None
            if failed:
                result = LevelResult(None, LevelStatus.SKIPPED)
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

    def _solve(self, i: int, problem: LevelProblem | None, lo, hi) -> LevelResult:
        """Level i's δ: the closed form where it meets every constraint, else its QP's."""
        if problem is None:
            return LevelResult(None, LevelStatus.INVALID_INPUT, note=invalid_note(i))
        if problem.free_is_feasible():
            # the unlimited optimum meets every constraint: it is the QP's exact solution (the
            # constraints only remove points), so no QP is needed this tick; ProxSuite's next
            # solve starts cold (its previous result is stale)
            self.engine.forget(i)
            slack = None if problem.slack is None else np.zeros(problem.slack.b.size)
            return LevelResult(problem.free, LevelStatus.SOLVED, slack=slack)
        eps = self.eps_abs * problem.scale
        if problem.slack is not None:  # an inequality: its rows hard first, slack if it must
            hard = solve_maybe_infeasible(self.engine, i, problem.hard(), eps)
            if hard.delta is not None:
                hard.slack = np.zeros(problem.slack.b.size)
                return hard
        if i == 0 and problem.C is not None:
            result = solve_maybe_infeasible(self.engine, 0, problem, eps)
            if result.delta is None:
                result = widened(self.engine, problem, result, eps)
        else:
            result = self.engine.solve(i, problem, eps)
        if result.delta is not None and result.status is LevelStatus.SOLVED:
            result.status, result.note = _saturation(i, problem, result, lo, hi)
        return result


def _saturation(i: int, problem: LevelProblem, result: LevelResult, lo, hi) -> tuple:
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


def _solution(tau: np.ndarray, results: list[LevelResult], dropped: list[int]) -> Solution:
    levels = tuple(
        LevelRecord(r.delta, r.status, r.iterations, r.primal_residual, r.dual_residual, k)
        for r, k in zip(results, dropped, strict=True)
        if r.delta is not None  # (each has its δ or its fallback)
    )
    return Solution(tau, levels, "; ".join(r.note for r in results if r.note))


def _invalid_dynamics(n: int, levels: int) -> Solution:
    status = [LevelStatus.INVALID_INPUT] + [LevelStatus.SKIPPED] * (levels - 1)
    return Solution(
        np.zeros(n), tuple(LevelRecord(np.zeros(n), s) for s in status), INVALID_DYNAMICS_NOTE
    )
