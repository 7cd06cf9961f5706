"""Rows a level cannot move: a task may declare ``min_independence`` (``joint_limit_avoidance``
does), and each of its rows whose part outside the rows above it, in the M⁻¹ metric, is below
that fraction of the whole is dropped (its J row and its force set to zero) before the solvers
see the term. Such a row's task coordinate is held by the levels above (on the iiwa the tool's
pose fixes the elbow A4 through the shoulder-wrist distance); a force on it would reach only the
sliver of it that is independent, a direction of other joints that nothing damps (measured:
the tool's roll A7 spun to 1.5 times its velocity limit in lateral_paper.yaml's projector).

    r̃ = J_r L⁻ᵀ (M = L Lᵀ),   W: the orthonormal whitened rows above,
    independence² = 1 − ‖W r̃ᵀ‖² / ‖r̃‖²     (dropped where < min_independence²)

The compiled tick does the same (``Tick::drop_fixed_rows``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np

from hqp.core.linalg import AugmentedJacobians, whiten
from hqp.tasks import Task, TaskTerm


def row_independence(J: np.ndarray, rows: AugmentedJacobians, i: int, M_chol: np.ndarray):
    """(m,) each row of level i's J: the fraction of it (whitened) outside the rows above."""
    Jw = whiten(J, M_chol)
    total = np.einsum("ij,ij->i", Jw, Jw)
    basis = rows.basis(i)
    if basis is None or not basis.rank:
        return np.ones(J.shape[0])
    W = whiten(basis.B, M_chol) / basis.sigma[:, None]
    inside = Jw @ W.T
    outside = np.maximum(total - np.einsum("ij,ij->i", inside, inside), 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0.0, np.sqrt(outside / total), 1.0)


def drop_fixed_rows(
    tasks: Sequence[Task],
    terms: list[TaskTerm],
    rows: AugmentedJacobians,
    M_chol: np.ndarray,
    rebuild: Callable[[list[TaskTerm]], AugmentedJacobians],
) -> tuple[list[TaskTerm], AugmentedJacobians]:
    """``terms`` with the rows the levels above fix dropped from each task that declares
    ``min_independence`` (module docstring), and the augmented Jacobians of the result
    (``rebuild``: the rows anew, where one was dropped)."""
    for i, task in enumerate(tasks):
        tol = task.min_independence
        if i == 0 or not tol:
            continue
        term = terms[i]
        fixed = row_independence(term.J, rows, i, M_chol) < tol
        if fixed.any():
            J, F = term.J.copy(), term.F.copy()
            J[fixed], F[fixed] = 0.0, 0.0
            terms[i] = dataclasses.replace(term, J=J, F=F)
            rows = rebuild(terms)
    return terms, rows
