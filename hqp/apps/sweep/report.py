"""A sweep's table, its summary and its plot: ``sweep.csv``, ``sweep_summary.json``, ``sweep.png``.

The summary's shares are of the runs that finished (all those asked for, unless the sweep was
interrupted: then ``not_run`` counts the others, which count as neither stable nor unstable),
its statistics (median, p95, max) of the stable runs only: an unstable run's numbers stop where
it stopped.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hqp.core.files import discard, write_atomically, write_json

if TYPE_CHECKING:  # (the runner imports this module)
    from hqp.apps.sweep.runner import SweepResult

#: default bound on the RCM distance D [m] whose share the summary reports
RCM_THRESHOLD = 1e-3

#: summary.json entries copied into the table, and their column names
METRICS = {
    "rcm_distance_max_m": "rcm_distance_max_m",
    "rcm_distance_max_collision_m": "rcm_distance_max_collision_m",
    "tooltip_error_max_m": "tooltip_error_max_m",
    "tooltip_error_rms_m": "tooltip_error_rms_m",
    "posture_deflection_max_deg": "posture_deflection_max_deg",
    "posture_recovery_error_deg": "posture_recovery_error_deg",
    "collision_external_torque_peak_nm": "collision_external_torque_peak_nm",
    "torque_saturation_fraction": "torque_saturation_fraction",
    "solver_failures": "solver_failures",
    "tau_c_peak_nm": "tau_c_peak_nm",
    "joint_limit_excess_max_deg": "joint_limit_excess_max_deg",
    "joint_limit_margin_min_deg": "joint_limit_margin_min_deg",
    "joint_limit_margin_min_joint": "joint_limit_margin_min_joint",
    "joint_velocity_ratio_max": "joint_velocity_ratio_max",
    "joint_velocity_ratio_joint": "joint_velocity_ratio_joint",
    "fixture_penetration_max_m": "fixture_penetration_max_m",
    "simulated_s": "simulated_s",
    "wall_time_s": "wall_time_s",
}


def _stats(values: Iterable) -> dict | None:
    """Median, p95, max and count of the finite values (None and NaN left out); None if none."""
    x = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if not x.size:
        return None
    return {
        "median": float(np.median(x)),
        "p95": float(np.percentile(x, 95)),
        "max": float(np.max(x)),
        "count": int(x.size),
    }


def summarize_sweep(rows: Sequence[dict], runs: int, threshold_m: float = RCM_THRESHOLD) -> dict:
    """Shares and statistics over the runs. Shares are of the runs that finished (``rows``; of
    the ``runs`` asked for, the others are ``not_run``); statistics (median, p95, max) are over
    the stable runs (an unstable run's numbers stop at its end)."""
    finished = len(rows)
    stable = [r for r in rows if r["stable"]]
    within = [
        r
        for r in stable
        if r["rcm_distance_max_m"] is not None and r["rcm_distance_max_m"] <= threshold_m
    ]
    # ... and no joint beyond its range nor its velocity limit (the data sheet's)
    in_range = [
        r
        for r in within
        if (r.get("joint_limit_excess_max_deg") or 0.0) == 0.0
        and (r.get("joint_velocity_ratio_max") or 0.0) <= 1.0
    ]
    return {
        "runs": runs,
        "finished": finished,
        "not_run": runs - finished,
        "stable": len(stable),
        "unstable": len(rows) - len(stable),
        "errors": sum(bool(r.get("error")) for r in rows),
        "rcm_threshold_m": threshold_m,
        "within_threshold_and_stable": len(within),
        "share_within_threshold_and_stable": _share(within, finished),
        "share_stable": _share(stable, finished),
        "within_threshold_stable_and_in_range": len(in_range),
        "share_within_threshold_stable_and_in_range": _share(in_range, finished),
        "joint_limit_excess_max_deg": _stats(r.get("joint_limit_excess_max_deg") for r in stable),
        "joint_velocity_ratio_max": _stats(r.get("joint_velocity_ratio_max") for r in stable),
        "rcm_distance_max_m": _stats(r["rcm_distance_max_m"] for r in stable),
        "rcm_distance_max_collision_m": _stats(r["rcm_distance_max_collision_m"] for r in stable),
        "tooltip_error_max_m": _stats(r["tooltip_error_max_m"] for r in stable),
        "tooltip_error_rms_m": _stats(r["tooltip_error_rms_m"] for r in stable),
        "posture_recovery_error_deg": _stats(r["posture_recovery_error_deg"] for r in stable),
        "solver_failures": int(sum(r["solver_failures"] or 0 for r in rows)),
        "unstable_runs": [
            {"run": r["run"], "stop_reason": r["stop_reason"]} for r in rows if not r["stable"]
        ],
        # every run outside the last share, and why (a stop's reason, else what it missed)
        "failed_runs": [
            {"run": r["run"], "why": why} for r in rows if (why := _why(r, threshold_m))
        ],
    }


def _why(row: dict, threshold_m: float) -> str:
    """Why a run is outside the share of stable runs with D within ``threshold_m`` and every
    joint in range and within its speed ("" where it is inside)."""
    if not row["stable"]:
        return row["stop_reason"] or "unstable"
    reasons = []
    D = row["rcm_distance_max_m"]
    if D is None or D > threshold_m:
        reasons.append("D unknown" if D is None else f"D {1e3 * D:.3g} mm")
    joint = row.get("joint_limit_margin_min_joint") or "a joint"
    if (row.get("joint_limit_excess_max_deg") or 0.0) > 0.0:
        reasons.append(f"{joint} {row['joint_limit_excess_max_deg']:.2g} deg beyond its range")
    ratio = row.get("joint_velocity_ratio_max") or 0.0
    if ratio > 1.0:
        joint = row.get("joint_velocity_ratio_joint") or "a joint"
        reasons.append(f"{joint} at {ratio:.3g} x its velocity limit")
    return ", ".join(reasons)


def _share(subset: Sequence, finished: int) -> float | None:
    """``len(subset)`` as a share of the ``finished`` runs; None if none finished."""
    return len(subset) / finished if finished else None


def _percent(share: float | None) -> str:
    return "-" if share is None else f"{100 * share:.1f} %"


def format_sweep_summary(summary: dict) -> str:
    """The printed summary: counts, the share within the RCM bound, statistics in mm."""
    runs, finished = summary["runs"], summary["finished"]
    thr_mm = 1e3 * summary["rcm_threshold_m"]
    not_run = summary.get("not_run", runs - finished)
    of = f"{finished} finished" if not_run else f"{runs}"
    lines = [
        f"sweep of {summary.get('scenario', '?')} [{summary.get('solver', '?')}]: "
        f"{finished} of {runs} runs finished"
        + (
            f" (interrupted: {not_run} not run, left out of the counts below)"
            if summary.get("interrupted")
            else ""
        ),
        f"  stable: {summary['stable']} of {of} ({_percent(summary['share_stable'])})",
        f"  D <= {thr_mm:g} mm and stable: {summary['within_threshold_and_stable']} of {of} "
        f"({_percent(summary['share_within_threshold_and_stable'])})",
        f"  ... and every joint within its range and velocity limit: "
        f"{summary['within_threshold_stable_and_in_range']} of {of} "
        f"({_percent(summary['share_within_threshold_stable_and_in_range'])})",
    ]
    for key, label, scale, unit in (
        ("rcm_distance_max_m", "D max", 1e3, "mm"),
        ("rcm_distance_max_collision_m", "D max in collision", 1e3, "mm"),
        ("tooltip_error_max_m", "tool-tip error max", 1e3, "mm"),
        ("tooltip_error_rms_m", "tool-tip error rms", 1e3, "mm"),
        ("posture_recovery_error_deg", "posture recovery error", 1.0, "deg"),
        ("joint_limit_excess_max_deg", "beyond a joint's range", 1.0, "deg"),
        ("joint_velocity_ratio_max", "max |qdot| / its limit", 1.0, ""),
    ):
        s = summary.get(key)
        if s:
            lines.append(
                f"  {label:<24} median {scale * s['median']:.3g}, p95 {scale * s['p95']:.3g}, "
                f"max {scale * s['max']:.3g} {unit} (stable runs)"
            )
    lines.append(f"  solver failures (ticks): {summary['solver_failures']}")
    if summary["errors"]:
        lines.append(f"  runs that raised an error: {summary['errors']}")
    failed = summary.get("failed_runs", [])
    for r in failed[:10]:
        lines.append(f"  run {r['run']}: {r['why']}")
    if len(failed) > 10:
        lines.append(f"  ... and {len(failed) - 10} more runs outside the last share")
    return "\n".join(lines)


def write_sweep(result: SweepResult, out: Path, plot: bool = True) -> list[Path]:
    """sweep.csv, (``plot``) sweep.png and sweep_summary.json in ``out``, in that order, each
    whole or absent (the summary last, an earlier one removed first: ``hqp.apps.outdir``); the
    paths written (the table, the summary, the plot)."""
    out.mkdir(parents=True, exist_ok=True)
    columns = ["run", "stable", "stop_reason", *METRICS.values(), "error", *result.parameters]
    paths = [out / "sweep.csv", out / "sweep_summary.json"]
    discard(paths[1])

    def table(path: Path) -> None:
        with path.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
            writer.writeheader()
            for row in result.rows:
                writer.writerow({k: "" if row.get(k) is None else row.get(k) for k in columns})

    write_atomically(paths[0], table)
    if plot and result.rows:  # (nothing to plot when no run finished)
        paths.append(out / "sweep.png")
        plot_sweep(result, paths[-1])
    write_json(paths[1], result.summary)
    return paths


def plot_sweep(result: SweepResult, path: Path) -> None:
    """``sweep_figure`` of the sweep, saved as ``path`` (whole or absent)."""
    import matplotlib.pyplot as plt

    fig = sweep_figure(result)
    try:
        write_atomically(path, lambda tmp: fig.savefig(tmp, dpi=120))
    finally:
        plt.close(fig)


def sweep_figure(result: SweepResult):
    """D max and the tool-tip error over the runs (unstable runs marked, the RCM bound drawn
    and kept in view), and a strip of each run's outcome, every part labelled; the runs on
    the x axis are integers. The matplotlib Figure (the caller closes it)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows, summary = result.rows, result.summary
    run = np.array([r["run"] for r in rows], dtype=int)
    stable = np.array([bool(r["stable"]) for r in rows], dtype=bool)

    def column(key: str, scale: float) -> np.ndarray:
        return np.array([np.nan if r[key] is None else scale * r[key] for r in rows], dtype=float)

    D, tip = column("rcm_distance_max_m", 1e3), column("tooltip_error_max_m", 1e3)
    thr = 1e3 * summary["rcm_threshold_m"]
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True, height_ratios=[3, 3, 1],
                             layout="constrained")  # fmt: skip
    panels = ((axes[0], D, "D max [mm]", thr), (axes[1], tip, "tool-tip error max [mm]", 0.0))
    for ax, y, label, floor in panels:
        ax.plot(run[stable], y[stable], "o", ms=3, color="tab:blue", label="stable run")
        if np.any(~stable):
            ax.plot(run[~stable], y[~stable], "x", ms=5, color="tab:red", label="unstable run")
        finite = y[np.isfinite(y)]
        top = max(float(finite.max()) if finite.size else 0.0, floor)
        ax.set_ylim(0.0, 1.12 * top if top > 0 else 1.0)  # (the bound's line in view)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].axhline(thr, color="tab:red", lw=0.8, ls=":", label=f"{thr:g} mm (the bound)")
    for ax in axes[:2]:
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    _outcome_strip(axes[2], run, stable, D, thr)
    share = summary["share_within_threshold_and_stable"]
    fig.suptitle(  # (two lines: one would run past the figure's edge with the legends)
        f"{summary.get('scenario', '')} [{summary.get('solver', '?')}]: "
        f"{summary['finished']} of {summary['runs']} runs\n"
        f"{100 * summary['share_stable']:.0f} % stable, "
        f"{100 * share:.0f} % with D <= {thr:g} mm and stable"
    )
    return fig


def _outcome_strip(ax, run: np.ndarray, stable: np.ndarray, D: np.ndarray, thr: float) -> None:
    """The strip of ``sweep_figure``: each run's outcome (stable within the bound ``thr`` [mm]
    on D max [mm], stable beyond it, unstable) as a coloured bar at its number."""
    from matplotlib.patches import Patch
    from matplotlib.ticker import MaxNLocator

    within = stable & np.isfinite(D) & (D <= thr)
    outcomes = (
        (within, "tab:green", f"stable, D <= {thr:g} mm"),
        (stable & ~within, "tab:orange", f"stable, D > {thr:g} mm"),
        (~stable, "tab:red", "unstable"),
    )
    for mask, colour, _ in outcomes:
        if np.any(mask):
            ax.bar(run[mask], np.ones(int(mask.sum())), color=colour, width=1.0)
    ax.set_yticks([])
    ax.set_ylabel("outcome")
    ax.legend(
        handles=[Patch(color=c, label=text) for _, c, text in outcomes],
        fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
    )  # fmt: skip
    ax.set_xlabel("run (the variant's number, as in sweep.csv)")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    if run.size:
        ax.set_xlim(run.min() - 0.5, run.max() + 0.5)
