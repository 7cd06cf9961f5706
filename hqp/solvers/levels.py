"""The QP of one cascade level (``hqp.solvers.cascade``), built in one place for the cascade and the
benchmark.

An **equality level** (a task t_d − t driven by an impedance) adds the torque δ [N m] that
solves

    min ½ (δ − c)ᵀ P (δ − c)
    s.t. A δ = 0                 (A = B M⁻¹ / σ: do not accelerate the equality levels above)
         l ≤ C δ ≤ u             (the joint-acceleration rows, the inequality rows above)
         lb ≤ δ ≤ ub             (the torque box)

with P = M⁻¹, c = g = Jᵀ F (the ``torque`` objective) or P = (J M⁻¹)ᵀ Λ_{i|N} (J M⁻¹) + μ M⁻¹,
c = N g (``task``). Both have the projector's N g as their optimum where nothing binds.

An **inequality level** (a virtual fixture: rows J q̈ ≥ a_min) adds the least torque that meets
its rows: min ½ δᵀ M⁻¹ δ s.t. J M⁻¹ δ ≥ b and the same A, C and box (``LevelProblem.hard``);
where that has no solution (the limits do not allow it), as far as it can, with a slack
s ≥ 0 per row:

    min ½ μ δᵀ M⁻¹ δ + ½ sᵀ Λ s
    s.t. J M⁻¹ δ + s ≥ b,  the same A, C and box on δ,  s ≥ 0

b = a_min less what the drift and the levels above already accelerate along its rows. Its rows
then hold for every level below (as C rows, relaxed by the slack it could not avoid): a lower
level may move the fixture's task freely within them (Kanoun et al. 2011, "Kinematic control of
redundant manipulators: generalizing the task-priority framework to inequality tasks", IEEE
T-RO 27(4); OpenSoT's iHQP). Only the rows of equality levels enter A below.

Each lower level's rows are widened to contain δ = 0, which the levels above leave feasible up
to their tolerance: every level below the first is feasible by construction.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from hqp.core.contract import AccelerationBounds, LevelQP, Term
from hqp.core.linalg import RowBasis, feedforward_force, nullspace_task_inertia

#: an infinite bound for ProxSuite's rows and box (it takes finite numbers)
INFINITY = 1e30
#: μ of the inequality levels' slack form: the torque they spend costs this much against their
#: slack (the hard form is solved first, so it only matters where the bound cannot be met; a
#: smaller μ left ProxSuite short of convergence on such levels)
INEQUALITY_REGULARISATION = 1e-6


@dataclass(frozen=True)
class Slack:
    """An inequality level's rows J M⁻¹ δ + s ≥ b (m rows), slack s ≥ 0 costing ½ sᵀ W s."""

    K: np.ndarray  # (m, n) J M⁻¹: the task acceleration per unit of torque
    b: np.ndarray  # (m,) [task units / s²]
    W: np.ndarray  # (m, m) Λ of the rows


