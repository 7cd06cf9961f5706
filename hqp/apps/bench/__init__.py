"""``hqp bench``: how long a control tick takes, and what the cascade's QPs cost on each QP solver.

Everything is measured on the classes the product runs (``Controller``, ``RobotState``, the tasks,
``ProjectorSolver``, ``CascadeQPSolver``); nothing of the tick is re-implemented here.

1. **Ticks** (``hqp.apps.bench.ticks``). The scenario runs once in closed loop and its states are
   recorded; each solver's controller replays them, timed whole and by stage.
2. **QP shootout** (``hqp.apps.bench.levelqp``, ``hqp.apps.bench.shootout``). Every level QP of the
   cascade is rebuilt, checked against the cascade's own δ_i and a reference, and solved by
   ProxSuite through its own API and by every installed qpsolvers backend.
3. **Scaling** (``hqp.apps.bench.scaling``). Tick time against the number of levels and the number
   of joints, with the exponent of a log-log fit.

The record, its files and the printed report are ``hqp.apps.bench.report``; the constants and
options ``hqp.apps.bench.settings``.

Timing is wall time (``time.perf_counter_ns``) of single calls, the garbage collector left on (as
in a run). The timed replays (and the QP solvers) run interleaved, ``CHUNK`` ticks (QPs) at a
time, so that a burst of load from another process on a shared machine slows them alike; quote
medians, and compare solvers within one run.
"""

from __future__ import annotations

import functools
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from hqp.apps.bench.levelqp import capture_level_qps
from hqp.apps.bench.report import _git_commit, format_report, machine, versions, write_outputs
from hqp.apps.bench.scaling import scaling
from hqp.apps.bench.settings import BACKEND_SETTINGS, SOLVERS, BenchError, BenchOptions, _progress
from hqp.apps.bench.shootout import _installed_backends, qp_shootout
from hqp.apps.bench.ticks import Replay, Timing, _stats, interleave, library_times, record_states
from hqp.apps.outdir import prepare_out
from hqp.config.build import build_controller
from hqp.config.scenario import load_scenario
from hqp.sim.run import check_log_memory
from hqp.solvers.registry import solver_class

__all__ = [
    "BenchError",
    "BenchOptions",
    "format_report",
    "main",
    "parse_list",
    "run_benchmark",
    "write_outputs",
]


def _resolve_config(path: str) -> Path:
    p = Path(path)
    if not p.exists() and not p.is_absolute():
        repo = Path(__file__).resolve().parents[2] / p  # the default, run from elsewhere
        if repo.exists():
            return repo
    return p


def run_benchmark(options: BenchOptions) -> dict:
    """All measurements; returns the record written to ``bench.json``."""
    options.check()
    config = _resolve_config(options.config)
    scenario = load_scenario(config)
    n_ticks = options.warmup + options.ticks
    recording = scenario.simulation.model_copy(
        update={"duration": n_ticks * scenario.simulation.control_period}
    )
    check_log_memory(
        scenario.model_copy(update={"simulation": recording}), str(config), "--warmup + --ticks"
    )
    installed = _installed_backends()
    backends = list(options.backends) if options.backends is not None else installed
    missing = [b for b in backends if b not in installed]
    if missing:
        raise BenchError(f"backends not installed: {missing}; installed: {installed}")
    out = Path(options.out)  # checked before anything runs (written by ``main``)
    if prepare_out(out, "bench.json"):
        _progress(f"overwriting the earlier record in {out}/")
    absent = [b for b in BACKEND_SETTINGS if b not in installed]
    if options.backends is None and absent:
        _progress(
            f"QP shootout over the installed backends only; not installed: {', '.join(absent)} "
            "(pip install 'hqp[bench]' for all of them)"
        )
    _progress(f"recording {n_ticks} closed-loop ticks of {scenario.name}")
    rec = record_states(scenario, n_ticks)
    record: dict = {
        "scenario": scenario.name,
        "config": str(config),
        "recorded_with": rec.solver,
        "ticks": options.ticks,
        "warmup": options.warmup,
        "date_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "git_commit": _git_commit(),
        "machine": machine(),
        "versions": versions(),
        "stack": [f"{t.name} ({t.type})" for t in scenario.controller.stack],
    }
    record["tick_stages"] = _time_ticks(record, scenario, rec, options)
    python_projector = build_controller(scenario, "projector", backend="python")
    lib = library_times(python_projector, rec, options.warmup, options.ticks)
    record["update_pinocchio_us_median"] = _stats(lib["pinocchio"])["median"]
    record["update_coal_us_median"] = (
        _stats(lib["coal"])["median"] if lib["coal"] is not None else None
    )

    _progress(f"capturing the cascade's level QPs of {options.ticks} ticks")
    python_cascade = build_controller(scenario, "cascade_qp", backend="python")
    qps, skipped = capture_level_qps(python_cascade, rec, options.warmup, options.ticks)
    if qps:
        _progress(f"QP shootout: {len(qps)} QPs, ProxSuite API + {', '.join(backends)}")
        shootout = qp_shootout(qps, backends)
    else:  # (joint limits or fixtures put inequality rows on every level)
        reason = "no level QP with only a box and equalities (the shoot-out covers those only)"
        _progress(f"QP shootout skipped: {reason}")
        shootout = {"skipped": reason, "backends": {}, "fastest_correct": None}
    shootout["skipped_ticks"] = skipped
    shootout["backends_not_installed"] = absent
    record["qp"] = shootout
    record["fastest_correct_backend"] = shootout["fastest_correct"]
    record["scaling"] = scaling(scenario, rec, options)
    return record


