"""Both solvers on the same scenario in MuJoCo: their largest differences and overlaid figures."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hqp.apps.outdir import write_outputs
from hqp.config.scenario import Scenario
from hqp.core.files import discard, write_json
from hqp.sim.run import FrameSink, RunResult, simulate
from hqp.solvers.registry import SOLVERS

#: the paper's projector and the cascaded QP: the first two solvers of the registry
SOLVER_PAIR = tuple(SOLVERS)[:2]


def _max_abs_diff(a: np.ndarray, b: np.ndarray) -> float | None:
    n = min(len(a), len(b))
    if n == 0:
        return None
    d = np.abs(a[:n] - b[:n])
    d = d[np.isfinite(d)]
    return float(d.max()) if d.size else None


def compare(
    scenario: Scenario,
    duration: float | None = None,
    progress: bool = False,
    sinks: dict[str, FrameSink] | None = None,
) -> tuple[dict, dict[str, RunResult]]:
    """Run the projector and the cascade on ``scenario``; returns (compare.json data, runs).
    ``sinks`` watch the runs, by solver name (a video of each: ``hqp.viz.render.Recorder``). A
    KeyboardInterrupt during a run stops the comparison (raised again once the run has
    stopped): the next solver does not start."""
    sinks = sinks or {}
    runs = {}
    for name in SOLVER_PAIR:
        runs[name] = simulate(
            scenario, solver=name, duration=duration, progress=progress, sink=sinks.get(name)
        )
        if runs[name].interrupted:
            raise KeyboardInterrupt
    a, b = (runs[name].log for name in SOLVER_PAIR)
    tip_a = np.linalg.norm(a["tooltip_ref"] - a["tooltip"], axis=1)
    tip_b = np.linalg.norm(b["tooltip_ref"] - b["tooltip"], axis=1)
    report = {
        "scenario": scenario.name,
        "solvers": list(SOLVER_PAIR),
        "qp_engine": scenario.controller.qp.engine,  # (what solved the cascade's level QPs)
        "ticks_compared": int(min(len(a["t"]), len(b["t"]))),
        "tau_max_abs_diff_nm": _max_abs_diff(a["tau_c"], b["tau_c"]),
        "q_max_abs_diff_rad": _max_abs_diff(a["q"], b["q"]),
        "rcm_distance_max_abs_diff_m": _max_abs_diff(a["rcm_distance"], b["rcm_distance"]),
        "tooltip_max_abs_diff_m": _max_abs_diff(a["tooltip"], b["tooltip"]),
        "tooltip_error_max_abs_diff_m": _max_abs_diff(tip_a, tip_b),
        **{name: runs[name].summary for name in SOLVER_PAIR},
    }
    return report, runs


def write_compare(report: dict, runs: dict[str, RunResult], out: Path) -> list[str]:
    """Each solver's outputs in a subfolder, the overlaid paper figures and compare.json, in
    that order, each whole or absent (``hqp.apps.outdir``: compare.json is the last, an earlier
    one removed first); the names written in ``out`` itself."""
    out.mkdir(parents=True, exist_ok=True)
    discard(out / "compare.json")
    for name, result in runs.items():
        write_outputs(result, out / name, figures=False)
    from hqp.viz.plots import paper_figures

    first, second = (runs[name] for name in SOLVER_PAIR)
    figures = paper_figures(first, out, others=[second])
    write_json(out / "compare.json", report)
    return ["compare.json", *figures]
