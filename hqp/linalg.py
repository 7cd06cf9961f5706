"""Linear algebra shared by the solvers: the independent rows of an augmented Jacobian.

Both solvers need the constraint "do not accelerate any higher task", ``J_A M⁻¹ δ = 0``.
When the rows of ``J_A`` are (nearly) dependent — the RCM row in the span of the tool-tip rows
at the paper's start, an arm singularity, the scalar RCM task at D = 0 — the inertia-weighted
Gram matrix ``Ω = J_A M⁻¹ J_Aᵀ`` is singular or badly conditioned (cond ~1e11 at the paper's
start) and ``Λ_A = Ω⁻¹`` does not exist.

The regularised inverse used here is a *truncated* one, computed on the inertia-whitened
Jacobian ``J̃ = J_A L⁻ᵀ`` (``M = L Lᵀ``, Cholesky), whose singular values are the square roots
of Ω's eigenvalues (so the conditioning seen by the SVD is √cond(Ω)):

    J̃ = U S Vᵀ,    keep σ_k > rank_tol · σ_1,    B = U_kᵀ J_A   (k × n)

``B`` spans the same row space as ``J_A`` minus its numerically dependent directions, and
``B M⁻¹ Bᵀ = S_k²`` is diagonal and well conditioned. Truncation (rather than damping) keeps the
projector idempotent and ``B M⁻¹ N = 0`` exact: a lower level still cannot accelerate any
direction that is kept, and the directions that are dropped carry no independent task.

Both solvers build their constraint from the same ``B``, so they agree by construction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Default relative threshold on the singular values of the whitened augmented Jacobian.
#: A ratio of 1e-6 on singular values is 1e-12 on Ω's eigenvalues.
DEFAULT_RANK_TOL = 1e-6


@dataclass(frozen=True)
class RowBasis:
    """Independent rows of an augmented Jacobian, orthogonal in the M⁻¹ metric.

    Attributes:
        B: (k, n) rows with ``B M⁻¹ Bᵀ = diag(sigma²)``.
        sigma: (k,) the kept singular values of ``J_A L⁻ᵀ``, descending.
        dropped: how many rows of ``J_A`` were found dependent.
    """

    B: np.ndarray
    sigma: np.ndarray
    dropped: int

    @property
    def rank(self) -> int:
        return self.B.shape[0]


def whiten(J: np.ndarray, M_chol: np.ndarray) -> np.ndarray:
    """Return ``J L⁻ᵀ`` for ``M = L Lᵀ`` (L lower triangular), so that ``J̃ J̃ᵀ = J M⁻¹ Jᵀ``."""
    # J L⁻ᵀ = (L⁻¹ Jᵀ)ᵀ; a triangular solve would be cheaper but numpy has none, and n is 7.
    return np.linalg.solve(M_chol, J.T).T


def row_basis(J_A: np.ndarray, M_chol: np.ndarray, rank_tol: float = DEFAULT_RANK_TOL) -> RowBasis:
    """Independent rows of ``J_A`` (m × n) in the metric of ``M⁻¹``; see the module docstring."""
    if J_A.shape[0] == 0:
        return RowBasis(np.zeros((0, J_A.shape[1])), np.zeros(0), 0)
    U, s, _ = np.linalg.svd(whiten(J_A, M_chol), full_matrices=False)
    if s.size == 0 or s[0] <= 0.0 or not np.isfinite(s[0]):
        return RowBasis(np.zeros((0, J_A.shape[1])), np.zeros(0), J_A.shape[0])
    k = int(np.count_nonzero(s > rank_tol * s[0]))
    B = U[:, :k].T @ J_A
    return RowBasis(B, s[:k], J_A.shape[0] - k)


def nullspace_projector(
    J_A: np.ndarray, M: np.ndarray, rank_tol: float = DEFAULT_RANK_TOL
) -> np.ndarray:
    """Dynamically consistent null-space projector of eq. (4), ``N = I − J_Aᵀ Λ_A J_A M⁻¹``.

    ``Λ_A = (J_A M⁻¹ J_Aᵀ)⁻¹`` is replaced by the truncated inverse of the module docstring,
    so N is defined for rank-deficient ``J_A`` too. N maps joint torques to torques that
    produce no acceleration of the tasks in ``J_A``: ``J_A M⁻¹ N = 0``.
    """
    n = M.shape[0]
    L = np.linalg.cholesky(M)
    basis = row_basis(J_A, L, rank_tol)
    if basis.rank == 0:
        return np.eye(n)
    M_inv_Bt = np.linalg.solve(M, basis.B.T)  # (n, k)
    return np.eye(n) - basis.B.T @ ((M_inv_Bt / basis.sigma**2).T)
