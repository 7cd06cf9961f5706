"""The compiled cascade's worst case: every shipped scenario's controller (the cascade, compiled),
with each QP engine (``controller.qp.engine``: ProxSuite, the dual active-set method), at 30,000
valid states in five kinds of sequence, 6,000 each:

- ``random``: q uniform in the joint ranges, |q̇| up to the velocity limits, t over the run;
- ``singular``: random states with the wrist (joint 6 = 0) or the elbow (joint 4 = 0) straight
  and joint 2 = 0, or as near as the joint's range allows;
- ``limits``: random states with two to four joints at the ends of their ranges;
- ``start``: the scenario's initial state (D = 0 where the tool starts at the trocar),
  perturbed by up to 0.05 rad and 0.5 rad/s;
- ``jumps``: alternating between two fixed random states every tick (each tick a jump for the
  warm starts).

Times are the C++ tick's own (the sum of its stages, timed inside C++: what a 1 kHz loop in C++
would see) and, beside them, the call from Python (``Controller.compute``: the tick plus the
Python wrapper and the level messages). A shared machine's scheduler adds its own stalls to any
single tick (the steal time of a virtual machine: up to milliseconds); so the 20 slowest states
of each kind are timed again, five times each from the state before them, and the slowest of
their best times is reported as ``retimed_worst_us``: the worst the tick itself costs.

Prints a table per scenario (median, p99, p99.9 and worst tick [us]; ticks with a level left
unsolved) and writes ``worst_case.csv`` next to the output it is given. Run:

    python bench/worst_case.py [--out DIR] [--states N] [--engines proxsuite,active_set]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import hqp
from hqp.apps.bench.report import machine, versions, write_rows
from hqp.apps.cli_commands import with_overrides
from hqp.config.build import build_controller, build_robot, initial_state
from hqp.solvers.cascade import QP_ENGINES

ROOT = Path(__file__).resolve().parents[1]
KINDS = ("random", "singular", "limits", "start", "jumps")
#: how many of each kind's slowest states are timed again (module docstring)
RETIMED = 20


def states(kind: str, robot, scenario, rng: np.random.Generator, count: int):
    """(t, q, q̇) of one kind of sequence (module docstring)."""
    lo, hi, vmax = robot.q_lower, robot.q_upper, robot.velocity_limits
    n = robot.nq
    inside = 0.999  # (the measurement check refuses a state beyond the ranges)
    fixed = [rng.uniform(lo, hi), rng.uniform(lo, hi)]
    q0, _ = initial_state(scenario)
    for k in range(count):
        t = float(rng.uniform(0.0, scenario.simulation.duration))
        q = rng.uniform(lo, hi)
        v = rng.uniform(-inside, inside, n) * vmax
        if kind == "singular":
            q[1] = 0.0
            q[5 if k % 2 else 3] = 0.0
            # (as near as the range allows: the Panda's elbow cannot straighten)
            q = np.clip(q, lo + 1e-3 * (hi - lo), hi - 1e-3 * (hi - lo))
        elif kind == "limits":
            for j in rng.choice(n, size=rng.integers(2, 5), replace=False):
                q[j] = inside * (hi[j] if rng.random() < 0.5 else lo[j])
        elif kind == "start":
            q = np.clip(q0 + rng.uniform(-0.05, 0.05, n), lo, hi)
            v = rng.uniform(-0.5, 0.5, n)
        elif kind == "jumps":
            q = fixed[k % 2]
        yield t, q, v


def measure(path: Path, count: int, seed: int, engine: str) -> list[dict]:
    scenario = with_overrides(hqp.load_scenario(path), None, engine)
    robot = build_robot(scenario.robot)
    rows = []
    for kind in KINDS:
        controller = build_controller(scenario, "cascade_qp", robot=robot, backend="compiled")
        if controller.backend != "compiled":
            raise SystemExit(f"{path.name}: the cascade does not run compiled here")
        rng = np.random.default_rng(seed)
        tau_ext = np.zeros(robot.nq)
        # (an observer on the reported torque gets the drives' echo: zeros, as at a first tick)
        external = controller.external
        inputs = (
            (tau_ext, np.zeros(robot.nq))
            if external and external.needs_reported_torque
            else (tau_ext,)
        )
        sequence = list(states(kind, robot, scenario, rng, count))
        tick, call, unsolved = np.empty(count), np.empty(count), 0
        for k, (t, q, v) in enumerate(sequence):
            start = time.perf_counter_ns()
            out = controller.compute(t, q, v, *inputs)
            call[k] = (time.perf_counter_ns() - start) / 1e3
            tick[k] = tick_us(controller)
            unsolved += not out.solution.solved
        retimed = 0.0
        for k in np.argsort(tick)[-RETIMED:]:
            best = np.inf
            for _ in range(5):
                if k:  # (from the state before it, as in the sequence)
                    controller.compute(*sequence[k - 1], *inputs)
                controller.compute(*sequence[k], *inputs)
                best = min(best, tick_us(controller))
            retimed = max(retimed, best)
        rows.append({
            "scenario": scenario.name, "engine": engine, "kind": kind, "states": count,
            "median_us": float(np.median(tick)), "p99_us": float(np.percentile(tick, 99)),
            "p999_us": float(np.percentile(tick, 99.9)), "worst_us": float(tick.max()),
            "retimed_worst_us": float(retimed), "call_median_us": float(np.median(call)),
            "call_worst_us": float(call.max()), "unsolved_ticks": unsolved,
        })  # fmt: skip
    return rows


def tick_us(controller) -> float:
    """The last tick's time inside C++ [us] (the sum of its stages)."""
    return float(sum(controller.compiled.tick.stage_ns)) / 1e3


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "bench" / "results"))
    parser.add_argument("--states", type=int, default=6000, help="per kind of sequence")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--engines", default=",".join(QP_ENGINES), help="QP engines, in order")
    parser.add_argument("--configs", default="*",
                        help="names (globs) of configs/, comma-separated")  # fmt: skip
    args = parser.parse_args()
    engines = [e for e in args.engines.split(",") if e]
    m = machine()
    print(f"machine: {m['cpu']}, {m['cores']} cores; load average {m['load_average']}")
    print(f"versions: {versions()}")
    print(
        f"{'scenario':<16}{'engine':<11}{'kind':<10}{'median':>8}{'p99':>8}{'p99.9':>8}{'worst':>8}"
        f"{'retimed':>9}{'call':>8}  unsolved   (tick inside C++ [us]; call: from Python)"
    )
    rows = []
    paths = {p for name in args.configs.split(",") for p in (ROOT / "configs").glob(f"{name}.yaml")}
    for path in sorted(paths):
        for row in (r for e in engines for r in measure(path, args.states, args.seed, e)):
            rows.append(row)
            print(
                f"{row['scenario']:<16}{row['engine']:<11}{row['kind']:<10}{row['median_us']:>8.1f}"
                f"{row['p99_us']:>8.1f}{row['p999_us']:>8.1f}{row['worst_us']:>8.1f}"
                f"{row['retimed_worst_us']:>9.1f}{row['call_median_us']:>8.1f}"
                f"  {row['unsolved_ticks']}"
            )
    print(f"wrote {write_rows(rows, Path(args.out) / 'worst_case.csv')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