def _time_ticks(record: dict, scenario, rec, options: BenchOptions) -> dict:
    """Every solver's tick on both backends, whole and by stage, interleaved; returns the stage
    statistics per "<solver> (<backend>)" and writes the medians into ``record``:
    ``python_<short name>_tick_us_*`` for the Python tick, ``compiled_<short name>_tick_us_*``
    for the compiled one, and ``<short name>_tick_us_*`` for the backend the run asked for
    (``--backend``, compiled by default); the compiled cascade's tail (p99, p99.9, worst)
    too, and ``floor_us_median``, Pinocchio's computeAllTerms alone from C++ on the same
    states."""
    ticks: dict = {}
    _progress(f"timing {', '.join(SOLVERS)}, interleaved: {options.warmup} + {options.ticks} ticks")
    timings = {
        solver: Timing(
            functools.partial(build_controller, scenario, solver, backend="python"),
            rec,
            options.warmup,
            options.ticks,
        )
        for solver in SOLVERS
    }
    compiled = {solver: _compiled_replay(scenario, solver, rec, options) for solver in SOLVERS}
    jobs = [job for timing in timings.values() for job in timing.jobs]
    interleave(jobs + [job for job in compiled.values() if job is not None])
    for solver, timing in timings.items():
        stages, iterations, failures = timing.result()
        key = "python_" + solver_class(solver).short_name  # "python_projector", ...
        entry: dict = {name: _stats(values) for name, values in stages.items()}
        entry["solver_failures"] = failures
        if iterations.size and iterations.any():
            entry["iterations_median_per_level"] = np.median(iterations, axis=0).tolist()
            entry["iterations_max_per_level"] = iterations.max(axis=0).tolist()
        ticks[f"{solver} (python)"] = entry
        _keys(record, key, entry)
        record.setdefault("_tick_ns", {})[f"{solver} (python)"] = stages["total"]  # (plot only)
    for solver, job in compiled.items():
        if job is None:
            continue
        key = "compiled_" + solver_class(solver).short_name
        stages = {name: values[options.warmup :] for name, values in job.stages.items()}
        stages["total"] = job.times[options.warmup :]
        entry = {name: _stats(values) for name, values in stages.items()}
        entry["solver_failures"] = job.failures
        ticks[f"{solver} (compiled)"] = entry
        _keys(record, key, entry)
        record.setdefault("_tick_ns", {})[f"{solver} (compiled)"] = stages["total"]
        if solver == "cascade_qp":
            total = np.asarray(stages["total"], float) / 1e3
            record["cascade_tick_us_p99"] = float(np.percentile(total, 99))
            record["cascade_tick_us_p999"] = float(np.percentile(total, 99.9))
            record["cascade_tick_us_worst"] = float(total.max())
    backend = options.backend if any(job is not None for job in compiled.values()) else "python"
    record["backend"] = backend
    for solver in SOLVERS:
        short = solver_class(solver).short_name
        source = f"{backend}_{short}" if f"{backend}_{short}_tick_us_median" in record else None
        source = source or f"python_{short}"
        for name in [k for k in record if k.startswith(source + "_")]:
            record[short + name[len(source) :]] = record[name]
        if f"compiled_{short}_tick_us_median" in record:
            medians = [record[f"{b}_{short}_tick_us_median"] for b in ("python", "compiled")]
            record[f"{short}_compiled_speedup"] = medians[0] / medians[1]
    floor = _floor(scenario, rec, options)
    if floor is not None:
        from hqp.runtime.compiled import load_core

        record["floor_us_median"] = floor
        record["compiled_build"] = load_core().build_info()
    return ticks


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
        _progress(f"compiled {solver} tick not timed: {reason}")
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


def main(options: BenchOptions) -> int:
    """``hqp bench``: the measurements, the files and the printed report."""
    out = Path(options.out)
    record = run_benchmark(options)
    files = write_outputs(record, out, options.plots)
    print(format_report(record))
    print("wrote " + ", ".join(str(f) for f in files))
    return 0


def parse_list(text: str, cast=int) -> tuple:
    """'1,2,3' → (1, 2, 3)."""
    try:
        return tuple(cast(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise BenchError(f"expected a comma-separated list, got {text!r}") from None
