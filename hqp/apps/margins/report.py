"""The report of ``hqp margins``: the printed summary, ``margins.json`` and ``margins.png``."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from hqp.core.files import write_atomically, write_json

if TYPE_CHECKING:
    from hqp.apps.margins.measure import MarginResult


def _bound(search: dict, scale: float, unit: str, digits: str = ".3g") -> str:
    """A margin in words: its value, or ">= the range's end", or null and the reason."""
    margin = search["margin"]
    if margin is None:
        return f"none: {search['reason']}"
    text = f"{scale * abs(margin):{digits}} {unit}"
    if search["beyond_range"]:
        return f">= {text} (the range's end passes)"
    failing = search["smallest_failing"]
    text += f" ({scale * abs(failing):{digits}} {unit} fails)"
    if not search["monotonic"]:
        text += f"; NOT monotonic: {len(search['contradictions'])} passes above a failure"
    return text


def format_margins(record: dict) -> str:
    """The printed summary of ``margins.json``."""
    criteria, nominal = record["criteria"], record["nominal"]
    s = record["searches"]
    period_ms = 1e3 * record["control_period_s"]

    def mm(x):
        return "-" if x is None else f"{x:.3g} mm"

    lines = [
        f"margins of {record['scenario']} [{record['solver']}], {record['duration_s']:g} s runs: "
        f"stable, D max <= {criteria['d_max_mm']:g} mm, tip error max <= "
        f"{criteria['tip_error_max_mm']:g} mm",
        f"  nominal: D max {mm(nominal['d_max_mm'])}, tip error max "
        f"{mm(nominal['tip_error_max_mm'])}: {'passes' if nominal['passes'] else 'FAILS'}",
        f"  command latency:      {_bound(s['command_latency'], period_ms, 'ms', 'g')}",
        f"  packet loss:          {_bound(s['packet_loss'], 100.0, '%', '.4g')} (bursts up to "
        f"{record['burst']}, seed {record['seed']})",
        f"  payload, heavier:     {_bound(s['payload_error_positive'], 1.0, 'kg', '.4g')}",
        f"  payload, lighter:     {_bound(s['payload_error_negative'], 1.0, 'kg', '.4g')}",
        "  "
        + ", ".join(
            f"{key} {'>= ' if record['beyond_range'][name] else ''}{record[key]}"
            for key, name in (
                ("latency_margin_ms", "latency"),
                ("packet_loss_margin", "packet_loss"),
                ("payload_margin_kg", "payload"),
            )
        ),
        f"  {record['runs']} runs in {record['rounds']} rounds, {record['wall_time_s']:.1f} s",
    ]
    if record["interrupted"]:
        lines.append("  (interrupted: the searches stop where they were)")
    return "\n".join(lines)


def write_margins(result: MarginResult, out: Path, plot: bool = True) -> list[Path]:
    """``margins.json`` and (``plot``) ``margins.png`` in ``out``, each whole or absent; the
    paths written."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [write_json(out / "margins.json", result.record)]
    if plot:
        import matplotlib.pyplot as plt

        fig = margins_figure(result.record)
        paths.append(out / "margins.png")
        try:
            write_atomically(paths[-1], lambda tmp: fig.savefig(tmp, dpi=120))
        finally:
            plt.close(fig)
    return paths


