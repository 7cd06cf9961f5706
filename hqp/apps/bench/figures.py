"""The plots of ``hqp bench``: ``bench_ticks.png`` (the tick times and their stages),
``bench_qp.png`` (each QP solver's solve times) and ``bench_scaling.png`` (tick time against
levels and joints)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hqp.apps.bench.settings import QP_TOLERANCE, TIMED_SOLVERS
from hqp.core.files import write_atomically

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


def plot(record: dict, out: Path) -> list[Path]:
    """bench_ticks.png, bench_qp.png and bench_scaling.png in ``out``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    _tick_histogram(ax1, record)
    _stage_breakdown(ax2, record)
    files = [_save(fig, out / "bench_ticks.png")]

    if "skipped" not in record["qp"]:  # (no level QP the shoot-out covers)
        fig, ax = plt.subplots(figsize=(8, 4))
        _qp_solve_times(ax, record)
        files.append(_save(fig, out / "bench_qp.png"))

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, axis, label in zip(
        axes, ("levels", "joints"), ("levels (tasks)", "joints n"), strict=True
    ):
        _scaling_panel(ax, record, axis, label)
    axes[0].set_title(f"{record['scenario']}: levels")
    axes[1].set_title("synthetic serial arms: tip > RCM > posture")
    files.append(_save(fig, out / "bench_scaling.png"))
    return files


def _save(fig: Figure, path: Path) -> Path:
    """Lay out ``fig``, write it to ``path`` and close it."""
    import matplotlib.pyplot as plt

    try:
        fig.tight_layout()
        return write_atomically(path, lambda tmp: fig.savefig(tmp, dpi=120))
    finally:
        plt.close(fig)


def _tick_histogram(ax: Axes, record: dict) -> None:
    """Histogram of the tick times of each solver (log bins)."""
    for solver, ns in record["_tick_ns"].items():
        us = np.asarray(ns) / 1e3
        lo = max(float(us.min()), 1.0)
        hi = max(float(us.max()), 1.01 * lo)
        bins = np.geomspace(lo, hi, 80)
        # matplotlib's stub types bins as int | Sequence[float] | str, but hist takes any
        # array-like (an ndarray is no Sequence to mypy)
        ax.hist(us, bins=bins, histtype="step", label=solver)  # type: ignore[arg-type]
    ax.set(
        xscale="log",
        xlabel="tick [us]",
        ylabel="ticks",
        title=f"Controller.compute, {record['scenario']}",
    )
    from matplotlib import ticker

    ax.xaxis.set_minor_formatter(ticker.NullFormatter())
    ax.xaxis.set_major_formatter(ticker.ScalarFormatter())
    ax.legend(fontsize="small")


def _stage_breakdown(ax: Axes, record: dict) -> None:
    """Each stage's median per solver and backend, side by side (log scale: the compiled ticks
    are ten times shorter)."""
    names = list(record["tick_stages"])
    stages = ("update", "tasks", "solve", "other")
    width = 0.8 / len(names)
    for k, name in enumerate(names):
        values = [max(record["tick_stages"][name][stage]["median"], 1e-3) for stage in stages]
        offset = (k - (len(names) - 1) / 2) * width
        ax.bar(np.arange(len(stages)) + offset, values, width, label=name)
    ax.set_xticks(np.arange(len(stages)), stages)
    ax.set(yscale="log", ylabel="median [us]", title="stages (C++: timed inside the tick)")
    ax.legend(fontsize="small")


def _qp_solve_times(ax: Axes, record: dict) -> None:
    """Horizontal bars of the median level-QP solve time per solver, fastest first, green when
    correct, with the max error (and failures) written beside each."""
    entries = [(n, e) for n, e in record["qp"]["backends"].items() if "qp_solve_us_median" in e]
    entries.sort(key=lambda item: item[1]["qp_solve_us_median"])
    labels = [n for n, _ in entries]
    medians = [e["qp_solve_us_median"] for _, e in entries]
    colors = ["tab:green" if e["correct"] else "tab:red" for _, e in entries]
    ax.barh(labels, medians, color=colors)
    for i, (_, e) in enumerate(entries):
        err = e["qp_max_abs_error"]
        ax.text(
            medians[i],
            i,
            f"  err {err:.1e} N m" + ("" if not e["failed"] else f", {e['failed']} failed"),
            va="center",
            fontsize=8,
        )
    ax.set(
        xscale="log",
        xlabel="median solve time per level QP [us]",
        title=f"{record['qp']['qp_count']} level QPs of the cascade; "
        f"green: max error < {QP_TOLERANCE:g} N m",
    )
    ax.invert_yaxis()


def _scaling_panel(ax: Axes, record: dict, axis: str, label: str) -> None:
    """Tick medians of each solver against ``axis`` ("levels" or "joints"), log-log, with the
    fitted exponent in the legend."""
    from matplotlib import ticker

    fits = record["scaling"]["exponents"]
    xs = sorted(record["scaling"][axis], key=float)
    for solver in TIMED_SOLVERS:
        ys = [record["scaling"][axis][x][solver]["total"] for x in xs]
        slope = fits.get(f"{solver}_total_vs_{axis}")
        text = f"{solver} (∝ {axis}^{slope:.2f})" if slope is not None else solver
        ax.plot([float(x) for x in xs], ys, "o-", label=text)
    ax.set(xscale="log", yscale="log", xlabel=label, ylabel="tick median [us]")
    ax.xaxis.set_major_locator(ticker.FixedLocator([float(x) for x in xs]))
    ax.xaxis.set_major_formatter(ticker.ScalarFormatter())
    ax.xaxis.set_minor_locator(ticker.NullLocator())
    ax.yaxis.set_major_formatter(ticker.ScalarFormatter())
    ax.yaxis.set_minor_formatter(ticker.ScalarFormatter())
    ax.legend()
