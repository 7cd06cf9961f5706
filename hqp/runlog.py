"""The log of a closed-loop run: one row per control tick, preallocated.

What the plant measured (q, q̇, the tool tip, the RCM distance D from the plant's flange and
tool tip, the contact's external torque) and what the controller commanded and believed. The
controller's side is read from its ``ControlOutput`` alone: each task's reference, value and
error (``reference_<task>``, ``value_<task>``, ``error_<task>``), whatever the task's type.
Two columns name a quantity rather than a task, for the summary and the figures: ``tooltip_ref``
is the reference of the first task whose quantity is the tool tip's position, ``q_d`` that of
the first task whose quantity is q (``tasks.Task.quantity``); NaN where the stack has none.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from .state import TOOL_TIP

if TYPE_CHECKING:
    from tasks import Task

    from .controller import ControlOutput

#: the log's columns that name a quantity, and the task quantity they take their reference from
QUANTITY_COLUMNS = {"tooltip_ref": f"{TOOL_TIP}.position", "q_d": "q"}


def segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance [m] from point p to the segment [a, b]."""
    ab = b - a
    s = min(max(float((p - a) @ ab / (ab @ ab)), 0.0), 1.0)
    return float(np.linalg.norm(p - (a + s * ab)))


class RunLog:
    """Arrays over the ``ticks`` control ticks of a run, filled by ``record``.

    Args:
        ticks: how many ticks the run may have.
        n: the number of joints.
        tasks: the controller's stack (names, dimensions, quantities).
        trocar: the trocar point [m] (W), or None: then D is not logged.
    """

    def __init__(
        self, ticks: int, n: int, tasks: Sequence[Task], trocar: np.ndarray | None
    ) -> None:
        self.trocar = trocar
        self.names = [task.name for task in tasks]
        self.columns: dict[str, np.ndarray] = {
            "t": np.zeros(ticks),
            "q": np.zeros((ticks, n)),
            "qdot": np.zeros((ticks, n)),
            "tau_c": np.zeros((ticks, n)),
            "tau": np.zeros((ticks, n)),
            "tau_ext": np.zeros((ticks, n)),
            "tooltip": np.zeros((ticks, 3)),
            "tooltip_ref": np.full((ticks, 3), np.nan),
            "rcm_distance": np.full(ticks, np.nan),
            "q_d": np.full((ticks, n), np.nan),
            "clipped": np.zeros(ticks, dtype=bool),
            "solver_ok": np.ones(ticks, dtype=bool),
            "iterations": np.zeros((ticks, len(tasks)), dtype=np.int32),
        }
        for task in tasks:
            for kind in ("reference", "value", "error"):
                self.columns[f"{kind}_{task.name}"] = np.zeros((ticks, task.dim))
        # which task fills each quantity column (the first with that quantity)
        self._quantity_task = {
            column: next((i for i, t in enumerate(tasks) if t.quantity == quantity), None)
            for column, quantity in QUANTITY_COLUMNS.items()
        }
        self.first_failure: str | None = None  # when and why the solver first reported not ok
        #: ticks completed: recorded, and the plant stepped with their torque (set by the loop)
        self.done = 0

    def record(
        self,
        k: int,
        t: float,
        measured: tuple[np.ndarray, np.ndarray, np.ndarray],
        plant_points: tuple[np.ndarray, np.ndarray],
        out: ControlOutput,
    ) -> None:
        """Tick k at time t [s]: the plant's (q, q̇, τ_ext), its (flange, tool tip) positions
        [m], and the controller's output."""
        c = self.columns
        c["t"][k] = t
        c["q"][k], c["qdot"][k], c["tau_ext"][k] = measured
        c["tau_c"][k], c["tau"][k] = out.tau_c, out.tau
        flange, tip = plant_points
        c["tooltip"][k] = tip
        if self.trocar is not None:
            c["rcm_distance"][k] = segment_distance(self.trocar, flange, tip)
        for column, i in self._quantity_task.items():
            if i is not None:
                c[column][k] = out.terms[i].reference
        for name, term in zip(self.names, out.terms, strict=True):
            c[f"reference_{name}"][k] = term.reference
            c[f"value_{name}"][k] = term.value
            c[f"error_{name}"][k] = term.error
        c["clipped"][k] = out.clipped
        solution = out.solution
        c["solver_ok"][k] = solution.ok
        if not solution.ok and self.first_failure is None:
            self.first_failure = f"t = {t:.3f} s: {solution.message or 'not ok'}"
        c["iterations"][k] = solution.iterations

    def arrays(self) -> dict[str, np.ndarray]:
        """The columns up to the last recorded tick."""
        return {key: value[: self.done] for key, value in self.columns.items()}
