"""Read a run's log and plot the RCM distance D(t) and the tool tip's error to a PNG.

A run is either a folder written by ``hqp run`` (``log.npz``: arrays over the control ticks;
``summary.json``: the run's numbers) or a ``RunResult`` that ``simulate`` returns in Python,
which holds the same arrays (``result.log``) and numbers (``result.summary``). The figure
shades the scenario's collision windows. Headless: matplotlib's Agg backend, no display.

    hqp run configs/paper.yaml --out runs/paper && python examples/plot_run.py runs/paper
    python examples/plot_run.py --config configs/paper.yaml --duration 1 --png paper.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: before pyplot is imported
import matplotlib.pyplot as plt
import numpy as np

import hqp


def read_run(folder: Path) -> tuple[dict[str, np.ndarray], dict]:
    """The log's arrays and the summary of a run ``hqp run`` wrote in ``folder``."""
    with np.load(folder / "log.npz") as log:
        arrays = {key: log[key] for key in log.files}
    return arrays, json.loads((folder / "summary.json").read_text())


def plot(log: dict[str, np.ndarray], summary: dict, png: Path) -> None:
    t = log["t"]
    D = 1e3 * log["rcm_distance"]  # [mm]; NaN where the scene has no trocar
    tip_error = 1e3 * np.linalg.norm(log["tooltip_ref"] - log["tooltip"], axis=1)  # [mm]
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(8, 5), layout="constrained")
    top.plot(t, D)
    top.set_ylabel("RCM distance D [mm]")
    bottom.plot(t, tip_error, color="tab:orange")
    bottom.set(xlabel="t [s]", ylabel="tool tip error [mm]")
    for start, end in summary.get("collision_windows_s", []):
        for ax in (top, bottom):
            ax.axvspan(start, end, color="0.9", zorder=0)  # (the collision)
    fig.suptitle(f"{summary['scenario']} [{summary['solver']}]: {summary['stop_reason']}")
    fig.savefig(png, dpi=120)
    plt.close(fig)
    print(f"D max {np.nanmax(D):.3f} mm, tip error max {np.nanmax(tip_error):.3f} mm: wrote {png}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", nargs="?", type=Path, help="a folder `hqp run` wrote")
    parser.add_argument("--config", type=Path, help="or: simulate this scenario file first")
    parser.add_argument("--duration", type=float, help="with --config: simulated time [s]")
    parser.add_argument("--png", type=Path, help="the figure (default: RUN/d_and_tip.png, or ./)")
    args = parser.parse_args()
    if (args.run is None) == (args.config is None):
        parser.error("give a run folder or --config, one of them")
    if args.run is not None:
        log, summary = read_run(args.run)
    else:
        from hqp.sim.run import simulate

        result = simulate(hqp.load_scenario(args.config), duration=args.duration)
        log, summary = result.log, result.summary
    plot(log, summary, args.png or (args.run or Path()) / "d_and_tip.png")
