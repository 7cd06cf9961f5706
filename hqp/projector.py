"""The paper's solver: dynamically consistent null-space projectors, eqs. (3)–(5).

    τ = J₁ᵀF₁ + Σ_{i≥2} N_i J_iᵀF_i,    N_i = I − J_Aᵀ Λ_A J_A M⁻¹,
    J_A = [J₁; …; J_{i−1}],              Λ_A = (J_A M⁻¹ J_Aᵀ)⁻¹

with Λ_A the truncated inverse of ``hqp.linalg`` (rank-deficient levels are well defined).
N_i is never formed: ``N_i g = g − Bᵀ diag(σ⁻²) B M⁻¹ g`` with B the independent rows of J_A.
A level that carries a feed-forward acceleration gets ``F_i + Λ_{i|N}(a_i − J_i M⁻¹ τ_{<i})``
(``hqp.linalg.feedforward_force``) in place of F_i.

The projector knows no torque limits: the controller clips τ_c to the actuators' range, which
keeps the command feasible but no longer respects the hierarchy (see ``hqp.cascade``).

Speed: J_A grows in one buffer allocated once (instead of ``np.vstack`` per level), each level's
row basis is computed once and shared with the feed-forward term, and the loop reads
attributes once; the arithmetic is the same, term for term.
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
        self._stack = np.zeros((sum(self.dims), 0))  # J_A = [J_1; …] of a tick, rows filled in turn

    def solve(self, terms: Sequence[Term], dynamics: Dynamics) -> Solution:
        M_chol, M_inv, rank_tol = dynamics.M_chol, dynamics.M_inv, self.rank_tol
        n = M_inv.shape[0]
        if self._stack.shape[1] != n:
            self._stack = np.zeros((sum(self.dims), n))
        stack = self._stack
        tau = np.zeros(n)
        levels, dropped = [], []
        r = 0  # rows of J_A filled: the levels above this one
        for term in terms:
            J = term.J
            above = stack[:r] if r else None
            basis = row_basis(above, M_chol, rank_tol) if r else None
            if getattr(term, "acceleration", None) is None:
                F = term.F  # what feedforward_force returns then, without the call
            else:
                F = feedforward_force(term, above, M_chol, rank_tol, basis)
            g = J.T @ F
            if basis is not None and basis.rank:
                B = basis.B
                y = B @ (M_inv @ g)
                g = g - B.T @ (y / basis.sigma**2)
            levels.append(g)
            dropped.append(basis.dropped if basis is not None else 0)
            tau += g
            m = J.shape[0]
            if r + m > stack.shape[0]:  # terms larger than ``dims`` said: grow the buffer
                stack = self._stack = np.vstack([stack[:r], np.zeros((r + m, n))])
            stack[r : r + m] = J
            r += m
        return Solution(tau, levels, True, "", [0] * len(levels), dropped)
