"""The paper's solver: dynamically consistent null-space projectors, eqs. (3)–(5).

    τ = J₁ᵀF₁ + Σ_{i≥2} N_i J_iᵀF_i,    N_i = I − J_Aᵀ Λ_A J_A M⁻¹,
    J_A = [J₁; …; J_{i−1}],              Λ_A = (J_A M⁻¹ J_Aᵀ)⁻¹

with Λ_A the truncated inverse of ``hqp.core.linalg`` (rank-deficient levels are well defined).
N_i is never formed: ``N_i g = g − Bᵀ diag(σ⁻²) B M⁻¹ g`` with B the independent rows of J_A.
A level that carries a feed-forward acceleration gets ``F_i + Λ_{i|N} a_i``
(``hqp.core.linalg.feedforward_force``) in place of F_i.

The projector knows no torque limits: the controller clips τ_c to the actuators' range, which
keeps the command feasible but no longer respects the hierarchy (see ``hqp.solvers.cascade``).

The joint limits it keeps where asked to (``controller.joint_limits.projector: saturation``),
by saturation in the null space, the SNS of Flacco, De Luca and Khatib ("Control of redundant
robots under hard joint constraints: saturation in the null space", IEEE T-RO 31(3), 2015), here
at the torque level: where the hierarchy's q̈ = M⁻¹ τ + drift leaves the box of
``Dynamics.acceleration_bounds`` (``hqp.solvers.joint_limits``), those joints become a level
above all, S q̈ = clip(q̈)_S (S: their rows of the identity), and the hierarchy is solved again
in its null space; until no other joint leaves its box (at most n passes). That level's torque
counts as the first level's, as the cascade's bounds do (they bind each level's QP); a level
whose torque the saturation moved is ``SATURATED``, by the cascade's test.

Each level's row basis comes from the tick's ``AugmentedJacobians`` (computed once, shared
with the feed-forward term and the external-torque compensation).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hqp.core.contract import (
    AccelerationBounds,
    Dynamics,
    LevelRecord,
    LevelStatus,
    Solution,
    Term,
    TorqueLimits,
    augmented_jacobians,
)
from hqp.core.linalg import DEFAULT_RANK_TOL, AugmentedJacobians, feedforward_force
from hqp.solvers.notes import SATURATION_TOL, saturation_note

#: [rad/s²] a joint's q̈ beyond its box by more than this is saturated (round-off is not)
BOX_TOL = 1e-8


@dataclass(frozen=True)
class ProjectorOptions:
    """The projector's options (the YAML's ``controller.rank_tolerance``)."""

    rank_tol: float = DEFAULT_RANK_TOL  # relative singular-value threshold of the inverse
    saturation: bool = False  # keep Dynamics.acceleration_bounds by saturation (module docstring)

    @property
    def keeps_joint_limits(self) -> bool:
        return self.saturation


class ProjectorSolver:
    """Null-space projector hierarchy for any number of levels.

    Args:
        dims: the dimension m_i of each level, highest priority first.
        rank_tol: relative singular-value threshold of the truncated inverse.
        saturation: keep ``Dynamics.acceleration_bounds`` by saturation (module docstring).
    """

    name = "projector"
    short_name = "projector"
    holds_inequalities = False  # an inequality task runs as its equality form
    keeps_joint_limits = False  # (an instance with ``saturation`` does)
    #: every level's J enters the rows below it, an inequality task's as its equality form
    equality_rows_only = False

    def __init__(
        self, dims: Sequence[int], rank_tol: float = DEFAULT_RANK_TOL, saturation: bool = False
    ) -> None:
        self.dims = list(dims)
        self.rank_tol = rank_tol
        #: reads Dynamics.acceleration_bounds and keeps them by saturation (module docstring)
        self.keeps_joint_limits = saturation

    @classmethod
    def from_config(cls, dims: Sequence[int], options: ProjectorOptions) -> ProjectorSolver:
        return cls(dims, rank_tol=options.rank_tol, saturation=options.saturation)

    def reset(self) -> None:
        """Nothing to forget: the projector keeps no state between ticks."""

    def solve(
        self,
        terms: Sequence[Term],
        dynamics: Dynamics,
        rows: AugmentedJacobians | None = None,
        limits: TorqueLimits | None = None,
    ) -> Solution:
        """τ of eqs. (3)–(5); ``rows``: the tick's augmented Jacobians
        (``augmented_jacobians``), computed here if None; ``limits`` only for the notes (the
        projector cannot respect them: the controller clips τ_c). With ``keeps_joint_limits``,
        the joint limits of ``dynamics.acceleration_bounds`` by saturation (module docstring)."""
        if rows is None:
            rows = augmented_jacobians(self, terms, dynamics.M_chol)
        deltas = project(terms, rows, dynamics.M_chol, dynamics.M_inv)
        free = [delta for delta, _ in deltas]
        bounds = dynamics.acceleration_bounds
        saturated = False
        if self.keeps_joint_limits and bounds is not None:
            deltas, saturated = saturate(terms, deltas, bounds, dynamics, self.rank_tol)
        box: tuple = (None, None)
        if saturated and limits is not None:
            box = (limits.lower - dynamics.h, limits.upper - dynamics.h)
        return _solution(deltas, free, saturated, box)


def project(
    terms: Sequence[Term], rows: AugmentedJacobians, M_chol: np.ndarray, M_inv: np.ndarray
) -> list[tuple[np.ndarray, int]]:
    """Each level's projected torque N_i J_iᵀ F_i, and the rows dropped above it."""
    out = []
    for i, term in enumerate(terms):
        basis = rows.basis(i)
        F = term.F
        if term.acceleration is not None:
            F = feedforward_force(term.J, F, term.acceleration, M_chol, basis)
        g = term.J.T @ F
        if basis is not None and basis.rank:
            B = basis.B
            y = B @ (M_inv @ g)
            g = g - B.T @ (y / basis.sigma**2)
        out.append((g, basis.dropped if basis is not None else 0))
    return out