def margins_figure(record: dict):
    """D max and the tool-tip error max against each quantity (latency [ms], packet loss [%],
    payload mass error [kg]: both signs on one axis), on log axes (the criteria and diverged
    runs in one view), the criteria as dashed lines, each margin as a dotted line and in the
    column's title; passing runs as dots, stable ones beyond a bound as squares, unstable ones
    as crosses (at the top edge where their numbers are off the axes or missing). The
    matplotlib Figure (the caller closes it)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s, criteria, nominal = record["searches"], record["criteria"], record["nominal"]
    period_ms = 1e3 * record["control_period_s"]
    columns = (
        ("command latency", "[ms]", ["command_latency"], period_ms, "latency"),
        ("packet loss", "[%]", ["packet_loss"], 100.0, "packet_loss"),
        ("payload mass error", "[kg], the plant's minus the controller's",
         ["payload_error_positive", "payload_error_negative"], 1.0, "payload"),
    )  # fmt: skip
    rows = (
        ("d_max_mm", "D max [mm]", criteria["d_max_mm"], "D max criterion"),
        ("tip_error_max_mm", "tool-tip error max [mm]", criteria["tip_error_max_mm"],
         "tip error criterion"),
    )  # fmt: skip
    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5), sharex="col", layout="constrained")
    for c, (name, unit, keys, scale, margin_name) in enumerate(columns):
        points = [dict(p, x=scale * p["value"]) for key in keys for p in s[key]["points"]]
        points.append(dict(nominal, x=0.0))
        margins = [scale * s[key]["margin"] for key in keys if s[key]["margin"] is not None]
        for r, (metric, ylabel, bound, bound_label) in enumerate(rows):
            _margin_panel(axes[r, c], points, metric, bound, bound_label, margins)
            if c == 0:
                axes[r, c].set_ylabel(ylabel)
        axes[0, c].set_title(f"{name}: {_margin_words(record, margin_name)}", fontsize=10)
        axes[1, c].set_xlabel(f"{name} {unit}")
    handles, labels = [], []
    for ax in axes.ravel():
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="outside right center", fontsize=8)
    fig.suptitle(
        f"{record['scenario']} [{record['solver']}]: the margins of a run that stays stable with "
        f"D max <= {criteria['d_max_mm']:g} mm and tip error max <= "
        f"{criteria['tip_error_max_mm']:g} mm ({record['duration_s']:g} s runs; losses in "
        f"bursts of up to {record['burst']}, seed {record['seed']})",
        fontsize=11,
    )
    return fig


def _margin_panel(ax, points: list[dict], metric: str, bound: float, bound_label: str,
                  margins: list[float]) -> None:  # fmt: skip
    """One panel of ``margins_figure``: ``metric`` [mm] of the evaluated ``points`` against
    their ``x``, the criterion ``bound`` [mm] dashed, the ``margins`` (on the x axis) dotted."""
    from matplotlib.ticker import FuncFormatter

    measured = [p[metric] for p in points if p[metric] is not None and p[metric] > 0]
    top = min(max([3.0 * bound, *measured]), 300.0 * bound)
    bottom = min([0.3 * bound, *measured]) * 0.7
    for group, marker, colour, label in (
        ([p for p in points if p["passes"]], "o", "tab:blue", "passes"),
        ([p for p in points if not p["passes"] and p["stable"]], "s", "tab:orange",
         "stable, beyond a criterion"),
        ([p for p in points if not p["stable"]], "x", "tab:red", "unstable"),
    ):  # fmt: skip
        if group:
            y = [top if p[metric] is None else min(p[metric], top) for p in group]
            ax.plot([p["x"] for p in group], y, marker, color=colour, ms=5,
                    ls="none", label=label)  # fmt: skip
    ax.axhline(bound, color="tab:red", ls="--", lw=1, label=bound_label)
    ax.set_yscale("log")
    ax.set_ylim(bottom, 1.5 * top)
    plain = FuncFormatter(lambda v, _: f"{v:g}")
    ax.yaxis.set_major_formatter(plain)
    ax.yaxis.set_minor_formatter(FuncFormatter(lambda v, _: ""))
    ax.grid(alpha=0.3, which="both")
    for margin in margins:
        ax.axvline(margin, color="tab:green", ls=":", lw=1.5, label="margin")


def _margin_words(record: dict, name: str) -> str:
    """A column title's margin: the value (>= where it is its range's end) or why none."""
    value = {"latency": record["latency_margin_ms"], "packet_loss": record["packet_loss_margin"],
             "payload": record["payload_margin_kg"]}[name]  # fmt: skip
    if value is None:
        return "no margin (the nominal run fails)" if not record["nominal_passes"] else "none"
    text = {"latency": f"{value:g} ms", "packet_loss": f"{100 * value:.4g} %",
            "payload": f"{value:.4g} kg"}[name]  # fmt: skip
    return f"margin >= {text} (range's end)" if record["beyond_range"][name] else f"margin {text}"
