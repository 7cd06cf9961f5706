"""The log of a closed-loop run: one row per control tick, preallocated.

What the plant measured (q, q̇, the tool tip, the RCM distance D from the plant's flange and
tool tip, the contact's external torque), what the controller commanded and believed, and what
the drives applied (``tau_applied``: ``tau_c`` itself, unless the fieldbus delayed or lost it,
``simulation.link``). The
controller's side is read from its ``ControlOutput`` alone: each task's reference, value and
error (``reference_<task>``, ``value_<task>``, ``error_<task>``), whatever the task's type.
Two columns name a quantity rather than a task, for the summary and the figures: ``tooltip_ref``
is the reference of the first task whose quantity is the tool tip's position, ``q_d`` that of
the first task whose quantity is q (``tasks.Task.quantity``); NaN where the stack has none.

The loop (``hqp.sim.run``) writes the plant's side straight into the rows (``q``, ``qdot``,
``tau_ext``, ``points``: the flange and the tool tip; ``tau_applied`` where the link is
active) and the controller's with ``record_output``; what follows from other columns
(``tooltip_ref``, ``q_d``, ``rcm_distance``; ``tau_applied`` where the link is not active) is
filled in by ``arrays``. A compiled tick hands out the same terms every
tick, views of one buffer (``hqp.runtime.compiled``): the log then copies that buffer once a tick
and takes the task columns from it in ``arrays`` (``_TermBuffer``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from hqp.core.contract import LevelStatus
from hqp.model.state import TOOL_TIP

if TYPE_CHECKING:
    from hqp.runtime.controller import ControlOutput
    from hqp.tasks import Task

#: the log's columns that name a quantity, and the task quantity they take their reference from
QUANTITY_COLUMNS = {"tooltip_ref": f"{TOOL_TIP}.position", "q_d": "q"}


def segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance [m] from point p to the segment [a, b]."""
    ab = b - a
    s = min(max(float((p - a) @ ab / (ab @ ab)), 0.0), 1.0)
    return float(np.linalg.norm(p - (a + s * ab)))


