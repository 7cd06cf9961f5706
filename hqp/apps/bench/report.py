"""The record and what ``hqp bench`` writes: the versions and machine it names, ``bench.json``,
``bench.csv``, the plots (drawn by ``hqp.apps.bench.figures``) and the printed report."""

from __future__ import annotations

import csv
import math
import os
import platform
import subprocess
from collections.abc import Iterator, Sequence
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from hqp.apps.bench.engines import engine_lines
from hqp.apps.bench.figures import plot
from hqp.apps.bench.settings import PACKAGES, TIMED_SOLVERS
from hqp.core.files import write_atomically, write_json
from hqp.sim.run import cpu_model, machine_description

if TYPE_CHECKING:
    pass

_CSV_COLUMNS = [
    "section",
    "name",
    "x",
    "stage",
    "median_us",
    "p95_us",
    "max_us",
    "max_abs_error_nm",
    "failed",
    "correct",
]
_STAGES = ("total", "update", "tasks", "solve", "other")


def versions() -> dict[str, str | None]:
    found: dict[str, str | None] = {}
    for package in PACKAGES:
        try:
            found[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            found[package] = None
    found["pinocchio (module)"] = pin.__version__
    found["python"] = platform.python_version()
    return found


def machine() -> dict:
    cpu = cpu_model()
    try:
        load = os.getloadavg()
    except OSError:
        load = None
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "load_average": load,
        "description": machine_description(),
    }


def git_commit() -> str | None:
    root = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=5
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain"], cwd=root, capture_output=True, text=True, timeout=5
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return (commit + ("+dirty" if dirty else "")) or None


def _json_safe(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items() if not str(k).startswith("_")}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def write_rows(rows: list[dict], path: Path) -> Path:
    """``rows`` (dicts of the same keys) as a CSV table at ``path``, its folder made, whole or
    absent (``hqp.core.files``); the path."""
    path.parent.mkdir(parents=True, exist_ok=True)

    def table(tmp: Path) -> None:
        with tmp.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)

    return write_atomically(path, table)


