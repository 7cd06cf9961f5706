"""Any qpsolvers backend as a ``LevelSolver`` (``hqp.core.contract``): ``hqp bench``'s QP
shoot-out solves the cascade's level QPs through it beside the cascade's own engines, and a user
may hand one to ``CascadeQPSolver(level_solver=...)`` (the Python tick only).

Each solve is cold (qpsolvers' ``solve_qp`` has no warm start across calls for most backends);
the zero rows of A beyond the level's rank are dropped (dense active-set backends such as
quadprog refuse dependent equalities); l ≤ C x ≤ u becomes G x ≤ h with the rows at
``hqp.solvers.levels.INFINITY`` left out.
"""

from __future__ import annotations

import numpy as np

from hqp.core.contract import LevelAnswer, LevelQP
from hqp.solvers.levels import INFINITY


def _inequalities(qp: LevelQP) -> tuple[np.ndarray | None, np.ndarray | None]:
    """l ≤ C x ≤ u as G x ≤ h, without the sides at INFINITY (None, None: no row)."""
    if qp.C is None or qp.l is None or qp.u is None:
        return None, None
    upper, lower = qp.u < 0.5 * INFINITY, qp.l > -0.5 * INFINITY
    G = np.vstack([qp.C[upper], -qp.C[lower]])
    h = np.concatenate([qp.u[upper], -qp.l[lower]])
    return (G, h) if h.size else (None, None)


class QpsolversLevels:
    """The qpsolvers backend ``backend`` with ``settings`` (its own keyword arguments, e.g. its
    tolerances) for each level of a cascade.

    A backend that raises, returns nothing or a non-finite x gives an unsolved answer; it cannot
    prove infeasibility (``infeasible`` stays False)."""

    def __init__(self, backend: str, settings: dict | None = None) -> None:
        import qpsolvers

        if backend not in qpsolvers.available_solvers:
            raise ValueError(
                f"qpsolvers backend {backend!r} is not installed; installed: "
                f"{', '.join(sorted(qpsolvers.available_solvers))}"
            )
        self.name, self.settings = backend, dict(settings or {})
        self._solve_qp = qpsolvers.solve_qp

    def forget(self, level: int) -> None:
        pass

    def solve(
        self,
        level: int,
        qp: LevelQP,
        rank: int,
        eps: float,
        budget: int | None = None,
        resume: bool = False,
        feasible: bool = False,
    ) -> LevelAnswer:
        """``qp`` by the backend with its ``settings`` (``eps`` is not passed: backends name
        their tolerances differently)."""
        if resume:
            return LevelAnswer(None, 0, "failed")
        A, b = (qp.A[:rank], qp.b[:rank]) if rank else (None, None)
        G, h = _inequalities(qp)
        try:
            x = self._solve_qp(
                qp.P, qp.c, G=G, h=h, A=A, b=b, lb=qp.box_lower, ub=qp.box_upper,
                solver=self.name, **self.settings,
            )  # fmt: skip
        except Exception:  # (a backend that fails raises its own exception types)
            return LevelAnswer(None, 0, "failed")
        if x is None or not np.all(np.isfinite(x)):
            return LevelAnswer(None, 0, "failed")
        return LevelAnswer(np.asarray(x, dtype=float), 0, "solved", converged=True)
