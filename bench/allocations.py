"""Heap allocations per tick: the compiled tick's own in closed loop, on each shipped scenario with
each QP engine, and ProxSuite's per call on the cascade's level QPs with each of its dense
backends (whether one avoids them).

The counter (bench/cpp/alloc_counter.c) is built here with the C compiler and preloaded into a
second Python process (LD_PRELOAD); hqp._core switches it on around the C++ tick only, so that
no allocation of Python's is counted. ProxSuite's calls are counted from Python, around each
call, less what an empty counted section gives (its baseline, printed).

Prints the tables with the machine and the versions and writes ``allocations.csv`` and
``proxsuite_allocations.csv`` to the output folder. Run:

    python bench/allocations.py [--configs all] [--seconds S] [--out DIR]
"""

from __future__ import annotations

import argparse
import ctypes
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
COUNTER = ROOT / "bench" / "cpp" / "alloc_counter.c"
ENGINES = ("proxsuite", "active_set")
_CHILD = "HQP_ALLOCATIONS_CHILD"


def build_counter(out: Path) -> Path:
    """The counter's shared library, built with the system's C compiler."""
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if cc is None:
        raise SystemExit("bench/allocations.py needs a C compiler (cc or gcc)")
    library = out / "alloc_counter.so"
    command = [cc, "-O2", "-shared", "-fPIC", str(COUNTER), "-o", str(library)]
    subprocess.run(command, check=True)
    return library


class _Counter:
    """The preloaded counter's two functions, from this process."""

    def __init__(self) -> None:
        this = ctypes.CDLL(None)
        try:
            self.count, self.read = this.hqp_allocations_count, this.hqp_allocations_read
        except AttributeError:
            raise SystemExit("the allocation counter is not preloaded") from None
        self.count.argtypes, self.read.restype = [ctypes.c_int], ctypes.c_long
        libc = this  # (the global lookup: the preloaded malloc, as every library reaches it)
        libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
        libc.free.argtypes = [ctypes.c_void_p]
        self.read()
        self.count(1)
        pointer = libc.malloc(64)
        self.count(0)
        libc.free(pointer)
        self.self_test = int(self.read())  # (1: it counts one known malloc)
        self.count(1)
        self.count(0)
        self.baseline = int(self.read())  # an empty counted section from Python


class _CountingTick:
    """The compiled tick with its allocations of each step read after it (``counts``)."""

    def __init__(self, tick, counter: _Counter, counts: list[int]) -> None:
        self._tick, self._counter, self._counts = tick, counter, counts

    def step(self, *args):
        self._counter.read()
        code = self._tick.step(*args)
        self._counts.append(int(self._counter.read()))
        return code

    def __getattr__(self, name):
        return getattr(self._tick, name)


def closed_loop(name: str, engine: str, seconds: float | None, counter: _Counter) -> dict:
    """One whole closed-loop run of configs/``name``.yaml on the compiled tick with ``engine``:
    the tick's allocations per tick."""
    import hqp
    from hqp.apps.cli_commands import with_overrides
    from hqp.runtime import compiled
    from hqp.sim.run import simulate

    scenario = with_overrides(hqp.load_scenario(ROOT / "configs" / f"{name}.yaml"), "compiled",
                              engine)  # fmt: skip
    counts: list[int] = []
    original = compiled.CompiledTick.__init__

    def counted_init(self, *args, **kwargs):
        original(self, *args, **kwargs)
        self.tick = _CountingTick(self.tick, counter, counts)

    compiled.CompiledTick.__init__ = counted_init
    try:
        result = simulate(scenario, duration=seconds)
    finally:
        compiled.CompiledTick.__init__ = original
    after = np.array(counts[1:], dtype=int)
    return {
        "scenario": name,
        "solver": scenario.controller.solver,
        "engine": engine if scenario.controller.solver == "cascade_qp" else "-",
        "ticks": len(counts),
        # (the levels whose record has iterations: a QP, not the closed form)
        "qp_levels_solved": int(np.count_nonzero(result.log["iterations"])),
        "first_tick": counts[0] if counts else 0,
        "ticks_with_allocations": int(np.count_nonzero(after)),
        "per_tick_mean": float(after.mean()) if after.size else 0.0,
        "per_tick_max": int(after.max()) if after.size else 0,
        "total_after_first": int(after.sum()),
    }


