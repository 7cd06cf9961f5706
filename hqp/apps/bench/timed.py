"""The timed ticks of ``hqp bench``: every solver's tick replayed on both backends, whole and
by stage, interleaved, and Pinocchio's floor from C++ on the same states."""

from __future__ import annotations

import functools

import numpy as np

from hqp.apps.bench.settings import TIMED_SOLVERS, BenchOptions, progress
from hqp.apps.bench.ticks import Replay, Timing, interleave, time_stats
from hqp.config.build import build_controller
from hqp.solvers.registry import solver_class


def time_ticks(record: dict, scenario, rec, options: BenchOptions) -> dict:
    """Every solver's tick on both backends, whole and by stage, interleaved; returns the stage
    statistics per "<solver> (<backend>)" and writes the medians into ``record``:
    ``python_<short name>_tick_us_*`` for the Python tick, ``compiled_<short name>_tick_us_*``
    for the compiled one, and ``<short name>_tick_us_*`` for the backend the run asked for
    (``--backend``, compiled by default); the compiled cascade's tail (p99, p99.9, worst)
    too, and ``floor_us_median``, Pinocchio's computeAllTerms alone from C++ on the same
    states."""
    ticks: dict = {}
    progress(
        f"timing {', '.join(TIMED_SOLVERS)}, interleaved: {options.warmup} + {options.ticks} ticks"
    )
    timings = {
        solver: Timing(
            functools.partial(build_controller, scenario, solver, backend="python"),
            rec,
            options.warmup,
            options.ticks,
        )
        for solver in TIMED_SOLVERS
    }
    compiled = {
        solver: _compiled_replay(scenario, solver, rec, options) for solver in TIMED_SOLVERS
    }
    jobs = [job for timing in timings.values() for job in timing.jobs]
    interleave(jobs + [job for job in compiled.values() if job is not None])
    _python_entries(ticks, record, timings)
    _compiled_entries(ticks, record, compiled, options)
    backend = options.backend if any(job is not None for job in compiled.values()) else "python"
    _chosen_backend(record, backend)
    floor = _floor(scenario, rec, options)
    if floor is not None:
        from hqp.runtime.compiled import load_core

        record["floor_us_median"] = floor
        record["compiled_build"] = load_core().build_info()
    return ticks


def _python_entries(ticks: dict, record: dict, timings: dict[str, Timing]) -> None:
    """The Python ticks' stage statistics into ``ticks``, their medians into ``record``."""
    for solver, timing in timings.items():
        stages, iterations, failures = timing.result()
        key = "python_" + solver_class(solver).short_name  # "python_projector", ...
        entry: dict = {name: time_stats(values) for name, values in stages.items()}
        entry["solver_failures"] = failures
        if iterations.size and iterations.any():
            entry["iterations_median_per_level"] = np.median(iterations, axis=0).tolist()
            entry["iterations_max_per_level"] = iterations.max(axis=0).tolist()
        ticks[f"{solver} (python)"] = entry
        _keys(record, key, entry)
        record.setdefault("_tick_ns", {})[f"{solver} (python)"] = stages["total"]  # (plot only)


def _compiled_entries(ticks: dict, record: dict, compiled: dict, options: BenchOptions) -> None:
    """The compiled ticks' stage statistics into ``ticks``, their medians (and the compiled
    cascade's tail) into ``record``."""
    for solver, job in compiled.items():
        if job is None:
            continue
        key = "compiled_" + solver_class(solver).short_name
        stages = {name: values[options.warmup :] for name, values in job.stages.items()}
        stages["total"] = job.times[options.warmup :]
        entry = {name: time_stats(values) for name, values in stages.items()}
        entry["solver_failures"] = job.failures
        ticks[f"{solver} (compiled)"] = entry
        _keys(record, key, entry)
        record.setdefault("_tick_ns", {})[f"{solver} (compiled)"] = stages["total"]
        if solver == "cascade_qp":
            total = np.asarray(stages["total"], float) / 1e3
            record["cascade_tick_us_p99"] = float(np.percentile(total, 99))
            record["cascade_tick_us_p999"] = float(np.percentile(total, 99.9))
            record["cascade_tick_us_worst"] = float(total.max())


