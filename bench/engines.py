"""The cascade's QP engines side by side in closed loop: each shipped scenario (or those named)
run whole in MuJoCo with the cascade on the compiled tick, once per engine
(``controller.qp.engine``: ``proxsuite``, the default, and ``active_set``): the tick's own time
inside C++ (median, p99, worst), the level QPs solved, the ticks with a level left unsolved,
and the largest difference of τ_c from the default engine's run (``hqp.apps.bench.engines``,
the closed-loop rows of ``hqp bench``).

Prints the table with the machine and the versions, and writes ``engines.csv`` next to the
output it is given. Run:

    python bench/engines.py [--out DIR] [--configs paper,torque_limited,lateral]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import hqp
from hqp.apps.bench.engines import engine_lines, engine_runs
from hqp.apps.bench.report import machine, versions, write_rows
from hqp.apps.bench.settings import BenchOptions

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "bench" / "results"))
    parser.add_argument("--configs", default="paper,torque_limited,lateral",
                        help="names in configs/, comma-separated (all: every one)")  # fmt: skip
    args = parser.parse_args()
    names = args.configs.split(",")
    if names == ["all"]:
        names = sorted(p.stem for p in (ROOT / "configs").glob("*.yaml"))
    m = machine()
    print(f"machine: {m['cpu']}, {m['cores']} cores; load average {m['load_average']}")
    print(f"versions: {versions()}")
    rows = []
    for name in names:
        scenario = hqp.load_scenario(ROOT / "configs" / f"{name}.yaml")
        ticks = round(scenario.simulation.duration / scenario.simulation.control_period)
        result = engine_runs(scenario, BenchOptions(ticks=ticks, warmup=0))
        print(f"\n{name} ({scenario.simulation.duration:g} s, {ticks} ticks)", end="")
        print("\n".join(engine_lines(result)))
        rows += [{"scenario": name, "engine": engine, **entry} for engine, entry in result.items()]
    print(f"\nwrote {write_rows(rows, Path(args.out) / 'engines.csv')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
