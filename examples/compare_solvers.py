"""Compare the two solvers, the null-space projector and the cascade of QPs, on one scenario.

Each solver runs the scenario in MuJoCo (``simulate``); the table gives its largest RCM distance
D, its largest tool-tip error, the share of ticks whose torque hit the limits, and two times per
tick: the closed loop's (controller and MuJoCo) and the controller's alone, from the run's
logged states replayed through a fresh controller. The default scenario's torque limits bind
(a derated arm, a heavy collision at 3-4 s): there the solvers differ.

    python examples/compare_solvers.py                      # configs/torque_limited.yaml, 6 s
    python examples/compare_solvers.py configs/paper.yaml --duration 1
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import hqp
from hqp.sim.run import simulate

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def controller_time(scenario: hqp.Scenario, solver: str, log: dict) -> float:
    """The controller's own time per tick [s] on the logged measurements."""
    controller = hqp.build_controller(scenario, solver=solver)
    # each tick is given the torque applied over the period before it (as the run's was)
    applied = np.vstack([np.zeros_like(log["q"][:1]), log["tau_applied"][:-1]])
    rows = zip(log["t"], log["q"], log["qdot"], log["tau_ext"], applied, strict=True)
    start = time.perf_counter()
    for t, q, qdot, tau_ext, tau_applied in rows:
        controller.compute(t, q, qdot, tau_ext, tau_applied)
    return (time.perf_counter() - start) / max(len(log["t"]), 1)


def main(config: Path, duration: float | None) -> None:
    scenario = hqp.load_scenario(config)
    print(f"{scenario.name}: {scenario.description.strip()}")
    print(f"{'solver':<12}{'D max':>9}{'tip err max':>13}{'clipped':>9}{'loop':>10}"
          f"{'controller':>12}  stop")  # fmt: skip
    print(f"{'':<12}{'[mm]':>9}{'[mm]':>13}{'[%]':>9}{'[us/tick]':>10}{'[us/tick]':>12}")
    for solver in hqp.SOLVERS:
        result = simulate(scenario, solver=solver, duration=duration)
        s = result.summary
        loop = s["wall_time_s"] / max(s["ticks"], 1)
        alone = controller_time(scenario, solver, result.log)
        print(f"{solver:<12}{1e3 * s['rcm_distance_max_m']:9.3f}"
              f"{1e3 * s['tooltip_error_max_m']:13.3f}{100 * s['clipped_fraction']:9.1f}"
              f"{1e6 * loop:10.1f}{1e6 * alone:12.1f}  {result.stop_reason}")  # fmt: skip


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config", nargs="?", type=Path, default=CONFIGS / "torque_limited.yaml")
    parser.add_argument("--duration", type=float, help="simulated time [s] (default: the file's)")
    args = parser.parse_args()
    main(args.config, args.duration)
