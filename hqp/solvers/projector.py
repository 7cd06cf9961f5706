"""The paper's solver: dynamically consistent null-space projectors, eqs. (3)–(5).

    τ = J₁ᵀF₁ + Σ_{i≥2} N_i J_iᵀF_i,    N_i = I − J_Aᵀ Λ_A J_A M⁻¹,
    J_A = [J₁; …; J_{i−1}],              Λ_A = (J_A M⁻¹ J_Aᵀ)⁻¹

with Λ_A the truncated inverse of ``hqp.core.linalg`` (rank-deficient levels are well defined).
N_i is never formed: ``N_i g = g − Bᵀ diag(σ⁻²) B M⁻¹ g`` with B the independent rows of J_A.
A level that carries a feed-forward acceleration gets ``F_i + Λ_{i|N} a_i``
(``hqp.core.linalg.feedforward_force``) in place of F_i.

The projector knows no torque limits: the controller clips τ_c to the actuators' range, which
keeps the command feasible but no longer respects the hierarchy (see ``hqp.solvers.cascade``).

Each level's row basis comes from the tick's ``AugmentedJacobians`` (computed once, shared
with the feed-forward term and the external-torque compensation).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from hqp.core.contract import Dynamics, LevelStatus, Solution, Term, TorqueLimits
from hqp.core.linalg import DEFAULT_RANK_TOL, AugmentedJacobians, feedforward_force


class ProjectorSolver:
    """Null-space projector hierarchy for any number of levels.

    Args:
        dims: the dimension m_i of each level, highest priority first.
        limits: unused (the projector cannot respect limits); accepted for a common signature.
        rank_tol: relative singular-value threshold of the truncated inverse.
    """

    name = "projector"
    short_name = "projector"
    holds_inequalities = False  # it cannot: Dynamics.acceleration_bounds is not read

    def __init__(
        self,
        dims: Sequence[int],
        limits: TorqueLimits | None = None,
        rank_tol: float = DEFAULT_RANK_TOL,
    ) -> None:
        self.dims = list(dims)
        self.rank_tol = rank_tol

    @classmethod
    def from_config(cls, dims: Sequence[int], limits: TorqueLimits, config: Any) -> ProjectorSolver:
        return cls(dims, limits, rank_tol=config.rank_tolerance)

    def reset(self) -> None:
        """Nothing to forget: the projector keeps no state between ticks."""

    def augmented_jacobians(self, terms: Sequence[Term], M_chol: np.ndarray) -> AugmentedJacobians:
        """Every level's J, an inequality task's as its equality approximation."""
        return AugmentedJacobians([term.J for term in terms], M_chol, self.rank_tol)

    def solve(
        self, terms: Sequence[Term], dynamics: Dynamics, rows: AugmentedJacobians | None = None
    ) -> Solution:
        """τ of eqs. (3)–(5); ``rows``: the tick's augmented Jacobians, if the caller has them."""
        M_chol, M_inv = dynamics.M_chol, dynamics.M_inv
        if rows is None:
            rows = self.augmented_jacobians(terms, M_chol)
        tau = np.zeros(M_inv.shape[0])
        levels, dropped = [], []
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
            levels.append(g)
            dropped.append(basis.dropped if basis is not None else 0)
            tau += g
        k = len(levels)
        return Solution(
            tau, levels, [LevelStatus.SOLVED] * k, [0] * k, [0.0] * k, [0.0] * k, dropped
        )
