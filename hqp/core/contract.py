"""The solver contract: what every solver reads and returns.

A solver knows nothing of robots, tasks or MuJoCo. Per tick it receives the stack's terms
(``Term``: a Jacobian, a force and an optional feed-forward acceleration, highest priority
first), the controller model's ``Dynamics`` and, from the controller, the tick's
``AugmentedJacobians`` (each level's row basis, computed once per tick as the solver declares it
wants them, ``augmented_jacobians``, and shared with the external-torque compensation) and the
torque box ``TorqueLimits``, which the controller owns. It returns a ``Solution``: the task
torque τ of eq. (3) and a ``LevelRecord`` per level. The controller adds the compensation ĥ and
sends τ_c = τ + ĥ. A QP solver's levels are ``LevelQP``s.

A new solver is one module with a class that has ``name``, ``short_name``, ``rank_tol``,
``holds_inequalities``, ``equality_rows_only``, ``from_config(dims, options)`` (its own options
dataclass) and ``solve(terms, dynamics, rows, limits)``, plus one line in
``hqp.solvers.registry.SOLVERS``.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from hqp.core.errors import SolverError
from hqp.core.linalg import AugmentedJacobians


@dataclass(frozen=True)
class TaskBound:
    """An inequality task's rows on the joint acceleration: J q̈ ≥ lower (J̇q̇ already in
    ``lower``), m rows [task units / s²]."""

    J: np.ndarray  # (m, n)
    lower: np.ndarray  # (m,)


class Term(Protocol):
    """Everything a solver reads of a task's term (``tasks.TaskTerm`` has these and more)."""

    @property
    def J(self) -> np.ndarray:
        """(m, n) task Jacobian."""

    @property
    def F(self) -> np.ndarray:
        """(m,) task force (the impedance law's output)."""

    @property
    def acceleration(self) -> np.ndarray | None:
        """(m,) feed-forward task acceleration ẍ_d − J̇q̇, or None: the solvers then add
        Λ_{i|N} a to F (``hqp.core.linalg.feedforward_force``)."""

    @property
    def bound(self) -> TaskBound | None:
        """An inequality task's exact rows, for a solver that ``holds_inequalities`` (J, F and
        acceleration are then its approximation as an equality task, for the others)."""


@dataclass(frozen=True)
class AccelerationBounds:
    """A box on the joint acceleration the hierarchy commands, q̈ = M⁻¹ τ + drift [rad/s²]:
    lower ≤ q̈ ≤ upper (the joint limits over the next step, ``hqp.solvers.joint_limits``).

    Attributes:
        lower, upper: (n,) [rad/s²], lower ≤ upper.
        drift: (n,) q̈ at τ = 0 in the controller's model, M⁻¹(ĥ − Ĉq̇ − ĝ − b q̇ + τ̂_ext):
            what the compensation and the estimated external torque alone accelerate.
    """

    lower: np.ndarray
    upper: np.ndarray
    drift: np.ndarray


@dataclass(frozen=True)
class Dynamics:
    """The controller model's dynamics at this tick.

    Attributes:
        M: (n, n) joint-space inertia [kg m²].
        M_chol: (n, n) lower Cholesky factor L of M = L Lᵀ.
        M_inv: (n, n) M⁻¹.
        h: (n,) ĥ [N m], the torque the controller adds to the hierarchy's τ: Ĉ(q, q̇) q̇ + ĝ(q)
            (eq. 2, each part only when compensated), the known joint friction b q̇, and the
            external-torque compensation τ_comp (``hqp.runtime.disturbance``).
        acceleration_bounds: the joint-acceleration box every level keeps, or None. Only a
            solver that ``keeps_joint_limits`` reads it (the cascade; the projector where it
            saturates joints, else it gets a joint-limit avoidance task in the stack instead).
    """

    M: np.ndarray
    M_chol: np.ndarray
    M_inv: np.ndarray
    h: np.ndarray
    acceleration_bounds: AccelerationBounds | None = None


@dataclass(frozen=True)
class TorqueLimits:
    """Box on the commanded joint torque τ_c = τ + ĥ [N m]: lower ≤ τ_c ≤ upper."""

    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        if self.lower.shape != self.upper.shape or np.any(self.lower >= self.upper):
            raise SolverError(
                f"torque limits need lower < upper for every joint, got lower {self.lower} "
                f"and upper {self.upper} [N m]"
            )


