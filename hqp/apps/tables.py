"""The tables ``hqp run`` and ``hqp compare`` print: a run's summary for a person to read.

The hierarchy's numbers come first (the RCM distance, the tool tip's error, the joint limits,
the torque saturation, the solver's failures, whether it was stable), then the set-up it ran
with (scenario, solver, backend, QP engine, duration, wall time, the real-arm conditions where
set); each number in the unit it is read in (mm, deg, % of the ticks). What is not defined for
a run prints as "-"; the rows of collisions and fixtures appear where the run has them. The
tables fit 80 columns. ``summary.json`` and ``compare.json`` hold every number, in SI units
(``--json`` prints them instead).
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["WIDTH", "compare_table", "run_table"]

#: the terminal width the tables keep within
WIDTH = 80
#: the compare table's columns: the label's, and each solver's and the difference's
LABEL, COLUMN = 36, 11


@dataclass(frozen=True)
class Quantity:
    """A row: ``label``, the summary's ``key``, its ``unit`` once multiplied by ``scale``;
    ``optional`` rows are left out where no run has a value (no collision, no fixture)."""

    label: str
    key: str
    unit: str = ""
    scale: float = 1.0
    optional: bool = False


HIERARCHY = (
    Quantity("RCM distance D max", "rcm_distance_max_m", "mm", 1e3),
    Quantity("  during the collisions", "rcm_distance_max_collision_m", "mm", 1e3, True),
    Quantity("tool-tip error max", "tooltip_error_max_m", "mm", 1e3),
    Quantity("tool-tip error rms", "tooltip_error_rms_m", "mm", 1e3),
    Quantity("joint deflection in contact", "posture_deflection_max_deg", "deg", 1.0, True),
    Quantity("posture error after contact", "posture_recovery_error_deg", "deg", 1.0, True),
    Quantity("fixture penetration max", "fixture_penetration_max_m", "mm", 1e3, True),
    Quantity("beyond a joint's range", "joint_limit_excess_max_deg", "deg"),
    Quantity("closest to a joint limit", "joint_limit_margin_min_deg", "deg"),
    Quantity("max |qdot| / its limit", "joint_velocity_ratio_max"),
    Quantity("torque saturation", "torque_saturation_fraction", "% of ticks", 100.0),
    Quantity("solver failures", "solver_failures", "ticks"),
)

#: what ``hqp drive`` adds (the arm's hand-over and the model check), where it is there
ARM = (
    Quantity("approach to the start", "approach_duration_s", "s", 1.0, True),
    Quantity("joint error at the hand-over", "handover_joint_error_deg", "deg", 1.0, True),
    Quantity("D at the hand-over", "handover_rcm_distance_mm", "mm", 1.0, True),
    Quantity("model check: mass matrix", "model_check_mass_rel", "relative", 1.0, True),
    Quantity("model check: gravity", "model_check_gravity_rel", "relative", 1.0, True),
)

#: compare.json's largest differences between the runs, and their rows
DIFFERENCES = (
    Quantity("commanded torque", "tau_max_abs_diff_nm", "N m"),
    Quantity("joint angle", "q_max_abs_diff_rad", "deg", 180.0 / math.pi),
    Quantity("RCM distance D", "rcm_distance_max_abs_diff_m", "mm", 1e3),
    Quantity("tool-tip position", "tooltip_max_abs_diff_m", "mm", 1e3),
    Quantity("tool-tip error", "tooltip_error_max_abs_diff_m", "mm", 1e3),
)


# -- values as text ------------------------------------------------------------------------
def number(value: Any) -> str:
    """A value as the tables print it: 3 significant digits, thousands separated, "-" for
    None, "yes"/"no" for a flag; never a Python repr of a list or a dict."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return f"{value:,}"
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        if value == 0.0:
            return "0"
        return f"{value:,.0f}" if abs(value) >= 1e3 else f"{value:.3g}"
    if isinstance(value, (list, tuple)):
        return ", ".join(number(v) for v in value)
    if isinstance(value, dict):
        return ", ".join(f"{k} {number(v)}" for k, v in value.items())
    return str(value)


def _scaled(summary: dict, q: Quantity) -> Any:
    """The summary's value of ``q`` in ``q.unit`` (None and non-numbers as they are)."""
    value = summary.get(q.key)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return value
    return value * q.scale if q.scale != 1.0 else value


#: a difference below this share of the larger value prints as "~0": the two agree to more
#: digits than the table shows (``--json`` gives them all)
AGREE = 1e-6


def _difference(a: Any, b: Any) -> str:
    """b − a, signed; "~0" where they agree to ``AGREE``; "-" where either is not a number."""
    if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in (a, b)):
        return "-"
    d = b - a
    if d == 0:
        return "0"
    if abs(d) <= AGREE * max(abs(a), abs(b)):
        return "~0"
    return ("+" if d > 0 else "-") + number(abs(d))


def _shown(q: Quantity, summaries: Sequence[dict]) -> bool:
    return not q.optional or any(s.get(q.key) is not None for s in summaries)


def _row(label: str, text: str, width: int) -> list[str]:
    """``label`` and ``text`` in two columns (the label's ``width``), the text wrapped within
    ``WIDTH`` under itself."""
    lines = textwrap.wrap(text, WIDTH - width) or [""]
    return [f"{label:<{width}}{lines[0]}".rstrip()] + [" " * width + line for line in lines[1:]]