def segment_distances(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``segment_distance`` from point p to each segment [a_k, b_k] (rows of a and b) [m],
    to the last bit: the row products are stacked matmuls, the same dot products as the
    scalar version's (``einsum`` or ``norm(axis=1)`` would sum in another order)."""

    def dots(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return (x[:, None, :] @ y[:, :, None])[:, 0, 0]

    ab = b - a
    s = np.clip(dots(p - a, ab) / dots(ab, ab), 0.0, 1.0)
    r = p - (a + s[:, None] * ab)
    return np.sqrt(dots(r, r))


def _logged(terms: Sequence) -> list[np.ndarray]:
    """The arrays of ``terms`` the log keeps, in the order of its task columns."""
    return [a for term in terms for a in (term.reference, term.value, term.error)]


class _TermBuffer:
    """The task columns of a run whose ticks return the same ``terms`` list each time, every
    reference, value and error a 1-D view of one float64 buffer (a compiled tick's): one copy
    of that buffer's span per tick (``rows``) instead of three per task."""

    def __init__(self, terms: list, base: np.ndarray, offsets: list[int], ticks: int) -> None:
        self.terms = terms  # (the list object itself: the same one means the same views)
        self.arrays = _logged(terms)  # (``fill`` checks that they are still the terms')
        sizes = [a.size for a in self.arrays]
        self.lo = min(offsets)
        hi = max(o + m for o, m in zip(offsets, sizes, strict=True))
        self.source = base[self.lo : hi]
        self.spans = [(o - self.lo, o - self.lo + m) for o, m in zip(offsets, sizes, strict=True)]
        self.rows = np.zeros((ticks, hi - self.lo))
        self.taken = np.zeros(ticks, dtype=bool)  # the ticks recorded in ``rows``

    @classmethod
    def of(cls, terms: list, ticks: int) -> _TermBuffer | None:
        """The buffer of ``terms``, if all their logged arrays are views of one; else None."""
        arrays = _logged(terms)
        base = arrays[0].base if arrays else None
        if not (isinstance(base, np.ndarray) and base.ndim == 1 and base.dtype == np.float64):
            return None
        start, offsets = base.ctypes.data, []
        for a in arrays:
            if a.base is not base or a.ndim != 1 or not a.flags.c_contiguous:
                return None
            offset, rest = divmod(a.ctypes.data - start, base.itemsize)
            if rest or offset < 0 or offset + a.size > base.size:
                return None
            offsets.append(offset)
        return cls(terms, base, offsets, ticks)

    def fill(self, columns: list[np.ndarray], done: int) -> None:
        """Write the ticks recorded here into ``columns`` (the task columns, in order)."""
        if any(a is not b for a, b in zip(_logged(self.terms), self.arrays, strict=True)):
            raise RuntimeError(
                "the controller replaced its terms during the run: the buffered log lost them"
            )
        taken = np.flatnonzero(self.taken[:done])
        if taken.size:
            rows = self.rows[taken]
            for column, (a, b) in zip(columns, self.spans, strict=True):
                column[taken] = rows[:, a:b]


class RunLog:
    """Arrays over the ``ticks`` control ticks of a run, filled by ``record``.

    Args:
        ticks: how many ticks the run may have.
        n: the number of joints.
        tasks: the controller's stack (names, dimensions, quantities).
        trocar: the trocar point [m] (W), or None: then D is not logged.
        applied: whether the loop writes ``tau_applied`` (a fieldbus that delays or loses
            commands); else it is ``tau_c``, copied in ``arrays``.
    """

    def __init__(
        self,
        ticks: int,
        n: int,
        tasks: Sequence[Task],
        trocar: np.ndarray | None,
        applied: bool = False,
    ) -> None:
        self.trocar = trocar
        self.applied = applied
        self.names = [task.name for task in tasks]
        #: the plant's flange and tool tip [m] per tick, written by the loop (one row a tick)
        self.points = np.zeros((ticks, 2, 3))
        self.columns: dict[str, np.ndarray] = {
            "t": np.zeros(ticks),
            "q": np.zeros((ticks, n)),
            "qdot": np.zeros((ticks, n)),
            "tau_c": np.zeros((ticks, n)),
            "tau_applied": np.zeros((ticks, n)),
            "tau": np.zeros((ticks, n)),
            "tau_ext": np.zeros((ticks, n)),
            "tooltip": self.points[:, 1],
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
        # which task's reference fills each quantity column (the first with that quantity)
        self._quantity_task = {
            column: next((t.name for t in tasks if t.quantity == quantity), None)
            for column, quantity in QUANTITY_COLUMNS.items()
        }
        c = self.columns
        #: the plant's rows, written by the loop: q, q̇, τ_ext (and ``points``, ``tau_applied``)
        self.q, self.qdot, self.tau_ext = c["q"], c["qdot"], c["tau_ext"]
        self.tau_c, self.tau_applied = c["tau_c"], c["tau_applied"]
        self.flange, self.tooltip = self.points[:, 0], self.points[:, 1]  # (the flange for D)
        self._t, self._tau_c, self._tau = c["t"], c["tau_c"], c["tau"]
        self._clipped, self._ok, self._iterations = c["clipped"], c["solver_ok"], c["iterations"]
        self._task_columns = [
            (c[f"reference_{t.name}"], c[f"value_{t.name}"], c[f"error_{t.name}"]) for t in tasks
        ]
        self._ticks = ticks
        self._buffer: _TermBuffer | None = None
        self._buffer_tried = False  # (looked for once, at the first tick)
        self.first_failure: str | None = None  # when and why the solver first reported not ok
        #: ticks completed: recorded, and the plant stepped with their torque (set by the loop)
        self.done = 0

    @classmethod
    def tick_bytes(cls, n: int, tasks: Sequence[Task]) -> int:
        """The memory one tick of the log takes [bytes]: its rows, the task columns counted
        twice (a compiled tick's ``_TermBuffer`` copies them once more)."""
        row = cls(1, n, tasks, None)
        own = [a for a in row.columns.values() if a.base is None]  # (``tooltip`` is a view)
        task = sum(row.columns[f"{kind}_{t.name}"].nbytes for t in tasks for kind in
                   ("reference", "value", "error"))  # fmt: skip
        return row.points.nbytes + sum(a.nbytes for a in own) + task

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
        self.q[k], self.qdot[k], self.tau_ext[k] = measured
        self.flange[k], self.tooltip[k] = plant_points
        self.record_output(k, t, out)

    def record_output(self, k: int, t: float, out: ControlOutput) -> None:
        """Tick k at time t [s]: the controller's output (the plant's rows are written)."""
        self._t[k] = t
        self._tau_c[k] = out.tau_c
        self._tau[k] = out.tau
        terms, buffer = out.terms, self._buffer
        if buffer is not None and terms is buffer.terms:
            buffer.rows[k] = buffer.source
            buffer.taken[k] = True
        else:
            for (reference, value, error), term in zip(self._task_columns, terms, strict=True):
                reference[k] = term.reference
                value[k] = term.value
                error[k] = term.error
            if not self._buffer_tried:
                self._buffer_tried = True
                self._buffer = _TermBuffer.of(terms, self._ticks)
        self._clipped[k] = out.clipped
        solution = out.solution
        status = solution.statuses
        # (all levels SOLVED is ok; counting them is cheaper than the general ``ok``)
        if status.count(LevelStatus.SOLVED) != len(status) and not solution.ok:
            self._ok[k] = False
            if self.first_failure is None:
                self.first_failure = f"t = {t:.3f} s: {solution.message or 'not ok'}"
        if any(solution.iterations):  # (the row is zeros, as for every closed-form tick)
            self._iterations[k] = solution.iterations

    def arrays(self) -> dict[str, np.ndarray]:
        """The columns up to the last recorded tick (the derived ones filled in here)."""
        done, c = self.done, self.columns
        if not self.applied:
            c["tau_applied"][:done] = c["tau_c"][:done]
        if self._buffer is not None:
            self._buffer.fill([x for columns in self._task_columns for x in columns], done)
        for column, name in self._quantity_task.items():
            if name is not None:
                c[column][:done] = c[f"reference_{name}"][:done]
        if self.trocar is not None:
            c["rcm_distance"][:done] = segment_distances(
                self.trocar, self.flange[:done], self.tooltip[:done]
            )
        return {
            key: np.ascontiguousarray(value[:done]) if key == "tooltip" else value[:done]
            for key, value in c.items()
        }
