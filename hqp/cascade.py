"""Cascaded torque QP: the strict hierarchy of ``hqp.projector`` that also respects torque limits.

Level i (highest priority first) adds the torque δ_i [N m] that solves

    δ_i = argmin_δ ½ (δ − g_i)ᵀ M⁻¹ (δ − g_i),       g_i = J_iᵀ F_i
          s.t.  B M⁻¹ δ = 0                          B: independent rows of [J_1; …; J_{i−1}]
                τ_min − ĥ − τ_{i−1} ≤ δ ≤ τ_max − ĥ − τ_{i−1}
    τ_i = τ_{i−1} + δ_i

(F_i includes the feed-forward Λ_{i|N} a_i of a task that carries an acceleration, through the
projector's ``hqp.linalg.feedforward_force``.) ``level_problem`` builds this QP; the cascade
and ``hqp bench`` (through ``CascadeQPSolver.recorder``) see the same object.

With joint limits (``Dynamics.acceleration_bounds``: q̈ = M⁻¹ τ + drift within [q̈_min, q̈_max],
``hqp.joint_limits``) every level also keeps

                q̈_min − drift − M⁻¹ τ_{i−1} ≤ M⁻¹ δ ≤ q̈_max − drift − M⁻¹ τ_{i−1}

as n inequality rows of its QP. Which gives way when they cannot all hold, in this order: the
torque box is physical and always holds; then the joint limits; then the tasks, level by level.
At level 1 the joint rows are widened to contain the acceleration of the box point nearest 0
when the QP with them does not converge (the box and the joint rows are then incompatible;
the message says so); at each lower level they are widened to contain the acceleration the
levels above already command (δ = 0), so that a lower level never pays for a higher one's
saturation and stays feasible.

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

A level whose QP does not converge (``NOT_CONVERGED``), or whose J, F or acceleration is not
finite (``INVALID_INPUT``), gets the fallback δ = 0 (at level 1: the point of the box nearest 0)
and every level below is ``SKIPPED`` (δ = 0): the higher levels are kept, the command stays
within the limits, and the message names the level and ProxSuite's status. The output is never
NaN. How the settings below were chosen, with the measurements, is in ``bench/README.md``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from proxsuite import proxqp

from .errors import SolverError
from .linalg import (
    DEFAULT_RANK_TOL,
    AugmentedJacobians,
    RowBasis,
    feedforward_force,
    nullspace_task_inertia,
)
from .solver import AccelerationBounds, Dynamics, LevelStatus, Solution, Term, TorqueLimits

if TYPE_CHECKING:
    from .config import ControllerConfig

#: A bound of level ≥ 2 within PIN_FACTOR × (the largest QP tolerance of the levels above) of
#: zero is set to zero: the joint is pinned at its limit. The levels above are only accurate to
#: their tolerance, which leaves slivers like [−5e-8, 5e-9] N m on which ProxQP stalls. Pinning
#: tightens the box, or relaxes it by rounding only (τ_{i−1} is clipped into it), so the limits
#: are still met.
PIN_FACTOR = 1e3
#: Outer-iteration budget of the warm-started attempt before the cold retry (``_solve_level``).
WARM_MAX_ITER = 20
#: Inner (Newton) iterations per outer one: with ProxSuite's default (1,500) one stalled warm
#: start can run for very many Newton steps although ``max_iter`` (outer) is bounded.
MAX_ITER_IN = 20
#: A level is "saturated" when the limits move δ_i from its unlimited value N_i g_i by more than
#: this fraction of max(‖N_i g_i‖∞, 1 N m).
SATURATION_TOL = 1e-6

_IG = proxqp.InitialGuess
_SOLVED = proxqp.QPSolverOutput.PROXQP_SOLVED


@dataclass(frozen=True)
class LevelProblem:
    """One level's QP of the module docstring, ``min ½ δᵀHδ − (H g)ᵀδ  s.t.  A δ = 0,
    lb ≤ δ ≤ ub``, for n joints.

    Attributes:
        H: (n, n) M⁻¹, symmetrised [1/(kg m²)].
        g: (n,) the level's own torque J_iᵀ F_i [N m].
        A: (n_eq, n) rows B M⁻¹ / σ (so that A M Aᵀ = I on them), then zero rows up to the
            QP's fixed n_eq; ``rank`` rows are independent.
        rank: the number of independent rows of A.
        free: (n,) the unlimited optimum N_i g_i [N m] (the projector's level torque).
        dropped: rows of the augmented Jacobian above found dependent.
        lb, ub: (n,) the box on δ [N m], or None without torque limits.
        scale: the level's torque scale [N m] (``_torque_scale``), which its tolerance scales.
        l, u: (n,) bounds on the rows H δ (the joint acceleration δ adds) [rad/s²], or None
            without joint limits.
        P, centre: the objective ½ (δ − centre)ᵀ P (δ − centre): P = H and centre = g for the
            ``torque`` objective, P = (J M⁻¹)ᵀ Λ_{i|N} (J M⁻¹) + μ H and centre = N_i g for
            ``task`` (``level_problem``); None: the torque objective.
    """

    H: np.ndarray
    g: np.ndarray
    A: np.ndarray
    rank: int
    free: np.ndarray
    dropped: int
    lb: np.ndarray | None
    ub: np.ndarray | None
    scale: float
    l: np.ndarray | None = None
    u: np.ndarray | None = None
    P: np.ndarray | None = None
    centre: np.ndarray | None = None

    @property
    def objective(self) -> tuple[np.ndarray, np.ndarray]:
        """(P, c) of the objective ½ δᵀ P δ + cᵀ δ."""
        if self.P is None or self.centre is None:
            return self.H, -self.H @ self.g
        return self.P, -self.P @ self.centre

    def feasible(self, delta: np.ndarray) -> bool:
        """Whether δ meets the box and the joint rows (the equalities are not checked)."""
        if self.lb is not None and self.ub is not None:
            if not np.all((delta >= self.lb) & (delta <= self.ub)):
                return False
        if self.l is not None and self.u is not None:
            a = self.H @ delta
            return bool(np.all((a >= self.l) & (a <= self.u)))
        return True

    def free_is_feasible(self) -> bool:
        """Whether N_i g_i meets the box and the joint rows: it is then the QP's exact
        solution."""
        return self.feasible(self.free)

    def with_rows(self, l: np.ndarray, u: np.ndarray) -> LevelProblem:
        return dataclasses.replace(self, l=l, u=u)


def level_problem(
    term: Term,
    basis: RowBasis | None,
    H: np.ndarray,
    M_chol: np.ndarray,
    n_eq: int,
    box: tuple[np.ndarray, np.ndarray] | None,
    rows: tuple[np.ndarray, np.ndarray] | None = None,
    task_weight: float | None = None,
) -> LevelProblem | None:
    """Level QP of ``term`` below the levels whose row basis is ``basis`` (None at the top),
    with the box ``box`` = (lb, ub) on δ [N m] and the joint rows ``rows`` = (l, u) on H δ
    [rad/s²]; None if J, F or the acceleration is not finite.

    ``task_weight`` μ: None for the ``torque`` objective ½ (δ − g)ᵀ M⁻¹ (δ − g); a number for
    the ``task`` objective ½ ‖J M⁻¹ (δ − N_i g)‖²_{Λ_{i|N}} + ½ μ (δ − N_i g)ᵀ M⁻¹ (δ − N_i g),
    which misses the task's own acceleration as little as the limits allow and spends the
    level's freedom in the task's null space (cost μ) to do so. Both have the same unlimited
    optimum N_i g (the projector's), and the same units (those of ½ δᵀ M⁻¹ δ)."""
    a = term.acceleration
    # one reduction instead of one per array: a NaN or inf anywhere makes the sum non-finite
    # (the rows above were checked at their own level)
    total = term.J.sum() + term.F.sum() + (0.0 if a is None else a.sum())
    if not np.isfinite(total):
        return None
    F = term.F if a is None else feedforward_force(term.J, term.F, a, M_chol, basis)  # (m,)
    g = term.J.T @ F
    A, free, dropped, rank = np.zeros((n_eq, H.shape[0])), g, 0, 0
    if basis is not None:
        rank, dropped = basis.rank, basis.dropped
        if rank:
            A[:rank] = (basis.B @ H) / basis.sigma[:, None]
            free = g - basis.B.T @ ((basis.B @ (H @ g)) / basis.sigma**2)
    lb, ub = box if box is not None else (None, None)
    l, u = rows if rows is not None else (None, None)
    problem = LevelProblem(H, g, A, rank, free, dropped, lb, ub, _torque_scale(g, lb, ub), l, u)
    if task_weight is None or problem.free_is_feasible():
        return problem  # (the closed form is the optimum of either objective then)
    Lambda = nullspace_task_inertia(term.J, None, M_chol, basis=basis)  # (m, m) [task inertia]
    K = term.J @ H  # (m, n): the task acceleration per unit of torque
    P = K.T @ Lambda @ K + task_weight * H
    return dataclasses.replace(problem, P=0.5 * (P + P.T), centre=free)


@dataclass
class _LevelResult:
    delta: np.ndarray | None  # None: not solved
    status: LevelStatus
    iterations: int = 0
    primal_residual: float = 0.0
    dual_residual: float = 0.0
    note: str = ""


class CascadeQPSolver:
    """One dense ProxSuite QP per level, allocated once; ``update`` + warm start every tick.

    Args:
        dims: the dimension m_i of each level, highest priority first.
        limits: box on τ_c = τ + ĥ [N m], or None for no box (then it is the projector).
        rank_tol: relative singular-value threshold of ``hqp.linalg.row_basis``.
        max_iter: ProxSuite's outer-iteration bound for a cold solve of one level.
        eps_abs: tolerance of each level QP relative to the level's torque scale s_i =
            max(1 N m, ‖g_i‖∞, distance of its box from 0): ProxSuite's ``eps_abs`` is set to
            eps_abs·s_i on the primal residual [N m] and the dual residual [rad/s²]. eps_rel = 0:
            it scales the primal test by ‖δ‖, no help at δ ≈ 0, the hard case. A fixed
            absolute tolerance hits the floor of double precision where ‖M⁻¹ g_i‖∞ is large.

    n, the number of joints, comes from ``limits``, else from the first tick. Level i's QP has
    n_eq = min(rows above it, n) ≥ rank B equality rows, fixed: rows beyond rank B are zero with
    zero right-hand side, which ProxQP's proximal steps absorb. ``Solution.iterations`` counts
    ProxSuite's Newton steps (``info.iter``) of the tick, warm attempt and cold retry together:
    at most WARM_MAX_ITER·MAX_ITER_IN + max_iter·MAX_ITER_IN per level.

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
    ) -> None:
        self.dims = [int(m) for m in dims]
        if not self.dims or min(self.dims) < 1:
            raise SolverError(f"dims must be a non-empty list of positive sizes, got {dims!r}")
        if max_iter < 1 or not eps_abs > 0.0:
            raise SolverError(f"need max_iter >= 1 and eps_abs > 0, got {max_iter}, {eps_abs}")
        self.limits, self.rank_tol = limits, rank_tol
        self.max_iter, self.eps_abs = int(max_iter), float(eps_abs)
        if task_weight is not None and not task_weight > 0.0:
            raise SolverError(f"task_weight must be > 0 (or None), got {task_weight}")
        self.task_weight = task_weight
        self.n: int | None = None
        self._n_in = 0  # inequality rows per level QP: n with joint limits, else 0
        self.recorder: Callable[[int, LevelProblem, np.ndarray], None] | None = None
        self._qps: list[proxqp.dense.QP] = []
        self._warm: list[bool] = []  # level i's last result converged: warm-start from it
        if limits is not None:
            self._allocate(limits.lower.size)

    @classmethod
    def from_config(
        cls, dims: Sequence[int], limits: TorqueLimits, config: ControllerConfig
    ) -> CascadeQPSolver:
        return cls(
            dims,
            limits,
            rank_tol=config.rank_tolerance,
            max_iter=config.qp.max_iter,
            eps_abs=config.qp.eps_abs,
            task_weight=config.qp.task_weight if config.qp.objective == "task" else None,
        )

    def _allocate(self, n: int, n_in: int = 0) -> None:
        self.n, self._n_in = n, n_in
        self._qps, self._warm = [], []
        for above in np.cumsum([0, *self.dims[:-1]]):
            qp = proxqp.dense.QP(n, int(min(above, n)), n_in, self.limits is not None)
            s = qp.settings
            s.eps_rel, s.max_iter_in, s.verbose = 0.0, MAX_ITER_IN, False
            # Each level QP is feasible and strictly convex (module docstring), so a certificate
            # of infeasibility is always false; ProxSuite raised PRIMAL_INFEASIBLE on degenerate
            # feasible levels even at eps_primal_inf = 1e-14. A negative tolerance disables it.
            s.eps_primal_inf = s.eps_dual_inf = -1.0
            self._qps.append(qp)
            self._warm.append(False)

    def reset(self) -> None:
        """Forget the warm starts: the next tick solves every level cold."""
        self._warm = [False] * len(self._warm)

    def solve(
        self, terms: Sequence[Term], dynamics: Dynamics, rows: AugmentedJacobians | None = None
    ) -> Solution:
        """The hierarchy's τ within the box; ``rows``: the tick's augmented Jacobians."""
        n = dynamics.M.shape[0]
        bounds = dynamics.acceleration_bounds
        n_in = 0 if bounds is None else n
        if self.n is None or (n == self.n and n_in != self._n_in):
            self._allocate(n, n_in)  # (once: a controller either has joint limits or not)
        if n != self.n or len(terms) != len(self.dims):
            raise SolverError(
                f"expected {len(self.dims)} terms for n = {self.n}, got {len(terms)} for n = {n}"
            )
        H = 0.5 * (dynamics.M_inv + dynamics.M_inv.T)  # (n, n) [1/(kg m²)]
        if not all(np.all(np.isfinite(a)) for a in (H, dynamics.M_chol, dynamics.h)):
            return _invalid_dynamics(n, len(self.dims))
        if rows is None:
            rows = AugmentedJacobians([term.J for term in terms], dynamics.M_chol, self.rank_tol)
        limits = self.limits
        lo = hi = None
        if limits is not None:  # box on τ, (n,) [N m]
            lo, hi = limits.lower - dynamics.h, limits.upper - dynamics.h
        tau = np.zeros(n)
        results: list[_LevelResult] = []
        dropped: list[int] = []
        tol_above = 0.0  # the largest QP tolerance of the levels above [N m]
        failed = False
        for i, (term, qp) in enumerate(zip(terms, self._qps, strict=True)):
            box = (
                None
                if lo is None or hi is None
                else _level_box(lo, hi, tau, PIN_FACTOR * tol_above)
            )
            problem = None
            if failed:
                result = _LevelResult(None, LevelStatus.SKIPPED)
            else:
                joint_rows = None if bounds is None else _joint_rows(bounds, H, tau, i)
                basis = rows.basis(i)
                problem = level_problem(
                    term, basis, H, dynamics.M_chol, qp.model.n_eq, box, joint_rows,
                    self.task_weight,
                )  # fmt: skip
                result = self._solve(i, problem, lo, hi)
            if problem is not None:
                tol_above = max(tol_above, self.eps_abs * problem.scale)
            if result.delta is None:  # the fallback: keeps the levels above, meets the box
                failed = True
                result.delta = np.zeros(n) if box is None else np.clip(0.0, *box)
            if problem is not None and self.recorder is not None:
                self.recorder(i, problem, result.delta)
            results.append(result)
            dropped.append(problem.dropped if problem is not None else 0)
            tau += result.delta
        return _solution(tau, results, dropped)

    def _solve(self, i: int, problem: LevelProblem | None, lo, hi) -> _LevelResult:
        """Level i's δ: the closed form where it meets the box, else ProxSuite's."""
        if problem is None:
            note = f"level {i + 1} not solved: non-finite J, F or acceleration"
            return _LevelResult(None, LevelStatus.INVALID_INPUT, note=note)
        if problem.free_is_feasible():
            # the unlimited optimum N_i g_i meets the box: it is the QP's exact solution (the
            # box only removes points), so ProxSuite is not needed this tick; its next solve
            # starts cold (its previous result is stale)
            self._warm[i] = False
            return _LevelResult(problem.free, LevelStatus.SOLVED)
        result = self._solve_level(i, problem, self.eps_abs * problem.scale)
        if result.delta is None and i == 0 and problem.l is not None and problem.u is not None:
            # the torque box and the joint rows may be incompatible: the box holds, the joint
            # rows widen to the acceleration of the box point nearest 0 (module docstring)
            near = np.zeros_like(problem.g)
            if problem.lb is not None and problem.ub is not None:
                near = np.clip(near, problem.lb, problem.ub)
            a = problem.H @ near
            widened = problem.with_rows(np.minimum(problem.l, a), np.maximum(problem.u, a))
            retry = self._solve_level(i, widened, self.eps_abs * problem.scale)
            if retry.delta is not None:
                excess = max(float(np.max(problem.l - a)), float(np.max(a - problem.u)), 0.0)
                retry.iterations += result.iterations
                retry.note = (
                    f"level 1: the torque limits and the joint limits are incompatible: the "
                    f"joint-acceleration bounds widened by up to {excess:.3g} rad/s²"
                )
                retry.status = LevelStatus.SATURATED
                return retry
        if result.delta is not None:
            change = result.delta - problem.free
            if np.abs(change).max() > SATURATION_TOL * max(np.abs(problem.free).max(), 1.0):
                result.status, result.note = (
                    LevelStatus.SATURATED,
                    _saturation_note(i, change, lo, hi),
                )
        return result

    def _solve_level(self, i: int, problem: LevelProblem, eps: float) -> _LevelResult:
        """Solve level i's QP with ProxSuite: warm-started from the previous tick's result for
        WARM_MAX_ITER outer iterations (where that result converged), then cold after
        ``cleanup`` (without it a failed warm attempt fails the cold solve as well).
        WARM_START_WITH_PREVIOUS_RESULT needs a few Newton steps where the problem moves
        little between ticks, but can stall where it jumps; box duals cannot be passed as a
        warm start (ProxSuite takes n_in = 0 of them)."""
        qp, H, lb, ub = self._qps[i], problem.H, problem.lb, problem.ub
        C = None if problem.l is None else H  # the joint rows: the acceleration δ adds
        P, c = problem.objective
        args: tuple = (P, c, problem.A, np.zeros(problem.A.shape[0]))
        args += (C, problem.l, problem.u)
        args += (lb, ub) if lb is not None else ()
        qp.settings.eps_abs = eps
        its, status = 0, ""
        for warm in (True, False) if self._warm[i] else (False,):
            if warm:
                # the preconditioner of the previous tick is kept: the matrices change little
                # from one tick to the next (bench/README.md)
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
                delta = x.copy() if lb is None else np.clip(x, lb, ub)
                residuals = float(info.pri_res), float(info.dua_res)
                return _LevelResult(delta, LevelStatus.SOLVED, its, *residuals)
        note = f"level {i + 1} not solved: ProxSuite {status} after {its} it"
        residuals = float(info.pri_res), float(info.dua_res)
        return _LevelResult(None, LevelStatus.NOT_CONVERGED, its, *residuals, note=note)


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
    message = "level 1 not solved: non-finite dynamics (M⁻¹, its factor or ĥ)"
    zeros = [0] * levels
    return Solution(
        np.zeros(n), [np.zeros(n) for _ in range(levels)], status, zeros,
        [0.0] * levels, [0.0] * levels, zeros, message,
    )  # fmt: skip


def _joint_rows(
    bounds: AccelerationBounds, H: np.ndarray, tau: np.ndarray, i: int
) -> tuple[np.ndarray, np.ndarray]:
    """Level i's bounds (l, u) on H δ [rad/s²]: the joint-acceleration box less what the levels
    above and the drift already accelerate; below level 1 widened to contain 0 (δ = 0, which
    the levels above leave feasible, up to their tolerance)."""
    commanded = bounds.drift + H @ tau  # (n,) q̈ of τ_{i−1} [rad/s²]
    l, u = bounds.lower - commanded, bounds.upper - commanded
    if i > 0:
        l, u = np.minimum(l, 0.0), np.maximum(u, 0.0)
    return l, u


def _level_box(
    lo: np.ndarray, hi: np.ndarray, tau: np.ndarray, pin: float
) -> tuple[np.ndarray, np.ndarray]:
    """A level's box on δ [N m], ``lo − τ_{i−1} ≤ δ ≤ hi − τ_{i−1}``, with bounds within ``pin``
    of zero (or beyond it by rounding) set to zero; ``pin`` = 0 at level 1."""
    lb, ub = lo - tau, hi - tau  # (n,)
    if pin > 0.0:
        lb, ub = np.where(np.abs(lb) < pin, 0.0, lb), np.where(np.abs(ub) < pin, 0.0, ub)
    return lb, ub


def _torque_scale(g: np.ndarray, lb: np.ndarray | None, ub: np.ndarray | None) -> float:
    """A level's torque scale [N m]: its own torque g, or how far its box is from δ = 0."""
    box = 0.0 if lb is None or ub is None else float(np.abs(np.clip(0.0, lb, ub)).max())
    return max(1.0, float(np.abs(g).max()), box)


def _saturation_note(i: int, change: np.ndarray, lo, hi) -> str:
    """How much the limits moved level i's torque; at level 1, also where ĥ alone is outside."""
    note = f"level {i + 1} saturated: the limits move its torque by {np.abs(change).max():.3g} N m"
    outside = np.maximum(lo, -hi)  # (n,) [N m], > 0 where ĥ alone is outside a limit
    if i == 0 and np.any(outside > 0.0):
        joints = [int(j) + 1 for j in np.flatnonzero(outside > 0.0)]
        note += f"; ĥ alone is outside the limits at joints {joints}, by {outside.max():.3g} N m"
    return note
