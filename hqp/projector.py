"""The paper's solver: dynamically consistent null-space projectors, eqs. (3)–(5).

    τ = J₁ᵀF₁ + Σ_{i≥2} N_i J_iᵀF_i,    N_i = I − J_Aᵀ Λ_A J_A M⁻¹,
    J_A = [J₁; …; J_{i−1}],              Λ_A = (J_A M⁻¹ J_Aᵀ)⁻¹

with Λ_A the truncated inverse of ``hqp.linalg`` (rank-deficient levels are well defined).
N_i is never formed: ``N_i g = g − Bᵀ diag(σ⁻²) B M⁻¹ g`` with B the independent rows of J_A.
A level that carries a feed-forward acceleration gets ``F_i + Λ_{i|N}(a_i − J_i M⁻¹ τ_{<i})``
(``hqp.linalg.feedforward_force``) in place of F_i.

The projector knows no torque limits: the controller clips τ_c to the actuators' range, which
keeps the command feasible but no longer respects the hierarchy (see ``hqp.cascade``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .linalg import DEFAULT_RANK_TOL, feedforward_force, row_basis
from .solver import Dynamics, Solution, Term, TorqueLimits


class ProjectorSolver:
    """Null-space projector hierarchy for any number of levels.

    Args:
        dims: the dimension m_i of each level, highest priority first.
        limits: unused (the projector cannot respect limits); accepted for a common signature.
        rank_tol: relative singular-value threshold of the truncated inverse.
    """

    name = "projector"

    def __init__(
        self,
        dims: Sequence[int],
        limits: TorqueLimits | None = None,
        rank_tol: float = DEFAULT_RANK_TOL,
    ) -> None:
        self.dims = list(dims)
        self.rank_tol = rank_tol

    def solve(self, terms: Sequence[Term], dynamics: Dynamics) -> Solution:
        n = dynamics.M.shape[0]
        tau = np.zeros(n)
        levels, dropped = [], []
        rows: list[np.ndarray] = []
        for term in terms:
            above = np.vstack(rows) if rows else None
            F = feedforward_force(term, above, dynamics.M_chol, dynamics.M_inv, tau, self.rank_tol)
            g = term.J.T @ F
            k_dropped = 0
            if rows:
                basis = row_basis(above, dynamics.M_chol, self.rank_tol)
                k_dropped = basis.dropped
                if basis.rank:
                    y = basis.B @ (dynamics.M_inv @ g)
                    g = g - basis.B.T @ (y / basis.sigma**2)
            levels.append(g)
            dropped.append(k_dropped)
            tau += g
            rows.append(term.J)
        return Solution(tau, levels, True, "", [0] * len(levels), dropped)