class LevelStatus(enum.Enum):
    """How one level of the hierarchy was solved this tick."""

    SOLVED = "solved"  # the level's torque is its exact (or QP-optimal) share
    SATURATED = "saturated"  # solved, but the torque limits moved it from its unlimited value
    NOT_CONVERGED = "not converged"  # the QP did not converge: fallback δ = 0 (level 1: the box)
    INVALID_INPUT = "invalid input"  # a non-finite J, F, acceleration or dynamics: fallback
    SKIPPED = "skipped"  # below a level that failed: δ = 0, the levels above are kept

    @property
    def failed(self) -> bool:
        return self in (LevelStatus.NOT_CONVERGED, LevelStatus.INVALID_INPUT)


@dataclass(frozen=True)
class LevelQP:
    """One level's QP over N variables x (the torque δ [N m], then an inequality level's
    slack [task units / s²]), in the form of ProxSuite's dense QP and of qpsolvers' ``Problem``:

        min ½ xᵀ P x + cᵀ x   s.t.  A x = b,   l ≤ C x ≤ u,   box_lower ≤ x ≤ box_upper

    Attributes:
        P: (N, N) positive definite: M⁻¹ [1/(kg m²)], or M⁻¹ plus a task term, block-diagonal
            with the slack's task inertia at an inequality level.
        c: (N,) linear term [rad/s²] on δ (0 on the slack).
        A, b: (n_eq, N), (n_eq,) equality rows; the level's rank (``LevelProblem.rank``) first
            rows are independent, the rest zero rows with b = 0 (a fixed n_eq per level).
        C, l, u: (k, N), (k,), (k,) inequality rows, or None (no row); a bound of magnitude
            ``hqp.solvers.levels.INFINITY`` is no bound.
        box_lower, box_upper: (N,) box on x [N m on δ], or None (no box).
    """

    P: np.ndarray
    c: np.ndarray
    A: np.ndarray
    b: np.ndarray
    C: np.ndarray | None = None
    l: np.ndarray | None = None
    u: np.ndarray | None = None
    box_lower: np.ndarray | None = None
    box_upper: np.ndarray | None = None

    @property
    def n_var(self) -> int:
        """N, the number of variables."""
        return self.P.shape[0]

    @property
    def n_in(self) -> int:
        """k, the number of inequality rows (the box not counted)."""
        return 0 if self.C is None else self.C.shape[0]

    @property
    def has_box(self) -> bool:
        return self.box_lower is not None and self.box_upper is not None


@dataclass
class LevelAnswer:
    """What a ``LevelSolver`` gave for one level's QP.

    Attributes:
        x: (N,) the solution, or None (not solved).
        iterations: the solver's own count (ProxSuite's Newton steps, active-set steps, ...).
        status: the solver's word for how it ended (``solved``, ``infeasible``, ProxSuite's
            status name, ...).
        converged: solved to the solver's own tolerance (a warm start from it may follow).
        infeasible: the solver proved the rows l ≤ C x ≤ u cannot all hold.
        residuals: (primal, dual) where the solver reports them.
    """

    x: np.ndarray | None
    iterations: int = 0
    status: str = ""
    converged: bool = False
    infeasible: bool = False
    residuals: tuple[float, float] = (0.0, 0.0)


class LevelSolver(Protocol):
    """What solves one cascade level's ``LevelQP`` (``hqp.solvers.proxsuite_levels``,
    ``hqp.solvers.active_set.ActiveSetLevels``, ``hqp.solvers.qpsolvers_levels``): the cascade's
    engines (``hqp.solvers.engine``) and ``hqp bench``'s QP shoot-out call the same method. A
    solver may keep state per level across ticks (its QP objects, a warm start).

    ``solve(level, qp, rank, eps, budget, resume, feasible)``: the first ``rank`` rows of
    ``qp.A`` are independent (the rest zero rows); ``eps`` the absolute tolerance the cascade
    asks for; ``budget``: at most that many chunks of an iterative solve; ``resume``: go on
    from where the last budgeted call on that level stopped (a solver that ends in one go
    ignores ``budget`` and has nothing to resume); ``feasible``: the rows are known to have a
    point (a lower level's, widened to contain δ = 0), so that a row missed by rounding is not
    taken as a proof of infeasibility.
    """

    @property
    def name(self) -> str:
        """What the solver is called in a table (``proxsuite``, ``active_set``, a backend)."""
        ...

    def solve(
        self,
        level: int,
        qp: LevelQP,
        rank: int,
        eps: float,
        budget: int | None = None,
        resume: bool = False,
        feasible: bool = False,
    ) -> LevelAnswer: ...

    def forget(self, level: int) -> None:
        """The level was solved without this solver: its state of that level is stale."""
        ...


