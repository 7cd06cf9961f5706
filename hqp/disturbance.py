"""Keeping a collision's torque out of the higher levels.

The projectors make lower levels invisible to higher ones, but an external torque τ_ext (a
person leaning on the elbow) accelerates every task. A torque-controlled arm measures its joint
torques, so τ_ext can be estimated (KUKA's iiwa and DLR's LWR do it with a momentum observer,
whose estimate is τ_ext low-passed at the observer gain K_O: τ̂' = K_O (τ_ext − τ̂)). Adding

    τ_comp = −J_Aᵀ Λ_A J_A M⁻¹ τ̂_ext,    J_A = [J_1; …; J_k]   (the top k levels)

cancels the acceleration τ̂_ext gives those levels, J_A M⁻¹ (τ̂_ext + τ_comp) = 0, while the
part of τ_ext in their null space, (I − J_Aᵀ Λ_A J_A M⁻¹) τ_ext = N_{k+1} τ_ext, still acts on
the lower levels: the joint compliance yields to the collision and the tool does not.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .linalg import DEFAULT_RANK_TOL, row_basis
from .solver import Dynamics, Term


class ExternalTorqueCompensation:
    """Observer and compensation torque for the top ``levels`` levels.

    Args:
        levels: how many levels (from the top) the external torque is kept out of.
        observer_gain: K_O [1/s], the bandwidth of the external-torque estimate.
        period: the control period [s].
    """

    def __init__(
        self, levels: int, observer_gain: float, period: float, rank_tol: float = DEFAULT_RANK_TOL
    ) -> None:
        self.levels = levels
        self.alpha = 1.0 - math.exp(-observer_gain * period)  # exact discretisation
        self.rank_tol = rank_tol
        self.estimate: np.ndarray | None = None

    def reset(self) -> None:
        self.estimate = None

    def observe(self, tau_ext: np.ndarray) -> np.ndarray:
        """Feed the measured external torque [N m]; returns the estimate τ̂_ext."""
        if self.estimate is None:
            self.estimate = np.zeros_like(tau_ext)
        self.estimate += self.alpha * (tau_ext - self.estimate)
        return self.estimate

    def torque(self, terms: Sequence[Term], dynamics: Dynamics) -> np.ndarray:
        """τ_comp [N m] for the current estimate."""
        if self.estimate is None:
            return np.zeros(dynamics.M.shape[0])
        J_A = np.vstack([term.J for term in terms[: self.levels]])
        basis = row_basis(J_A, dynamics.M_chol, self.rank_tol)
        if basis.rank == 0:
            return np.zeros_like(self.estimate)
        y = basis.B @ (dynamics.M_inv @ self.estimate)
        return -basis.B.T @ (y / basis.sigma**2)