def _chosen_backend(record: dict, backend: str) -> None:
    """``<short name>_tick_us_*`` (and the rest) from the ``backend`` timed (else the Python
    tick's), and the compiled tick's speed-up where both were timed."""
    record["backend"] = backend
    for solver in TIMED_SOLVERS:
        short = solver_class(solver).short_name
        source = f"{backend}_{short}" if f"{backend}_{short}_tick_us_median" in record else None
        source = source or f"python_{short}"
        for name in [k for k in record if k.startswith(source + "_")]:
            record[short + name[len(source) :]] = record[name]
        if f"compiled_{short}_tick_us_median" in record:
            medians = [record[f"{b}_{short}_tick_us_median"] for b in ("python", "compiled")]
            record[f"{short}_compiled_speedup"] = medians[0] / medians[1]


def _keys(record: dict, key: str, entry: dict) -> None:
    """``<key>_tick_us_{median,p95,max}`` and ``<key>_<stage>_us_{median,p95}`` of ``entry``."""
    record[f"{key}_tick_us_median"] = entry["total"]["median"]
    record[f"{key}_tick_us_p95"] = entry["total"]["p95"]
    record[f"{key}_tick_us_max"] = entry["total"]["max"]
    for stage in ("update", "tasks", "solve", "other"):
        record[f"{key}_{stage}_us_median"] = entry[stage]["median"]
        record[f"{key}_{stage}_us_p95"] = entry[stage]["p95"]


def _compiled_replay(scenario, solver: str, rec, options: BenchOptions):
    """A replay of the compiled tick of ``solver`` that also keeps its stages (timed inside the
    C++ tick), or None (``--backend python``, or a stack it does not cover: said once)."""
    from hqp.runtime.compiled import unsupported

    if options.backend != "compiled":
        return None
    controller = build_controller(scenario, solver, backend="python")
    reason = unsupported(controller)
    if reason is not None:
        progress(f"compiled {solver} tick not timed: {reason}")
        return None
    controller = build_controller(scenario, solver, backend="compiled")
    return CompiledReplay(controller, rec, options.warmup + options.ticks)


class CompiledReplay(Replay):
    """A ``Replay`` of a compiled controller that also records each tick's stages [ns] as the
    C++ tick timed them (update, tasks, solve, other) and its count of failed ticks."""

    def __init__(self, controller, rec, ticks: int) -> None:
        self.stages = {name: np.zeros(ticks) for name in ("update", "tasks", "solve", "other")}
        self.failures = 0
        super().__init__(controller, rec, ticks, self._note)

    def _note(self, k: int, out) -> None:
        compiled = self.controller.compiled
        assert compiled is not None  # (built with backend="compiled", covered)
        ns = compiled.tick.stage_ns
        for i, name in enumerate(("update", "tasks", "solve", "other")):
            self.stages[name][k] = ns[i]
        self.failures += not out.solution.ok


def _floor(scenario, rec, options: BenchOptions) -> float | None:
    """Pinocchio's computeAllTerms from C++ at the recorded states [us], median; None without
    the compiled module."""
    from hqp.runtime.compiled import load_core, unsupported

    if options.backend != "compiled" or load_core() is None:
        return None
    controller = build_controller(scenario, "projector", backend="python")
    if unsupported(controller) is not None:
        return None
    compiled = build_controller(scenario, "projector", backend="compiled").compiled
    assert compiled is not None  # (``unsupported`` said None)
    tick = compiled.tick
    n = options.warmup + options.ticks
    times = [tick.time_floor(rec.q[k], rec.qdot[k], 20) for k in range(options.warmup, n)]
    return float(np.median(times) * 1e6)