def write_outputs(record: dict, out: Path, plots: bool = True) -> list[Path]:
    """bench.json, bench.csv and the plots in ``out``, each whole or absent; the files
    written."""
    out.mkdir(parents=True, exist_ok=True)
    files = [write_json(out / "bench.json", _json_safe(record))]

    def table(tmp: Path) -> None:
        with tmp.open("w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(_CSV_COLUMNS)
            writer.writerows(_tick_rows(record))
            writer.writerows(_qp_rows(record))
            writer.writerows(_scaling_rows(record))

    files.append(write_atomically(out / "bench.csv", table))
    if plots:
        files += plot(record, out)
    return files


def _tick_rows(record: dict) -> Iterator[list]:
    """bench.csv rows of the per-tick stage times (section ``tick``)."""
    for solver, entry in record["tick_stages"].items():
        for stage in _STAGES:
            s = entry[stage]
            yield [
                "tick",
                solver,
                "",
                stage,
                s["median"],
                s["p95"],
                s["max"],
                "",
                entry["solver_failures"],
                "",
            ]


def _qp_rows(record: dict) -> Iterator[list]:
    """bench.csv rows of the QP shootout (section ``qp``)."""
    for name, entry in record["qp"]["backends"].items():
        yield [
            "qp",
            name,
            "",
            "solve",
            entry.get("qp_solve_us_median", ""),
            entry.get("qp_solve_us_p95", ""),
            entry.get("qp_solve_us_max", ""),
            entry["qp_max_abs_error"],
            entry["failed"],
            entry["correct"],
        ]


def _scaling_rows(record: dict) -> Iterator[list]:
    """bench.csv rows of the scaling medians (sections ``scaling_levels``, ``scaling_joints``)."""
    for axis in ("levels", "joints"):
        for x, entry in record["scaling"][axis].items():
            for solver in TIMED_SOLVERS:
                for stage in _STAGES:
                    yield [
                        f"scaling_{axis}",
                        solver,
                        x,
                        stage,
                        entry[solver][stage],
                        "",
                        "",
                        "",
                        entry[solver].get("solver_failures", ""),
                        "",
                    ]


def format_report(record: dict) -> str:
    """The tables ``hqp bench`` prints."""
    m = record["machine"]
    lines = [
        f"hqp bench: {record['scenario']} ({record['config']}), {record['ticks']} ticks after "
        f"{record['warmup']} warm-up, states recorded with {record['recorded_with']}",
        f"machine: {m['cpu']}, {m['cores']} cores; load average {_load(m['load_average'])}",
        "",
        "per tick [us]             median      p95      max | medians: update  tasks  solve  other",
    ]
    for solver, e in record["tick_stages"].items():
        lines.append(
            f"{solver:<22}{e['total']['median']:>8.1f}{e['total']['p95']:>9.1f}{e['total']['max']:>9.0f}"
            f" |          {e['update']['median']:>6.1f} {e['tasks']['median']:>6.1f}"
            f" {e['solve']['median']:>6.1f} {e['other']['median']:>6.1f}"
        )
    for short in ("projector", "cascade"):
        if f"{short}_compiled_speedup" in record:
            lines.append(
                f"compiled {short}: {record[f'{short}_compiled_speedup']:.1f}x the Python tick's"
                " median"
            )
    if "cascade_tick_us_worst" in record:
        lines.append(
            f"compiled cascade tail: p99 {record['cascade_tick_us_p99']:.1f} us, p99.9 "
            f"{record['cascade_tick_us_p999']:.1f} us, "
            f"worst {record['cascade_tick_us_worst']:.1f} us"
        )
    if record.get("floor_us_median") is not None:
        lines.append(
            f"floor: Pinocchio's computeAllTerms from C++ {record['floor_us_median']:.2f} us "
            "(median, same states)"
        )
    coal_us = record["update_coal_us_median"]
    lines.append(
        f"in the update: Pinocchio {record['update_pinocchio_us_median']:.1f} us, Coal "
        + (f"{coal_us:.1f} us" if coal_us is not None else "-")
        + " (medians)"
    )
    qp = record["qp"]
    engines = engine_lines(record["engines"]) if "engines" in record else []
    if "skipped" in qp:
        lines += ["", f"QP shootout skipped: {qp['skipped']}"]
        return _scaling_lines(lines + engines, record)
    return _scaling_lines(lines + _qp_lines(qp) + engines, record)


def _qp_lines(qp: dict) -> list[str]:
    """The QP shootout's table of ``format_report``."""
    kinds = ", ".join(f"{v} {k}" for k, v in qp["reference_kinds"].items())
    lines = [
        "",
        f"QP shootout: {qp['qp_count']} level QPs ({qp['qps_with_active_bound']} with an active "
        f"bound); reference: {kinds}; rebuilt vs the cascade's δ: "
        f"{qp['capture_max_abs_diff_nm']:.1e} N m",
        "solver                            median us   p95 us   max abs err [N m]  failed  correct",
    ]
    for name, e in sorted(
        qp["backends"].items(), key=lambda item: item[1].get("qp_solve_us_median", math.inf)
    ):
        med = e.get("qp_solve_us_median")
        p95 = e.get("qp_solve_us_p95")
        lines.append(
            f"{name:<32}{(f'{med:10.1f}' if med is not None else '         -')}"
            f"{(f'{p95:9.1f}' if p95 is not None else '        -')}"
            f"{e['qp_max_abs_error']:>20.2e}{e['failed']:>8}  {'yes' if e['correct'] else 'no'}"
        )
    lines.append(
        f"fastest correct (max abs error < {qp['qp_tolerance_nm']:g} N m, no failure): "
        f"{qp['fastest_correct']}"
    )
    return lines


def _load(load: Sequence[float] | None) -> str:
    """The load average over 1, 5 and 15 min as text ("1.02, 0.87, 0.55 over 1, 5, 15 min")."""
    if not load:
        return "unknown"
    return ", ".join(f"{x:.2f}" for x in load) + " over 1, 5, 15 min"


def _scaling_lines(lines: list[str], record: dict) -> str:
    """The report's scaling section appended to ``lines``; the whole report."""
    sc = record["scaling"]
    lines += ["", f"scaling (tick medians [us], {sc['ticks']} ticks each)"]
    for axis in ("levels", "joints"):
        xs = sorted(sc[axis], key=float)
        head = f"{axis:<10}" + "".join(f"{x:>9}" for x in xs)
        lines.append(head + f"   exponent   us per {axis[:-1]}")
        for solver in TIMED_SOLVERS:
            slope = sc["exponents"].get(f"{solver}_total_vs_{axis}")
            linear = sc["linear_slopes"].get(f"{solver}_total_us_per_{axis[:-1]}")
            lines.append(
                f"{solver:<10}"
                + "".join(f"{sc[axis][x][solver]['total']:>9.1f}" for x in xs)
                + (f"   {slope:8.2f}   {linear:10.1f}" if slope is not None else "          -")
            )
    unsolved = [
        f"{axis} {x} {solver}: {entry[solver]['solver_failures']}"
        for axis in ("levels", "joints")
        for x, entry in sorted(sc[axis].items(), key=lambda item: float(item[0]))
        for solver in TIMED_SOLVERS
        if entry[solver].get("solver_failures")
    ]
    if unsolved:  # (a saturated top level or a failed one: those ticks time another problem)
        lines.append(
            f"ticks not solved in full (of {sc['ticks']}; their times are in the medians): "
            + ", ".join(unsolved)
        )
    return "\n".join(lines)