def proxsuite_calls(name: str, ticks: int | None, counter: _Counter) -> list[dict]:
    """ProxSuite's allocations per call on the level QPs the cascade needed at ``ticks`` closed-
    loop states of configs/``name``.yaml, for each dense backend: cold (``init`` + ``solve``)
    and warm (``update`` + ``solve``) from the previous tick's result."""
    from proxsuite import proxqp

    from hqp.solvers.proxsuite_levels import ProxSuiteSettings, proxsuite_args, proxsuite_qp

    levels = _level_qps(name, ticks)
    rows = []
    backends = {"PrimalLDLT": proxqp.dense.DenseBackend.PrimalLDLT,
                "PrimalDualLDLT": proxqp.dense.DenseBackend.PrimalDualLDLT}  # fmt: skip
    for label, backend in backends.items():
        counts: dict[str, list[int]] = {
            "init": [],
            "cold solve": [],
            "update": [],
            "warm solve": [],
        }
        objects: dict[tuple, object] = {}
        for i, qp, eps in levels:
            shape = (i, qp.n_var, qp.A.shape[0], qp.n_in, qp.box_lower is not None)
            warm = shape in objects
            obj = objects.get(shape) or proxsuite_qp(*shape[1:], ProxSuiteSettings(backend=backend))
            objects[shape] = obj
            obj.settings.eps_abs, obj.settings.max_iter = eps, 100
            args = proxsuite_args(qp)
            if warm:
                obj.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
                _counted(counts["update"], counter, obj.update, *args)
                _counted(counts["warm solve"], counter, obj.solve)
            obj.settings.initial_guess = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
            obj.cleanup()
            _counted(counts["init"], counter, obj.init, *args)
            _counted(counts["cold solve"], counter, obj.solve)
        for call, values in counts.items():
            v = np.array(values or [0])
            rows.append({"scenario": name, "backend": label, "call": call, "calls": len(values),
                         "median": float(np.median(v)), "max": int(v.max()),
                         "calls_with_allocations": int(np.count_nonzero(v))})  # fmt: skip
    return rows


def _counted(into: list[int], counter: _Counter, call, *args) -> None:
    counter.read()
    counter.count(1)
    call(*args)
    counter.count(0)
    into.append(max(int(counter.read()) - counter.baseline, 0))


def _level_qps(name: str, ticks: int | None) -> list:
    """(level, LevelQP, eps) of every level the Python cascade needed a QP for (its closed
    form missed a limit) at the first ``ticks`` closed-loop states of the scenario."""
    import hqp
    from hqp.apps.bench.ticks import record_states, replay

    scenario = hqp.load_scenario(ROOT / "configs" / f"{name}.yaml")
    sim = scenario.simulation
    ticks = ticks or round(sim.duration / sim.control_period)
    rec = record_states(scenario, ticks)
    controller = hqp.build_controller(scenario, "cascade_qp", backend="python")
    captured = []

    def record(i, problem, delta):
        if not problem.free_is_feasible():
            captured.append((i, problem.qp(), 1e-10 * problem.scale))

    controller.solver.recorder = record
    replay(controller, rec, ticks, lambda k, out: None)
    return captured


def child(args) -> int:
    from hqp.apps.bench.report import machine, versions, write_rows

    counter = _Counter()
    m = machine()
    print(f"machine: {m['cpu']}, {m['cores']} cores; versions: {versions()}")
    print(f"counter: {counter.self_test} counted for one malloc; an empty section from Python: "
          f"{counter.baseline}")  # fmt: skip
    names = _names(args.configs)
    rows = []
    head = "scenario           solver      engine      ticks  QP levels  first  ticks>0  mean   max"
    print(f"\nthe compiled tick's heap allocations per tick, closed loop\n{head}")
    for name in names:
        for engine in ENGINES:
            row = closed_loop(name, engine, args.seconds, counter)
            if row["engine"] == "-" and engine != ENGINES[0]:
                continue
            rows.append(row)
            print(f"{name:18s} {row['solver']:11s} {row['engine']:10s} {row['ticks']:6d} "
                  f"{row['qp_levels_solved']:10d} {row['first_tick']:6d} "
                  f"{row['ticks_with_allocations']:8d} {row['per_tick_mean']:5.2f} "
                  f"{row['per_tick_max']:5d}")  # fmt: skip
    out = Path(args.out)
    print(f"wrote {write_rows(rows, out / 'allocations.csv')}")
    calls = []
    print("\nProxSuite's allocations per call on the cascade's level QPs (median / max, calls)")
    for name in args.proxsuite_configs.split(","):
        for row in proxsuite_calls(name, args.proxsuite_ticks, counter):
            calls.append(row)
            print(f"{name:18s} {row['backend']:15s} {row['call']:11s} {row['median']:6.0f} / "
                  f"{row['max']:4d}  ({row['calls']} calls, {row['calls_with_allocations']} "
                  "allocating)")  # fmt: skip
    print(f"wrote {write_rows(calls, out / 'proxsuite_allocations.csv')}")
    return 0


def _names(configs: str) -> list[str]:
    if configs == "all":
        return sorted(p.stem for p in (ROOT / "configs").glob("*.yaml"))
    return configs.split(",")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "bench" / "results" / "engines"))
    parser.add_argument("--configs", default="all", help="names in configs/ (all: every one)")
    parser.add_argument(
        "--seconds",
        type=float,
        default=None,
        help="simulated seconds per run (default: each file's duration)",
    )
    parser.add_argument("--proxsuite-configs", default="torque_limited,virtual_fixture")
    parser.add_argument("--proxsuite-ticks", type=int, default=None,
                        help="closed-loop ticks whose level QPs are counted (default: the file's "
                        "whole run)")  # fmt: skip
    args = parser.parse_args()
    if os.environ.get(_CHILD):
        return child(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    library = build_counter(out if os.access(out, os.W_OK) else Path("."))
    env = {**os.environ, _CHILD: "1", "LD_PRELOAD": str(library)}
    done = subprocess.run([sys.executable, __file__, *sys.argv[1:]], env=env)
    library.unlink(missing_ok=True)
    return done.returncode


if __name__ == "__main__":
    raise SystemExit(main())