@dataclass(frozen=True)
class LevelProblem:
    """One level's QP (module docstring), for n joints.

    Attributes:
        H: (n, n) M⁻¹, symmetrised [1/(kg m²)].
        g: (n,) the level's own torque J_iᵀ F_i [N m] (0 for an inequality level).
        A: (n_eq, n) rows B M⁻¹ / σ (A M Aᵀ = I on them), then zero rows up to the QP's fixed
            n_eq; ``rank`` rows are independent.
        rank: the number of independent rows of A.
        free: (n,) δ where nothing binds: the projector's N_i g_i [N m] (0 for an inequality).
        dropped: rows of the augmented Jacobian above found dependent.
        lb, ub: (n,) the box on δ [N m], or None without torque limits.
        scale: the level's torque scale [N m] (``torque_scale``), which its tolerance scales.
        C, l, u: (k, n), (k,), (k,) rows l ≤ C δ ≤ u [rad/s² or task units/s²], or None.
        P, centre: the objective ½ (δ − centre)ᵀ P (δ − centre); None: P = H, centre = g.
        slack: an inequality level's rows and slack, or None.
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
    C: np.ndarray | None = None
    l: np.ndarray | None = None
    u: np.ndarray | None = None
    P: np.ndarray | None = None
    centre: np.ndarray | None = None
    slack: Slack | None = None

    @property
    def objective(self) -> tuple[np.ndarray, np.ndarray]:
        """(P, c) of the objective ½ δᵀ P δ + cᵀ δ (on δ alone)."""
        if self.P is None or self.centre is None:
            return self.H, -self.H @ self.g
        return self.P, -self.P @ self.centre

    def feasible(self, delta: np.ndarray) -> bool:
        """Whether δ meets the box and the rows C (not the equalities), and, at an inequality
        level, its own rows with no slack."""
        if self.lb is not None and self.ub is not None:
            if not np.all((delta >= self.lb) & (delta <= self.ub)):
                return False
        if self.C is not None and self.l is not None and self.u is not None:
            a = self.C @ delta
            if not np.all((a >= self.l) & (a <= self.u)):
                return False
        return self.slack is None or bool(np.all(self.slack.K @ delta >= self.slack.b))

    def free_is_feasible(self) -> bool:
        """Whether ``free`` meets every constraint: it is then the QP's exact solution."""
        return self.feasible(self.free)

    def widened_to(self, delta: np.ndarray) -> LevelProblem:
        """The problem with its rows C widened to contain C δ."""
        if self.C is None or self.l is None or self.u is None:
            return self
        a = self.C @ delta
        return dataclasses.replace(self, l=np.minimum(self.l, a), u=np.maximum(self.u, a))

    @property
    def n_var(self) -> int:
        return self.H.shape[0] + (0 if self.slack is None else self.slack.b.size)

    @property
    def n_in(self) -> int:
        return (0 if self.C is None else self.C.shape[0]) + (
            0 if self.slack is None else self.slack.b.size
        )

    def qp(self) -> LevelQP:
        """The QP over all its variables (δ, then the slack)."""
        P, c = self.objective
        C, l, u = self.C, self.l, self.u
        A, lb, ub = self.A, self.lb, self.ub
        if self.slack is not None:
            s = self.slack
            n, m = P.shape[0], s.b.size
            P = np.block([[P, np.zeros((n, m))], [np.zeros((m, n)), s.W]])
            c = np.concatenate([c, np.zeros(m)])
            A = np.hstack([A, np.zeros((A.shape[0], m))])
            rows = [np.hstack([s.K, np.eye(m)])]
            lows, highs = [s.b], [np.full(m, INFINITY)]
            if C is not None and l is not None and u is not None:
                rows.insert(0, np.hstack([C, np.zeros((C.shape[0], m))]))
                lows.insert(0, l)
                highs.insert(0, u)
            C, l, u = np.vstack(rows), np.concatenate(lows), np.concatenate(highs)
            if lb is not None and ub is not None:
                lb = np.concatenate([lb, np.zeros(m)])
                ub = np.concatenate([ub, np.full(m, INFINITY)])
        return LevelQP(P, c, A, np.zeros(A.shape[0]), C, l, u, lb, ub)

    def hard(self) -> LevelProblem:
        """An inequality level's rows as hard rows K δ ≥ b and no slack: the least torque that
        meets them, where it can (``hqp.solvers.cascade`` tries this first)."""
        if self.slack is None:
            return self
        s = self.slack
        far = np.full(s.b.size, INFINITY)
        if self.C is None or self.l is None or self.u is None:
            C, l, u = s.K, s.b, far
        else:
            C = np.vstack([self.C, s.K])
            l, u = np.concatenate([self.l, s.b]), np.concatenate([self.u, far])
        return dataclasses.replace(self, C=C, l=l, u=u, P=self.H, slack=None)

    def split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(δ clipped into the box, slack) of a QP solution x."""
        n = self.H.shape[0]
        delta = x[:n].copy()
        if self.lb is not None and self.ub is not None:
            delta = np.clip(delta, self.lb, self.ub)
        slack = x[n:] if self.slack is not None else np.zeros(0)
        return delta, np.maximum(slack, 0.0)


def _equality_rows(basis: RowBasis | None, H: np.ndarray, n_eq: int, g: np.ndarray):
    """A (n_eq, n), the unlimited optimum N g, rank and dropped rows below ``basis``."""
    A, free, dropped, rank = np.zeros((n_eq, H.shape[0])), g, 0, 0
    if basis is not None:
        rank, dropped = basis.rank, basis.dropped
        if rank:
            A[:rank] = (basis.B @ H) / basis.sigma[:, None]
            free = g - basis.B.T @ ((basis.B @ (H @ g)) / basis.sigma**2)
    return A, free, rank, dropped


def level_problem(
    term: Term,
    basis: RowBasis | None,
    H: np.ndarray,
    M_chol: np.ndarray,
    n_eq: int,
    box: tuple[np.ndarray, np.ndarray] | None,
    rows: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    task_weight: float | None = None,
) -> LevelProblem | None:
    """The equality level QP of ``term`` below the levels whose row basis is ``basis`` (None at
    the top), with the box ``box`` = (lb, ub) on δ [N m] and the rows ``rows`` = (C, l, u);
    None if J, F or the acceleration is not finite.

    ``task_weight`` μ: None for the ``torque`` objective, a number for ``task`` (module
    docstring: it misses the task's own acceleration as little as the limits allow and spends
    the level's freedom in the task's null space, at cost μ, to do so)."""
    a = term.acceleration
    # one reduction instead of one per array: a NaN or inf anywhere makes the sum non-finite
    # (the rows above were checked at their own level)
    total = term.J.sum() + term.F.sum() + (0.0 if a is None else a.sum())
    if not np.isfinite(total):
        return None
    F = term.F if a is None else feedforward_force(term.J, term.F, a, M_chol, basis)  # (m,)
    g = term.J.T @ F
    A, free, rank, dropped = _equality_rows(basis, H, n_eq, g)
    lb, ub = box if box is not None else (None, None)
    C, l, u = rows if rows is not None else (None, None, None)
    scale = torque_scale(g, lb, ub)
    problem = LevelProblem(H, g, A, rank, free, dropped, lb, ub, scale, C, l, u)
    if task_weight is None or problem.free_is_feasible():
        return problem  # (the closed form is the optimum of either objective then)
    Lambda = nullspace_task_inertia(term.J, None, M_chol, basis=basis)  # (m, m) [task inertia]
    K = term.J @ H  # (m, n): the task acceleration per unit of torque
    P = K.T @ Lambda @ K + task_weight * H
    return dataclasses.replace(problem, P=0.5 * (P + P.T), centre=free)


def inequality_problem(
    J: np.ndarray,
    b: np.ndarray,
    basis: RowBasis | None,
    H: np.ndarray,
    M_chol: np.ndarray,
    n_eq: int,
    box: tuple[np.ndarray, np.ndarray] | None,
    rows: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> LevelProblem | None:
    """The inequality level QP of rows J M⁻¹ δ ≥ b (module docstring); None if J or b is not
    finite."""
    if not np.isfinite(J.sum() + b.sum()):
        return None
    n = H.shape[0]
    zero = np.zeros(n)
    A, _, rank, dropped = _equality_rows(basis, H, n_eq, zero)
    lb, ub = box if box is not None else (None, None)
    C, l, u = rows if rows is not None else (None, None, None)
    W = nullspace_task_inertia(J, None, M_chol, basis=basis)  # (m, m): the rows' inertia
    slack = Slack(J @ H, b, 0.5 * (W + W.T))
    scale = torque_scale(zero, lb, ub)
    P = INEQUALITY_REGULARISATION * H
    return LevelProblem(
        H, zero, A, rank, zero, dropped, lb, ub, scale, C, l, u, P, zero, slack
    )  # fmt: skip


def stacked_rows(
    bounds: AccelerationBounds | None,
    inequalities: list[tuple[np.ndarray, np.ndarray]],
    H: np.ndarray,
    tau: np.ndarray,
    i: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Level i's rows (C, l, u): the joint-acceleration box less what the drift and the levels
    above accelerate, and each inequality level above as rows K δ ≥ (its requirement less
    K τ_{i−1}); below level 1 every row is widened to contain δ = 0.

    ``inequalities``: (K, required) per inequality row block above: K τ ≥ required on the whole
    torque τ."""
    blocks: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    if bounds is not None:
        commanded = bounds.drift + H @ tau  # (n,) q̈ of τ_{i−1} [rad/s²]
        blocks.append((H, bounds.lower - commanded, bounds.upper - commanded))
    for K, required in inequalities:
        blocks.append((K, required - K @ tau, np.full(required.size, INFINITY)))
    if not blocks:
        return None
    C = np.vstack([c for c, _, _ in blocks])
    l = np.concatenate([lo for _, lo, _ in blocks])
    u = np.concatenate([hi for _, _, hi in blocks])
    if i > 0:
        l, u = np.minimum(l, 0.0), np.maximum(u, 0.0)
    return C, l, u


def level_box(
    lo: np.ndarray, hi: np.ndarray, tau: np.ndarray, pin: float
) -> tuple[np.ndarray, np.ndarray]:
    """A level's box on δ [N m], ``lo − τ_{i−1} ≤ δ ≤ hi − τ_{i−1}``, with bounds within ``pin``
    of zero (or beyond it by rounding) set to zero; ``pin`` = 0 at level 1."""
    lb, ub = lo - tau, hi - tau  # (n,)
    if pin > 0.0:
        lb, ub = np.where(np.abs(lb) < pin, 0.0, lb), np.where(np.abs(ub) < pin, 0.0, ub)
    return lb, ub


def torque_scale(g: np.ndarray, lb: np.ndarray | None, ub: np.ndarray | None) -> float:
    """A level's torque scale [N m]: its own torque g, or how far its box is from δ = 0."""
    box = 0.0 if lb is None or ub is None else float(np.abs(np.clip(0.0, lb, ub)).max())
    return max(1.0, float(np.abs(g).max()), box)