@dataclass(frozen=True)
class _Saturation:
    """The level of saturated joints, S q̈ = a: its force Λ_S a exactly, Λ_S = (S M⁻¹ Sᵀ)⁻¹ (a
    principal block of M⁻¹, positive definite; the feed-forward's damped inverse would miss a
    where the block is ill-conditioned)."""

    J: np.ndarray
    F: np.ndarray
    acceleration: None = None
    bound: None = None


def saturate(
    terms: Sequence[Term],
    deltas: list[tuple[np.ndarray, int]],
    bounds: AccelerationBounds,
    dynamics: Dynamics,
    rank_tol: float,
) -> tuple[list[tuple[np.ndarray, int]], bool]:
    """The levels' torques with every joint whose q̈ leaves its box saturated at it, as a level
    above all (module docstring), its torque counted in the first level's; and whether any
    joint left its box."""
    n = dynamics.M_inv.shape[0]
    saturated = np.zeros(n, dtype=bool)
    target = np.zeros(n)  # [rad/s²] the saturated joints' q̈
    for _ in range(n):
        tau = sum(delta for delta, _ in deltas)
        qdd = dynamics.M_inv @ tau + bounds.drift
        out = ~saturated & ((qdd > bounds.upper + BOX_TOL) | (qdd < bounds.lower - BOX_TOL))
        if not out.any():
            break
        target[out] = np.clip(qdd[out], bounds.lower[out], bounds.upper[out])
        saturated |= out
        S = np.eye(n)[saturated]
        a = (target - bounds.drift)[saturated]
        level = _Saturation(S, np.linalg.solve(dynamics.M_inv[np.ix_(saturated, saturated)], a))
        stack = [level, *terms]
        rows = AugmentedJacobians([t.J for t in stack], dynamics.M_chol, rank_tol)
        top, *deltas = project(stack, rows, dynamics.M_chol, dynamics.M_inv)
        deltas[0] = (deltas[0][0] + top[0], deltas[0][1])
    return deltas, bool(saturated.any())


def _solution(
    deltas: list[tuple[np.ndarray, int]],
    free: list[np.ndarray],
    saturated: bool,
    box: tuple[np.ndarray, np.ndarray] | tuple[None, None],
) -> Solution:
    """The Solution: a level is SATURATED where the saturation moved its torque (the cascade's
    test and note, ``hqp.solvers.notes``; ``box``: the box on τ, for the first level's note)."""
    tau = np.zeros(free[0].shape[0]) if free else np.zeros(0)
    levels, notes = [], []
    for i, ((delta, dropped), unlimited) in enumerate(zip(deltas, free, strict=True)):
        tau = tau + delta
        status = LevelStatus.SOLVED
        if saturated:  # (else nothing moved: the plain projector's levels)
            change = float(np.abs(delta - unlimited).max())
            if change > SATURATION_TOL * max(float(np.abs(unlimited).max()), 1.0):
                status = LevelStatus.SATURATED
                notes.append(saturation_note(i, change, *box))
        levels.append(LevelRecord(delta, status, rank_dropped=dropped))
    return Solution(tau, tuple(levels), "; ".join(notes))
