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

Speed: these run several times per control tick on matrices of a few rows and n = 7 columns,
where the cost is the call overhead, not the flops. ``whiten`` and ``row_basis`` call LAPACK /
BLAS through SciPy's thin wrappers (``dtrsm``, ``dgesdd``: the routine ``np.linalg.svd`` uses)
rather than ``np.linalg``'s (~1 us instead of ~4–5 us a call, same results to rounding).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import blas, lapack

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
    # BLAS trsm from the right: J̃ = J (Lᵀ)⁻¹ with no transposes; only L's lower triangle is read
    return blas.dtrsm(1.0, M_chol, J, side=1, lower=1, trans_a=1)


def row_basis(J_A: np.ndarray, M_chol: np.ndarray, rank_tol: float = DEFAULT_RANK_TOL) -> RowBasis:
    """Independent rows of ``J_A`` (m × n) in the metric of ``M⁻¹``; see the module docstring."""
    m, n = J_A.shape
    if m == 0 or n == 0:
        return RowBasis(np.zeros((0, n)), np.zeros(0), m)
    # overwrite_a: the whitened copy is ours, LAPACK may work in it
    U, s, _, info = lapack.dgesdd(whiten(J_A, M_chol), compute_uv=1, full_matrices=0, overwrite_a=1)
    if info:  # as np.linalg.svd: non-finite input (info < 0) or no convergence (info > 0)
        raise np.linalg.LinAlgError("SVD did not converge")
    values = s.tolist()  # a few numbers: Python compares them faster than numpy calls would
    if not (values[0] > 0.0 and math.isfinite(values[0])):
        return RowBasis(np.zeros((0, n)), np.zeros(0), m)
    threshold = rank_tol * values[0]
    if values[-1] > threshold:  # full rank (s is descending), the common case: no slicing
        return RowBasis(U.T @ J_A, s, m - len(values))
    k = sum(1 for x in values if x > threshold)
    return RowBasis(U[:, :k].T @ J_A, s[:k], m - k)


def nullspace_task_inertia(
    J: np.ndarray,
    J_above: np.ndarray | None,
    M_chol: np.ndarray,
    damping: float = 1e-5,
    rank_tol: float = DEFAULT_RANK_TOL,
    basis: RowBasis | None = None,
) -> np.ndarray:
    """Task-space inertia of a level in the null space of the levels above it,
    ``Λ_{i|N} = (J_i M⁻¹ N_i J_iᵀ)⁻¹`` (m × m), with a damped inverse.

    With the whitened rows J̃ = J L⁻ᵀ and W an orthonormal basis of the whitened rows above,
    ``J_i M⁻¹ N_i J_iᵀ = P̃ P̃ᵀ`` with ``P̃ = J̃_i (I − Wᵀ W)``. Its eigenvalues w become
    ``w / (w² + μ²)``, μ = ``damping`` · λ_max(J̃_i J̃_iᵀ): directions the levels above block
    entirely (the tip's lateral motion with the tool tip at the trocar) get a bounded inertia
    instead of an infinite one.

    ``basis``: ``row_basis(J_above, M_chol, rank_tol)`` if the caller has it already (then
    ``J_above`` is not read).
    """
    J_white = whiten(J, M_chol)
    P = J_white
    if basis is None and J_above is not None and J_above.shape[0]:
        basis = row_basis(J_above, M_chol, rank_tol)
    if basis is not None and basis.rank:
        W = whiten(basis.B, M_chol) / basis.sigma[:, None]  # (k, n), orthonormal rows
        P = P - (P @ W.T) @ W
    scale = float(np.linalg.eigvalsh(J_white @ J_white.T).max())
    if not scale > 0.0:  # J = 0 (an inactive row of an inequality task): no inertia, no force
        return np.zeros((J.shape[0], J.shape[0]))
    w, V = np.linalg.eigh(P @ P.T)
    mu = damping * scale
    w = np.clip(w, 0.0, None)
    return (V * (w / (w**2 + mu**2))) @ V.T


def feedforward_force(
    J: np.ndarray,
    F: np.ndarray,
    acceleration: np.ndarray,
    M_chol: np.ndarray,
    basis: RowBasis | None,
) -> np.ndarray:
    """A level's force with its feed-forward acceleration a_i (m,) [task units / s²]:

        F_i + Λ_{i|N} a_i        (a_i = ẍ_d − J̇q̇)

    so that the level's own projected torque gives the task the reference's acceleration.
    ``basis``: the row basis of the levels above (``AugmentedJacobians.basis``), None at the
    top level. Cancelling also the acceleration the levels above cause, −Λ_{i|N} J_i M⁻¹ τ_{<i},
    was tried and destabilised the closed loop (docs/concepts/hierarchy.md).
    """
    Lambda = nullspace_task_inertia(J, None, M_chol, basis=basis)
    return F + Lambda @ acceleration


class AugmentedJacobians:
    """The augmented Jacobian above each level of one tick's stack, and its row basis, each
    computed once and shared by whoever needs it (the solver, the external-torque compensation).

    Level i (0-based) has ``J_A = [J_0; …; J_{i−1}]`` above it: ``above(i)`` is that (r_i, n)
    block of one stacked array, ``basis(i)`` its ``row_basis`` (None at the top level, where
    nothing is above), computed on first use and kept for the tick.

    Args:
        jacobians: each level's J_i (m_i, n), highest priority first.
        M_chol: (n, n) lower Cholesky factor of M.
        rank_tol: ``row_basis``'s relative threshold.
    """

    def __init__(
        self,
        jacobians: Sequence[np.ndarray],
        M_chol: np.ndarray,
        rank_tol: float = DEFAULT_RANK_TOL,
    ) -> None:
        self.M_chol, self.rank_tol = M_chol, rank_tol
        self.stacked = np.concatenate(jacobians) if len(jacobians) else np.zeros((0, 0))
        self._ends = [0, *itertools.accumulate(J.shape[0] for J in jacobians)]
        self._bases: dict[int, RowBasis] = {}

    @property
    def levels(self) -> int:
        return len(self._ends) - 1

    def above(self, i: int) -> np.ndarray:
        """(r_i, n) rows of the levels above level i (a view; (0, n) at the top)."""
        return self.stacked[: self._ends[i]]

    def basis(self, i: int) -> RowBasis | None:
        """``row_basis(above(i))``; None for i = 0."""
        if i == 0:
            return None
        basis = self._bases.get(i)
        if basis is None:
            basis = self._bases[i] = row_basis(self.above(i), self.M_chol, self.rank_tol)
        return basis