# -- the set-up ----------------------------------------------------------------------------
def duration_text(summary: dict) -> str:
    """The duration as "6 s (6,000 ticks)", or "1.2 s of 6 s (1,200 ticks)" for a run that
    stopped early."""
    duration, simulated = summary.get("duration_s"), summary.get("simulated_s")
    ticks = f" ({number(summary['ticks'])} ticks)" if "ticks" in summary else ""
    if duration is None:
        return "-"
    if simulated is not None and simulated < duration - 1e-9:
        return f"{simulated:g} s of {duration:g} s{ticks}"
    return f"{duration:g} s{ticks}"


def _wall_text(summary: dict) -> str:
    wall, factor = summary.get("wall_time_s"), summary.get("real_time_factor")
    if wall is None:
        return "-"
    return f"{number(wall)} s" + (f" ({number(factor)}x real time)" if factor else "")


def _payload_text(payload: dict | None) -> str:
    if not payload:
        return "none"
    centre = ", ".join(f"{1e3 * x:g}" for x in payload.get("com_m", []))
    return f"{number(payload.get('mass_kg'))} kg" + (f" at ({centre}) mm" if centre else "")


def real_arm_rows(summary: dict) -> list[tuple[str, str]]:
    """The real-arm conditions the run had, those that are not their defaults: latencies,
    packet loss (with the packets lost), the plant's dry friction, the payload and the plant's."""
    rows = []
    for label, key in (("command latency", "command_latency_s"),
                       ("measurement latency", "measurement_latency_s")):  # fmt: skip
        if summary.get(key):
            rows.append((label, f"{1e3 * summary[key]:g} ms"))
    if summary.get("packet_loss"):
        lost = summary.get("packets_lost")
        counted = f" ({number(lost)} packets lost)" if lost is not None else ""
        rows.append(("packet loss", f"{100 * summary['packet_loss']:g} %{counted}"))
    friction = summary.get("plant_coulomb_friction_nm") or []
    if any(friction):
        same = len(set(friction)) == 1
        rows.append(("plant Coulomb friction", (number(friction[0]) if same
                                                else number(friction)) + " N m"))  # fmt: skip
    if summary.get("payload") is not None:
        rows.append(("payload (the models')", _payload_text(summary["payload"])))
    if summary.get("plant_payload") != summary.get("payload"):
        rows.append(("payload (the plant's)", _payload_text(summary.get("plant_payload"))))
    return rows


# -- hqp run ---------------------------------------------------------------------------------
def run_table(summary: dict) -> str:
    """The table of a run's ``summary.json`` (module docstring)."""
    rows: list[tuple[str, str]] = [("the hierarchy", "")]
    for q in (*HIERARCHY, *ARM):
        if _shown(q, [summary]):
            text = number(_scaled(summary, q))
            rows.append(("  " + q.label, f"{text} {q.unit}" if q.unit and text != "-" else text))
    rows.append(("  stable", number(summary.get("stable"))))
    rows.append(("  stop reason", number(summary.get("stop_reason"))))
    rows.append(("the set-up", ""))
    setup = [
        ("scenario", number(summary.get("scenario"))),
        ("solver", number(summary.get("solver"))),
        ("backend", number(summary.get("backend"))),
        ("QP engine", number(summary.get("qp_engine"))),
        ("duration", duration_text(summary)),
        ("wall time", _wall_text(summary)),
        *real_arm_rows(summary),
    ]
    if summary.get("host"):
        setup.append(("arm", str(summary["host"])))
    rows += [("  " + label, text) for label, text in setup]
    width = max(len(label) for label, _ in rows) + 2
    return "\n".join(line for label, text in rows for line in _row(label, text, width))


# -- hqp compare -----------------------------------------------------------------------------
def _columns(label: str, cells: Sequence[str]) -> str:
    """A row of the compare table: the label, then each cell right-aligned in its column."""
    return (f"{label:<{LABEL}}" + "".join(f"  {c:>{COLUMN}}" for c in cells)).rstrip()


def _labelled(q: Quantity) -> str:
    return f"  {q.label} [{q.unit}]" if q.unit else f"  {q.label}"


def compare_table(report: dict) -> str:
    """The table of ``compare.json``: the two solvers side by side, with the difference
    (second − first) of each number, the set-up, and the runs' largest differences tick by
    tick."""
    a, b = report["solvers"]
    first, second = report[a], report[b]
    lines = [_columns("the hierarchy", [a, b, "difference"])]
    for q in HIERARCHY:
        if _shown(q, [first, second]):
            x, y = _scaled(first, q), _scaled(second, q)
            lines.append(_columns(_labelled(q), [number(x), number(y), _difference(x, y)]))
    lines.append(_columns("  stable", [number(first.get("stable")), number(second.get("stable"))]))
    for name, summary in ((a, first), (b, second)):
        lines += _row(f"  stop reason, {name}", number(summary.get("stop_reason")), LABEL + 2)
    lines.append("the set-up")
    lines += _row("  scenario", number(report.get("scenario")), LABEL + 2)
    lines += _row("  duration", duration_text(first), LABEL + 2)
    for label, key in (("  backend", "backend"), ("  QP engine", "qp_engine")):
        lines.append(_columns(label, [number(first.get(key)), number(second.get(key))]))
    wall = [first.get("wall_time_s"), second.get("wall_time_s")]
    lines.append(_columns("  wall time [s]", [*map(number, wall), _difference(*wall)]))
    for label, text in real_arm_rows(first):
        lines += _row("  " + label, text, LABEL + 2)
    ticks = number(report.get("ticks_compared"))
    lines.append(f"the largest differences, tick by tick ({ticks} ticks compared)")
    for q in DIFFERENCES:
        lines.append(_columns(_labelled(q), ["", "", number(_scaled(report, q))]))
    return "\n".join(lines)
