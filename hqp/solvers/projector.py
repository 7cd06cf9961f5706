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
from dataclasses import dataclass

import numpy as np

from hqp.core.contract import (
    Dynamics,
    LevelRecord,
    Solution,
    Term,
    TorqueLimits,
    augmented_jacobians,
)
from hqp.core.linalg import DEFAULT_RANK_TOL, AugmentedJacobians, feedforward_force


@dataclass(frozen=True)
class ProjectorOptions:
    """The projector's options (the YAML's ``controller.rank_tolerance``)."""

    rank_tol: float = DEFAULT_RANK_TOL  # relative singular-value threshold of the inverse


class ProjectorSolver:
    """Null-space projector hierarchy for any number of levels.

    Args:
        dims: the dimension m_i of each level, highest priority first.
        rank_tol: relative singular-value threshold of the truncated inverse.
    """

    name = "projector"
    short_name = "projector"
    holds_inequalities = False  # it cannot: Dynamics.acceleration_bounds is not read
    #: every level's J enters the rows below it, an inequality task's as its equality form
    equality_rows_only = False

    def __init__(self, dims: Sequence[int], rank_tol: float = DEFAULT_RANK_TOL) -> None:
        self.dims = list(dims)
        self.rank_tol = rank_tol

    @classmethod
    def from_config(cls, dims: Sequence[int], options: ProjectorOptions) -> ProjectorSolver:
        return cls(dims, rank_tol=options.rank_tol)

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
        (``augmented_jacobians``), computed here if None; ``limits`` is not read (the projector
        cannot respect limits: the controller clips τ_c)."""
        M_chol, M_inv = dynamics.M_chol, dynamics.M_inv
        if rows is None:
            rows = augmented_jacobians(self, terms, M_chol)
        tau = np.zeros(M_inv.shape[0])
        levels = []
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
            levels.append(LevelRecord(g, rank_dropped=basis.dropped if basis is not None else 0))
            tau += g
        return Solution(tau, tuple(levels))
