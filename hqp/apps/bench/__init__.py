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

from datetime import datetime, timezone
from pathlib import Path

from hqp.apps.bench.engines import engine_runs
from hqp.apps.bench.levelqp import capture_level_qps
from hqp.apps.bench.report import format_report, git_commit, machine, versions, write_outputs
from hqp.apps.bench.scaling import scaling
from hqp.apps.bench.settings import (
    BACKEND_SETTINGS,
    BenchError,
    BenchOptions,
    progress,
)
from hqp.apps.bench.shootout import installed_backends, qp_shootout
from hqp.apps.bench.ticks import library_times, record_states, time_stats
from hqp.apps.bench.timed import time_ticks
from hqp.apps.outdir import prepare_out
from hqp.config.build import build_controller
from hqp.config.scenario import load_scenario
from hqp.sim.run import check_log_memory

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
    if options.qp_engine is not None:
        qp = scenario.controller.qp.model_copy(update={"engine": options.qp_engine})
        cc = scenario.controller.model_copy(update={"qp": qp})
        scenario = scenario.model_copy(update={"controller": cc})
    n_ticks = options.warmup + options.ticks
    recording = scenario.simulation.model_copy(
        update={"duration": n_ticks * scenario.simulation.control_period}
    )
    check_log_memory(
        scenario.model_copy(update={"simulation": recording}), str(config), "--warmup + --ticks"
    )
    installed = installed_backends()
    backends = list(options.backends) if options.backends is not None else installed
    missing = [b for b in backends if b not in installed]
    if missing:
        raise BenchError(f"backends not installed: {missing}; installed: {installed}")
    out = Path(options.out)  # checked before anything runs (written by ``main``)
    if prepare_out(out, "bench.json"):
        progress(f"overwriting the earlier record in {out}/")
    absent = [b for b in BACKEND_SETTINGS if b not in installed]
    if options.backends is None and absent:
        progress(
            f"QP shootout over the installed backends only; not installed: {', '.join(absent)} "
            "(pip install 'hqp[bench]' for all of them)"
        )
    progress(f"recording {n_ticks} closed-loop ticks of {scenario.name}")
    rec = record_states(scenario, n_ticks)
    record: dict = {
        "scenario": scenario.name,
        "config": str(config),
        "recorded_with": rec.solver,
        "ticks": options.ticks,
        "warmup": options.warmup,
        "date_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "git_commit": git_commit(),
        "machine": machine(),
        "versions": versions(),
        "stack": [f"{t.name} ({t.type})" for t in scenario.controller.stack],
    }
    record["tick_stages"] = time_ticks(record, scenario, rec, options)
    python_projector = build_controller(scenario, "projector", backend="python")
    lib = library_times(python_projector, rec, options.warmup, options.ticks)
    record["update_pinocchio_us_median"] = time_stats(lib["pinocchio"])["median"]
    record["update_coal_us_median"] = (
        time_stats(lib["coal"])["median"] if lib["coal"] is not None else None
    )

    shootout = _shootout(scenario, rec, options, backends)
    shootout["backends_not_installed"] = absent
    record["qp"] = shootout
    record["fastest_correct_backend"] = shootout["fastest_correct"]
    record["engines"] = engine_runs(scenario, options)
    record["scaling"] = scaling(scenario, rec, options)
    return record


def _shootout(scenario, rec, options: BenchOptions, backends: list[str]) -> dict:
    """The QP shootout over the cascade's level QPs of the recorded ticks (or why not)."""
    progress(f"capturing the cascade's level QPs of {options.ticks} ticks")
    python_cascade = build_controller(scenario, "cascade_qp", backend="python")
    qps, skipped = capture_level_qps(python_cascade, rec, options.warmup, options.ticks)
    if qps:
        progress(f"QP shootout: {len(qps)} QPs, ProxSuite API + {', '.join(backends)}")
        shootout = qp_shootout(qps, backends)
    else:  # (joint limits or fixtures put inequality rows on every level)
        reason = "no level QP with only a box and equalities (the shoot-out covers those only)"
        progress(f"QP shootout skipped: {reason}")
        shootout = {"skipped": reason, "backends": {}, "fastest_correct": None}
    shootout["skipped_ticks"] = skipped
    return shootout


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
