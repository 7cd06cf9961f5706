"""A parameter sweep from Python: the RCM task's stiffness over a few values, one run each.

Each variant is the scenario's data (``Scenario.model_dump``) with the RCM's stiffness K_R
changed and its damping D_R scaled with sqrt(K_R) (the same damping ratio), validated like a
file (``hqp.parse_scenario``) and simulated; the runs go to local processes with ``--workers``.
The table gives each run's largest RCM distance D (over the run, before and during the
collision at 3-4 s) and its largest tool-tip error. (``hqp sweep`` is another sweep: random
variants of a scenario, for robustness.)

    python examples/gain_sweep.py                          # configs/paper.yaml, 6 s each
    python examples/gain_sweep.py --stiffness 250,1000 --duration 0.5 --workers 1
"""

from __future__ import annotations

import argparse
import math
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import hqp
from hqp.sim.run import simulate

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "paper.yaml"


def variant(scenario: hqp.Scenario, stiffness: float) -> hqp.Scenario:
    """``scenario`` with the RCM task's K_R = ``stiffness`` [N/m], D_R at the same ratio."""
    data = scenario.model_dump()
    rcm = next(task for task in data["controller"]["stack"] if task["type"] == "rcm")
    rcm["damping"] *= math.sqrt(stiffness / rcm["stiffness"])
    rcm["stiffness"] = stiffness
    return hqp.parse_scenario(data, f"{scenario.name}, K_R {stiffness:g}", CONFIG.parent)


def run(scenario: hqp.Scenario, duration: float | None) -> dict:
    """One run's summary (in a worker process: the scenario is pickled to it)."""
    return simulate(scenario, duration=duration).summary


def mm(x: float | None) -> str:
    return "-" if x is None else f"{1e3 * x:.3f}"  # (None: the run ended before the collision)


def main(stiffnesses: list[float], duration: float | None, workers: int) -> None:
    base = hqp.load_scenario(CONFIG)
    variants = [variant(base, k) for k in stiffnesses]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        summaries = list(pool.map(run, variants, [duration] * len(variants)))
    print(f"{'K_R [N/m]':>10}{'D max [mm]':>12}{'before':>9}{'during':>9}{'tip [mm]':>10}  stop")
    for k, s in zip(stiffnesses, summaries, strict=True):
        before, during = s["rcm_distance_max_before_collision_m"], s["rcm_distance_max_collision_m"]
        print(f"{k:10g}{mm(s['rcm_distance_max_m']):>12}{mm(before):>9}{mm(during):>9}"
              f"{mm(s['tooltip_error_max_m']):>10}  {s['stop_reason']}")  # fmt: skip


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stiffness", default="250,500,1000,2000", help="K_R values [N/m]")
    parser.add_argument("--duration", type=float, help="simulated time [s] (default: the file's)")
    parser.add_argument("--workers", type=int, default=2, help="local processes")
    args = parser.parse_args()
    main([float(k) for k in args.stiffness.split(",")], args.duration, args.workers)
