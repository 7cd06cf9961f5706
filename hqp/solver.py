"""What every solver takes and returns, and the registry of solvers.

A solver knows nothing of robots, tasks or MuJoCo: it receives, per tick, the stack's terms
(anything with a Jacobian ``J`` (m_i, n) and a force ``F`` (m_i,), highest priority first) and
the controller model's dynamics, and returns the task torque τ of eq. (3). The controller adds
the compensation ĥ = Ĉ q̇ + ĝ (eq. 2) and sends τ_c = τ + ĥ.

A new solver is one module defining a class with ``name``, ``__init__(dims, limits, options)``
and ``solve(terms, dynamics)``, plus one line in ``hqp.solvers.SOLVERS``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


class Term(Protocol):
    J: np.ndarray  # (m, n)
    F: np.ndarray  # (m,)


@dataclass(frozen=True)
class Dynamics:
    """The controller model's dynamics at this tick.

    Attributes:
        M: (n, n) joint-space inertia [kg m²].
        M_chol: (n, n) lower Cholesky factor L of M = L Lᵀ.
        M_inv: (n, n) M⁻¹.
        h: (n,) Ĉ(q, q̇) q̇ + ĝ(q) [N m].
    """

    M: np.ndarray
    M_chol: np.ndarray
    M_inv: np.ndarray
    h: np.ndarray


@dataclass(frozen=True)
class TorqueLimits:
    """Box on the commanded joint torque τ_c = τ + ĥ [N m]: lower ≤ τ_c ≤ upper."""

    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        if self.lower.shape != self.upper.shape or np.any(self.lower >= self.upper):
            raise ValueError("torque limits need lower < upper for every joint")


@dataclass
class Solution:
    """A solver's answer for one tick.

    Attributes:
        tau: (n,) task torque τ of eq. (3) [N m] (compensation not included).
        levels: per level, the torque δ_i it adds (τ = Σ δ_i).
        ok: False when a level could not be solved; ``message`` says why.
        iterations: per level, the QP iterations (0 for closed-form solvers).
        rank_dropped: per level, how many rows of the augmented Jacobian above it were
            dependent and dropped (see ``hqp.linalg``).
    """

    tau: np.ndarray
    levels: list[np.ndarray] = field(default_factory=list)
    ok: bool = True
    message: str = ""
    iterations: list[int] = field(default_factory=list)
    rank_dropped: list[int] = field(default_factory=list)


class Solver(Protocol):
    name: str

    def solve(self, terms: Sequence[Term], dynamics: Dynamics) -> Solution: ...
