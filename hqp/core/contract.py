"""The solver contract: what every solver reads and returns.

A solver knows nothing of robots, tasks or MuJoCo. Per tick it receives the stack's terms
(``Term``: a Jacobian, a force and an optional feed-forward acceleration, highest priority
first), the controller model's ``Dynamics`` and, from the controller, the tick's
``AugmentedJacobians`` (each level's row basis, computed once per tick and shared with the
external-torque compensation). It returns a ``Solution``: the task torque τ of eq. (3) and a
``LevelStatus`` per level. The controller adds the compensation ĥ and sends τ_c = τ + ĥ.

A new solver is one module with a class that has ``name``, ``short_name``,
``from_config(dims, limits, controller_config)`` and ``solve(terms, dynamics, rows=None)``,
plus one line in ``hqp.solvers.registry.SOLVERS``.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass, field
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
            solver with ``holds_inequalities`` reads it (the projector cannot: it gets a
            joint-limit avoidance task in the stack instead).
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


@dataclass
class Solution:
    """A solver's answer for one tick.

    Attributes:
        tau: (n,) task torque τ of eq. (3) [N m] (compensation not included).
        levels: per level, the torque δ_i it adds (τ = Σ δ_i) [N m].
        status: per level, a ``LevelStatus``.
        iterations: per level, the QP's iterations: active-set steps and Newton steps (0 for
            a closed-form level).
        primal_residuals: per level, the QP's primal residual [N m] (0 for a closed form).
        dual_residuals: per level, the QP's dual residual [rad/s²] (0 for a closed form).
        rank_dropped: per level, how many rows of the augmented Jacobian above it were
            dependent and dropped (``hqp.core.linalg.row_basis``).
        message: for people: what saturated or failed, where ("" when all levels solved).
    """

    tau: np.ndarray
    levels: list[np.ndarray] = field(default_factory=list)
    status: list[LevelStatus] = field(default_factory=list)
    iterations: list[int] = field(default_factory=list)
    primal_residuals: list[float] = field(default_factory=list)
    dual_residuals: list[float] = field(default_factory=list)
    rank_dropped: list[int] = field(default_factory=list)
    message: str = ""

    @property
    def ok(self) -> bool:
        """Every level solved (saturation of a lower level is the designed behaviour), and the
        top level realised (not saturated)."""
        return not any(s.failed or s is LevelStatus.SKIPPED for s in self.status) and (
            not self.status or self.status[0] is not LevelStatus.SATURATED
        )

    @property
    def solved(self) -> bool:
        """No level failed or was skipped: each δ_i is its level's answer, not a fallback."""
        return not any(s.failed or s is LevelStatus.SKIPPED for s in self.status)


class Solver(Protocol):
    """What the controller calls (``hqp.solvers.projector.ProjectorSolver``,
    ``hqp.solvers.cascade``)."""

    name: str
    short_name: str
    rank_tol: float
    holds_inequalities: bool

    def solve(
        self, terms: Sequence[Term], dynamics: Dynamics, rows: AugmentedJacobians | None = None
    ) -> Solution: ...

    def reset(self) -> None: ...

    def augmented_jacobians(
        self, terms: Sequence[Term], M_chol: np.ndarray
    ) -> AugmentedJacobians: ...
