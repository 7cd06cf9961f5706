"""The closed-loop row of each QP engine in ``hqp bench``: the scenario run in MuJoCo with the
cascade, once per engine (``controller.qp.engine``), on the bench's backend.

Per engine: the tick's own time (inside C++ on the compiled backend: the sum of its stages,
read at every tick by a sink of the run; ``Controller.compute``'s on the Python one), median,
p99 and worst; the level QPs it solved (levels whose closed form missed a limit) and the ticks
where a level was left unsolved; and the largest difference of its τ_c and q from the default
engine's run (the first of ``QP_ENGINES``). One run each, after one another: the times are
those of one machine's moment, as every number of the bench.
"""

from __future__ import annotations

import time

import numpy as np

from hqp.apps.bench.settings import BenchOptions, progress
from hqp.apps.cli_commands import with_overrides
from hqp.sim.run import simulate
from hqp.solvers.cascade import QP_ENGINES

__all__ = ["engine_runs"]


class _TickTimes:
    """A sink of the run (``hqp.sim.run.FrameSink``) called at every tick: the tick's time
    [us] and the levels its solver solved by a QP and left unsolved."""

    def __init__(self, ticks: int) -> None:
        self.times, self.qp_levels, self.unsolved = np.full(ticks, np.nan), 0, 0
        self.controller = None
        self._last = 0.0

    def start(self, plant, controller, scenario, ticks: int) -> int:
        self.controller, self._last = controller, time.perf_counter()
        return 0

    def __call__(self, k: int, t: float, out) -> int:
        compiled = self.controller.compiled if self.controller is not None else None
        if compiled is not None:
            self.times[k] = sum(compiled.tick.stage_ns) / 1e3
        levels = out.solution.levels
        self.qp_levels += sum(1 for record in levels if record.iterations > 0)
        self.unsolved += not out.solution.solved
        return k + 1

    def close(self) -> None:
        return None


def engine_runs(scenario, options: BenchOptions) -> dict:
    """The closed-loop row of each engine (module docstring), by engine name."""
    period = scenario.simulation.control_period
    duration = (options.warmup + options.ticks) * period
    runs, rows = {}, {}
    for engine in QP_ENGINES:
        progress(f"closed loop with the {engine} engine: {duration:g} s")
        chosen = with_overrides(scenario, options.backend, engine)
        sink = _TickTimes(round(duration / period))
        result = simulate(chosen, solver="cascade_qp", duration=duration, sink=sink)
        runs[engine] = result
        times = sink.times[options.warmup : len(result.log["t"])]
        times = times[~np.isnan(times)]  # (the Python tick is not timed here)
        rows[engine] = {
            "backend": result.summary["backend"],
            "stop_reason": result.stop_reason,
            "tick_us_median": float(np.median(times)) if times.size else None,
            "tick_us_p99": float(np.percentile(times, 99)) if times.size else None,
            "tick_us_worst": float(times.max()) if times.size else None,
            "qp_levels_solved": sink.qp_levels,
            "ticks_with_a_level_unsolved": sink.unsolved,
        }
    default = runs[QP_ENGINES[0]].log
    for engine, result in runs.items():
        n = min(len(default["t"]), len(result.log["t"]))
        for key, name in (("tau_c", "tau_c_max_abs_diff_nm"), ("q", "q_max_abs_diff_rad")):
            rows[engine][name] = float(np.abs(result.log[key][:n] - default[key][:n]).max())
    return rows


def engine_lines(rows: dict) -> list[str]:
    """The closed-loop rows as a table."""
    lines = [
        "",
        "closed loop per QP engine (the cascade; tick inside C++ on the compiled backend):",
        "engine        backend    median us   p99 us  worst us  QP levels  unsolved  "
        "max |dtau_c| [N m] vs default",
    ]
    for engine, e in rows.items():
        med, p99, worst = (e[k] for k in ("tick_us_median", "tick_us_p99", "tick_us_worst"))
        timed = f"{med:10.1f}{p99:9.1f}{worst:10.1f}" if med is not None else f"{'-':>29}"
        lines.append(
            f"{engine:<14}{e['backend']:<10}{timed}{e['qp_levels_solved']:>11}"
            f"{e['ticks_with_a_level_unsolved']:>10}  {e['tau_c_max_abs_diff_nm']:.2e}"
        )
    return lines