@dataclass(slots=True)  # (not frozen: built per level every tick, a frozen one costs 3-4x)
class LevelRecord:
    """What one level of the hierarchy did this tick.

    Attributes:
        delta: (n,) the torque δ_i the level adds (τ = Σ δ_i) [N m].
        status: how it was solved (``LevelStatus``).
        iterations: the QP's iterations: active-set steps and Newton steps (0 for a closed form).
        primal_residual: the QP's primal residual [N m] (0 for a closed form).
        dual_residual: the QP's dual residual [rad/s²] (0 for a closed form).
        rank_dropped: how many rows of the augmented Jacobian above it were dependent and
            dropped (``hqp.core.linalg.row_basis``).
    """

    delta: np.ndarray
    status: LevelStatus = LevelStatus.SOLVED
    iterations: int = 0
    primal_residual: float = 0.0
    dual_residual: float = 0.0
    rank_dropped: int = 0


@dataclass
class Solution:
    """A solver's answer for one tick.

    Attributes:
        tau: (n,) task torque τ of eq. (3) [N m] (compensation not included).
        levels: one ``LevelRecord`` per level, highest priority first.
        message: for people: what saturated or failed, where ("" when all levels solved).
    """

    tau: np.ndarray
    levels: tuple[LevelRecord, ...] = ()
    message: str = ""

    @property
    def statuses(self) -> tuple[LevelStatus, ...]:
        """Each level's ``LevelStatus``."""
        return tuple(level.status for level in self.levels)

    @property
    def iterations(self) -> tuple[int, ...]:
        """Each level's QP iterations."""
        return tuple(level.iterations for level in self.levels)

    @property
    def deltas(self) -> tuple[np.ndarray, ...]:
        """Each level's torque δ_i [N m], (n,) each."""
        return tuple(level.delta for level in self.levels)

    @property
    def ok(self) -> bool:
        """Every level solved (saturation of a lower level is the designed behaviour), and the
        top level realised (not saturated)."""
        return self.solved and (
            not self.levels or self.levels[0].status is not LevelStatus.SATURATED
        )

    @property
    def solved(self) -> bool:
        """No level failed or was skipped: each δ_i is its level's answer, not a fallback."""
        return not any(r.status.failed or r.status is LevelStatus.SKIPPED for r in self.levels)


class Solver(Protocol):
    """What the controller calls (``hqp.solvers.projector.ProjectorSolver``,
    ``hqp.solvers.cascade.CascadeQPSolver``).

    Attributes:
        rank_tol: ``row_basis``'s relative threshold for the solver's augmented Jacobians.
        holds_inequalities: the solver keeps a term's ``bound`` as inequality rows (else it
            runs each term as an equality).
        keeps_joint_limits: the solver reads ``Dynamics.acceleration_bounds`` and keeps them
            (the cascade, as bounds of every level; the projector, by saturation, where asked).
        equality_rows_only: an inequality level (a term with a ``bound``) adds no rows to the
            augmented Jacobians of the levels below (its rows bind them as inequalities);
            False: every level's J does (``augmented_jacobians``).
    """

    name: str
    short_name: str
    rank_tol: float
    holds_inequalities: bool
    keeps_joint_limits: bool
    equality_rows_only: bool

    def solve(
        self,
        terms: Sequence[Term],
        dynamics: Dynamics,
        rows: AugmentedJacobians | None = None,
        limits: TorqueLimits | None = None,
    ) -> Solution:
        """τ for ``terms`` (highest priority first); ``rows``: the tick's
        ``augmented_jacobians(solver, terms, M_chol)`` (computed by the solver if None);
        ``limits``: the box on τ_c = τ + ĥ, or None (no box)."""
        ...

    def reset(self) -> None: ...


class SolverOptions(Protocol):
    """What every solver's options have (each solver's own dataclass adds the rest)."""

    @property
    def rank_tol(self) -> float: ...

    @property
    def keeps_joint_limits(self) -> bool:
        """Whether the solver so built keeps the joint limits itself (``Solver``): its stack
        then runs without the tasks that only stand in for them."""
        ...


def augmented_jacobians(
    solver: Solver, terms: Sequence[Term], M_chol: np.ndarray
) -> AugmentedJacobians:
    """The tick's augmented Jacobians as ``solver`` wants them: every level's J, or, where it
    has ``equality_rows_only``, none of an inequality level's (a term with a ``bound``)."""
    if solver.equality_rows_only:
        n = M_chol.shape[0]
        jacobians = [term.J if term.bound is None else np.zeros((0, n)) for term in terms]
    else:
        jacobians = [term.J for term in terms]
    return AugmentedJacobians(jacobians, M_chol, solver.rank_tol)
