"""Stability margins of a scenario against real-arm conditions (``hqp margins``), by bisection
on closed-loop runs.

Three quantities, each searched alone from the scenario as its file gives it (the others as
the file has them):

- the **command latency** d (whole control periods, ``simulation.link.command_latency``): the
  largest d that passes, reported in ms (``latency_margin_ms``);
- the **packet loss** f (``simulation.link.packet_loss``, in bursts of up to ``burst`` packets,
  losses drawn with ``seed``): the largest f that passes (``packet_loss_margin``);
- the **payload mass error** e [kg] (``simulation.plant.payload_error.mass``, the plant's
  payload against ``robot.payload``), both signs: a heavier and a lighter tool than the
  controller knows (lighter only down to no payload at all); the smaller of the two magnitudes
  is ``payload_margin_kg``, each is recorded.

A run *passes* when it completes (stable), its D max (the RCM distance, ``rcm_distance_max_m``;
not checked without a trocar) is at most ``d_max_m`` and its tool-tip error max at most
``tip_error_m``. The nominal run (the file's own values) is run first: where it fails, every
margin is null, with the reason, rather than a number. Otherwise each search evaluates the end
of its range; if that passes, the margin is the range's end (``beyond_range``); else it bisects
between the largest value known to pass and the smallest known to fail, ``points`` values a
round, until the two are within the search's tolerance (1 period for the latency). The margin
is the largest value seen to pass below the smallest seen to fail: failure is assumed monotonic
in each quantity, and where the evaluated points contradict that (a pass above a failure) the
search says so (``monotonic``, ``contradictions``).

The rounds' runs (every search's points of a round together) go to the sweep's back ends
(``hqp.apps.sweep.runner.Backend``: local processes, or a Dask cluster); the points a round
evaluates do not depend on the workers, so neither do the margins.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from hqp.config.scenario import Scenario, parse_scenario
from hqp.core.errors import HqpError
from hqp.sim.link import max_packet_loss

if TYPE_CHECKING:
    from hqp.apps.sweep.variants import Variant

__all__ = [
    "MarginError",
    "MarginOptions",
    "MarginResult",
    "Search",
    "format_margins",
    "margins_figure",
    "measure_margins",
    "passes",
    "write_margins",
]

#: the searches, in the order they are reported: (key, quantity, unit)
SEARCHES = (
    ("command_latency", "command latency", "periods"),
    ("packet_loss", "packet loss", "fraction"),
    ("payload_error_positive", "payload mass error, heavier", "kg"),
    ("payload_error_negative", "payload mass error, lighter", "kg"),
)


class MarginError(HqpError):
    """Margins that cannot be measured as asked: a bad criterion, range or tolerance."""


@dataclass(frozen=True)
class MarginOptions:
    """What ``measure_margins`` measures and how (the options of ``hqp margins``).

    Attributes:
        d_max_m: [m] the bound on D max of a run that passes.
        tip_error_m: [m] the bound on the tool tip's error max of a run that passes.
        latency_max: [control periods] the end of the latency's range.
        loss_max: the end of the packet loss's range, at most ``max_packet_loss(burst)``; None
            (the default): that (a burst after every delivered packet).
        loss_tolerance: the packet loss's bisection stops within this (absolute).
        payload_max_kg: [kg] the end of the payload error's range, either sign (a lighter plant
            payload stops at none).
        payload_tolerance_kg: [kg] the payload error's bisection stops within this.
        burst: the longest burst of lost packets (``simulation.link.max_burst``).
        seed: the losses' seed (``simulation.link.seed``).
        points: values each search evaluates a round (1: plain bisection).
    """

    d_max_m: float = 1e-3
    tip_error_m: float = 2e-3
    latency_max: int = 20
    loss_max: float | None = None
    loss_tolerance: float = 1e-3
    payload_max_kg: float = 5.0
    payload_tolerance_kg: float = 0.01
    burst: int = 3
    seed: int = 0
    points: int = 1

    def __post_init__(self) -> None:
        for name in ("d_max_m", "tip_error_m", "loss_max", "loss_tolerance", "payload_max_kg",
                     "payload_tolerance_kg"):  # fmt: skip
            value = getattr(self, name)
            if value is None and name == "loss_max":
                continue
            if not (math.isfinite(value) and value > 0.0):
                raise MarginError(f"{_option(name)} must be a finite number > 0, got {value:g}")
        for name, least in (("latency_max", 1), ("burst", 1), ("points", 1), ("seed", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise MarginError(f"{_option(name)} must be a whole number >= {least}, got {value}")
        most = max_packet_loss(self.burst)
        if self.loss_max is not None and self.loss_max > most:
            raise MarginError(
                f"--loss-max {self.loss_max:g} is beyond what bursts of up to {self.burst} lost "
                f"packets can give (a delivered packet between two bursts): at most {most:.4g}"
            )

    @property
    def loss_range_end(self) -> float:
        """The end of the packet loss's range (``loss_max``, else the most the bursts give)."""
        return max_packet_loss(self.burst) if self.loss_max is None else self.loss_max


def _option(name: str) -> str:
    """The command-line option of a ``MarginOptions`` field."""
    return {
        "d_max_m": "--d-max-mm", "tip_error_m": "--tip-error-mm",
        "payload_max_kg": "--payload-max", "payload_tolerance_kg": "--payload-tol",
        "loss_tolerance": "--loss-tol",
    }.get(name, "--" + name.replace("_", "-"))  # fmt: skip


# -- one evaluated point ----------------------------------------------------------------------
def passes(row: dict, options: MarginOptions) -> bool:
    """Whether a run's row (``hqp.apps.sweep.run_variant``'s) meets the criteria: completed, D max
    within ``d_max_m`` (where the scenario has a trocar) and the tip error within
    ``tip_error_m`` (where it has a tool-tip reference)."""
    if not row.get("stable") or row.get("error"):
        return False
    D, tip = row.get("rcm_distance_max_m"), row.get("tooltip_error_max_m")
    return (D is None or D <= options.d_max_m) and (tip is None or tip <= options.tip_error_m)


def _point(value: float, row: dict, options: MarginOptions) -> dict:
    """The record of one evaluated value: its run's numbers (mm) and whether it passed."""
    D, tip = row.get("rcm_distance_max_m"), row.get("tooltip_error_max_m")
    return {
        "value": value,
        "passes": passes(row, options),
        "stable": bool(row.get("stable")),
        "d_max_mm": None if D is None else 1e3 * D,
        "tip_error_max_mm": None if tip is None else 1e3 * tip,
        "stop_reason": row.get("stop_reason"),
        "error": bool(row.get("error")),
        "run": row.get("run"),
    }


# -- the bisection ----------------------------------------------------------------------------
@dataclass
class Search:
    """The bisection of one quantity over [``start``, ``end``] (``sign`` −1: the values are
    −x for x in that range, a lighter payload), ``start`` known to pass (the nominal run).

    ``propose`` gives the next round's values (none once ``done``), ``record`` takes what they
    gave. ``integer``: whole values (the latency), done when the bracket is one apart."""

    key: str
    start: float
    end: float
    tolerance: float
    integer: bool = False
    sign: float = 1.0
    points: list[tuple[float, bool]] = field(default_factory=list)  # (magnitude, passed)
    passing: float = 0.0  # the largest magnitude known to pass (below ``failing``)
    failing: float | None = None  # the smallest known to fail; None: not yet found
    done: bool = False
    beyond_range: bool = False
    reason: str | None = None  # why there is no margin (None: there is one)

    def __post_init__(self) -> None:
        self.passing = self.start

    def propose(self, k: int) -> list[float]:
        """The values (signed) the next round evaluates: the range's end first, then ``k``
        values evenly inside the bracket (distinct integers for an integer search)."""
        if self.done:
            return []
        if self.failing is None:
            return [self.sign * self.end]
        lo, hi = self.passing, self.failing
        inside = [lo + (hi - lo) * (i + 1) / (k + 1) for i in range(k)]
        if self.integer:
            inside = sorted({round(x) for x in inside} - {int(lo), int(hi)})
            inside = [x for x in inside if lo < x < hi] or [int((lo + hi) // 2)]
        return [self.sign * x for x in inside]

    def record(self, results: Sequence[tuple[float, bool]]) -> None:
        """Take a round's (signed value, passed); narrow the bracket, decide whether done."""
        for value, ok in results:
            self.points.append((abs(value), ok))
        if self.failing is None:  # (the range's end was evaluated)
            end_ok = next(ok for value, ok in results if abs(value) == self.end)
            if end_ok:
                self.passing, self.beyond_range, self.done = self.end, True, True
                return
            self.failing = self.end
        for value, ok in sorted((abs(v), ok) for v, ok in results):
            if not ok and value < self.failing:
                self.failing = value
        below = [value for value, ok in self.points if ok and value < self.failing]
        self.passing = max([self.start, *below])
        width = self.failing - self.passing
        self.done = width <= (1 if self.integer else self.tolerance)

    def finish(self, reason: str) -> None:
        """End the search without a margin (``reason``: why)."""
        self.done, self.reason = True, reason

    @property
    def margin(self) -> float | None:
        """The largest magnitude seen to pass below the smallest seen to fail (None: no
        margin, ``reason`` says why)."""
        return None if self.reason is not None else self.passing

    def contradictions(self) -> list[dict]:
        """The evaluated pairs that contradict monotonic failure: a pass above a failure."""
        fails = [value for value, ok in self.points if not ok]
        return [
            {"failed": f, "passed": value}
            for value, ok in sorted(set(self.points))
            if ok
            for f in sorted(set(fails))
            if f < value
        ]

    def record_json(self, unit: str) -> dict:
        """What ``margins.json`` holds of the search (its points in evaluation order)."""
        contradictions = self.contradictions()
        return {
            "range": [self.sign * self.start + 0.0, self.sign * self.end + 0.0],
            "unit": unit,
            "tolerance": 1 if self.integer else self.tolerance,
            "margin": None if self.margin is None else self.sign * self.margin,
            "beyond_range": self.beyond_range,
            "smallest_failing": None if self.failing is None else self.sign * self.failing,
            "reason": self.reason,
            "monotonic": not contradictions,
            "contradictions": contradictions,
        }


# -- the scenarios of the points --------------------------------------------------------------
def _scenario_at(scenario: Scenario, key: str, value: float, options: MarginOptions,
                 source: str) -> Scenario:  # fmt: skip
    """``scenario`` with the searched quantity ``key`` at ``value``, validated like a file."""
    data = scenario.model_dump()
    link, plant = data["simulation"]["link"], data["simulation"]["plant"]
    if key == "command_latency":
        link["command_latency"] = int(value)
    elif key == "packet_loss":
        link.update(packet_loss=float(value), max_burst=options.burst, seed=options.seed)
    elif key.startswith("payload_error"):
        plant["payload_error"]["mass"] = float(value)
    return parse_scenario(data, f"{source} (margins: {key} {value:g})")


def _searches(scenario: Scenario, options: MarginOptions) -> dict[str, Search]:
    """The four searches from the file's own values."""
    link = scenario.simulation.link
    error = scenario.simulation.plant.payload_error.mass
    nominal = 0.0 if scenario.robot.payload is None else scenario.robot.payload.mass
    searches = {
        "command_latency": Search("command_latency", float(link.command_latency),
                                  float(max(options.latency_max, link.command_latency)), 1,
                                  integer=True),
        "packet_loss": Search("packet_loss", link.packet_loss,
                              max(options.loss_range_end, link.packet_loss),
                              options.loss_tolerance),
        "payload_error_positive": Search("payload_error_positive", max(error, 0.0),
                                         max(options.payload_max_kg, error),
                                         options.payload_tolerance_kg),
        "payload_error_negative": Search("payload_error_negative", max(-error, 0.0),
                                         min(options.payload_max_kg, nominal),
                                         options.payload_tolerance_kg, sign=-1.0),
    }  # fmt: skip
    lighter = searches["payload_error_negative"]
    if lighter.end <= lighter.start:
        lighter.finish(
            "no lighter plant payload to try: robot.payload is none"
            if nominal == 0.0
            else f"the plant's payload is already none ({nominal:g} kg {error:+g} kg)"
        )
    return searches


# -- the measurement --------------------------------------------------------------------------
@dataclass
class MarginResult:
    """What ``measure_margins`` found: ``margins.json``'s content and the searches."""

    record: dict
    searches: dict[str, Search]
    nominal: dict
    interrupted: bool = False


def measure_margins(
    scenario: Scenario,
    options: MarginOptions | None = None,
    *,
    workers: int | None = None,
    dask: str | object | None = None,
    duration: float | None = None,
    solver: str | None = None,
    source: str = "<margins>",
    progress: Callable[[str], None] | None = None,
) -> MarginResult:
    """Bisect the latency, packet-loss and payload-error margins of ``scenario`` (see the
    module's docstring); ``workers``, ``dask``: as ``hqp sweep`` runs (``Backend``);
    ``duration`` [s] overrides every run's; ``progress`` is told of each round."""
    from hqp.apps.sweep.runner import Backend
    from hqp.apps.sweep.variants import Variant

    options = options or MarginOptions()
    start = time.perf_counter()
    searches = _searches(scenario, options)
    backend = Backend(workers, dask, 4 * options.points)
    rows: list[dict] = []
    index = 0
    interrupted = False

    def evaluate(batch: list[tuple[str, float]]) -> list[dict]:
        nonlocal index, interrupted
        variants: list[Variant] = []
        for key, value in batch:
            point = scenario if key == "nominal" else _scenario_at(scenario, key, value, options,
                                                                   source)  # fmt: skip
            variants.append(Variant(index, point, {"search": key, "value": value}))
            index += 1
        got: list[dict] = []
        interrupted = backend.run(variants, duration, solver, got.append) or interrupted
        got.sort(key=lambda r: r["run"])
        rows.extend(got)
        return got

    rounds = 0
    try:
        (nominal_row,) = evaluate([("nominal", 0.0)]) or [{"stable": False, "run": 0}]
        nominal = _point(0.0, nominal_row, options)
        if not nominal["passes"] and not interrupted:
            reason = "the nominal run already fails the criteria: " + _why(nominal, options)
            for search in searches.values():
                if not search.done:
                    search.finish(reason)
        while not interrupted and not all(s.done for s in searches.values()):
            rounds += 1
            batch = [(s.key, v) for s in searches.values() for v in s.propose(options.points)]
            got = evaluate(batch)
            if progress is not None:
                progress(f"round {rounds}: {len(got)} runs")
            if interrupted:
                break
            by_key: dict[str, list[tuple[float, bool]]] = {}
            for row in got:
                by_key.setdefault(row["search"], []).append((row["value"], passes(row, options)))
            for key, results in by_key.items():
                searches[key].record(results)
    finally:
        backend.close()
    record = _record(scenario, options, searches, rows, nominal, rounds, backend, duration,
                     solver, source, time.perf_counter() - start, interrupted)  # fmt: skip
    return MarginResult(record, searches, nominal, interrupted)


def _why(point: dict, options: MarginOptions) -> str:
    """Which criteria an evaluated point fails, in words."""
    if point["error"]:
        return f"the run raised an error ({point['stop_reason']})"
    if not point["stable"]:
        return f"it is not stable ({point['stop_reason']})"
    why = []
    if point["d_max_mm"] is not None and point["d_max_mm"] > 1e3 * options.d_max_m:
        why.append(f"D max {point['d_max_mm']:.3g} mm > {1e3 * options.d_max_m:g} mm")
    tip = point["tip_error_max_mm"]
    if tip is not None and tip > 1e3 * options.tip_error_m:
        why.append(f"tip error max {tip:.3g} mm > {1e3 * options.tip_error_m:g} mm")
    return ", ".join(why)


def _record(scenario, options, searches, rows, nominal, rounds, backend, duration, solver,
            source, wall, interrupted) -> dict:  # fmt: skip
    """The content of ``margins.json``."""
    period = scenario.simulation.control_period
    by_search: dict[str, list[dict]] = {}
    for row in rows:
        if row["search"] != "nominal":
            by_search.setdefault(row["search"], []).append(_point(row["value"], row, options))
    out: dict = {
        "scenario": scenario.name,
        "source": source,
        "solver": solver or scenario.controller.solver,
        "backend": scenario.controller.backend,
        "duration_s": duration if duration is not None else scenario.simulation.duration,
        "control_period_s": period,
        "criteria": {
            "stable": True,
            "d_max_mm": 1e3 * options.d_max_m,
            "tip_error_max_mm": 1e3 * options.tip_error_m,
            "note": "a run passes if it completes with D max and the tool tip's error max "
            "within these (D not checked without a trocar)",
        },
        "seed": options.seed,
        "burst": options.burst,
        "points_per_round": options.points,
        "nominal": nominal,
        "nominal_passes": nominal["passes"],
    }
    latency, loss = searches["command_latency"], searches["packet_loss"]
    payload, payload_beyond = _payload_margin(searches)
    out.update(
        latency_margin_ms=None if latency.margin is None else 1e3 * latency.margin * period,
        latency_margin_periods=None if latency.margin is None else int(latency.margin),
        packet_loss_margin=loss.margin,
        payload_margin_kg=payload,
        payload_margin_heavier_kg=searches["payload_error_positive"].margin,
        payload_margin_lighter_kg=searches["payload_error_negative"].margin,
        # a margin that is the end of its range (no failure found): the true one is larger
        beyond_range={
            "latency": latency.beyond_range,
            "packet_loss": loss.beyond_range,
            "payload": payload_beyond,
        },
    )
    out["searches"] = {}
    for key, _, unit in SEARCHES:
        entry = searches[key].record_json(unit)
        entry["points"] = by_search.get(key, [])
        out["searches"][key] = entry
    out.update(
        runs=len(rows),
        rounds=rounds,
        interrupted=interrupted,
        run_backend=backend.name,
        workers=backend.workers if backend.name != "dask" else None,
        wall_time_s=wall,
    )
    return out


def _payload_margin(searches: dict[str, Search]) -> tuple[float | None, bool]:
    """The payload margin [kg]: the smaller magnitude of the two signs' margins among those
    that found a failure (a lighter payload that passes all the way to none has no failure to
    find); where neither did, the smaller of the two ranges' ends, beyond which nothing was
    tried (then True). None where the heavier side has no margin (the nominal run fails)."""
    sides = [searches["payload_error_positive"], searches["payload_error_negative"]]
    if sides[0].margin is None:
        return None, False
    found = [s.margin for s in sides if s.margin is not None and not s.beyond_range]
    if found:
        return min(found), False
    return min(s.margin for s in sides if s.margin is not None), True


# -- reporting --------------------------------------------------------------------------------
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
    """``margins.json`` and (``plot``) ``margins.png`` in ``out``; the paths written."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "margins.json"]
    paths[0].write_text(json.dumps(result.record, indent=2) + "\n")
    if plot:
        import matplotlib.pyplot as plt

        fig = margins_figure(result.record)
        paths.append(out / "margins.png")
        fig.savefig(paths[-1], dpi=120)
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
    from matplotlib.ticker import FuncFormatter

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
        for r, (metric, ylabel, bound, bound_label) in enumerate(rows):
            ax = axes[r, c]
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
            if c == 0:
                ax.set_ylabel(ylabel)
            for key in keys:
                if s[key]["margin"] is not None:
                    ax.axvline(scale * s[key]["margin"], color="tab:green", ls=":", lw=1.5,
                               label="margin")  # fmt: skip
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


def _margin_words(record: dict, name: str) -> str:
    """A column title's margin: the value (>= where it is its range's end) or why none."""
    value = {"latency": record["latency_margin_ms"], "packet_loss": record["packet_loss_margin"],
             "payload": record["payload_margin_kg"]}[name]  # fmt: skip
    if value is None:
        return "no margin (the nominal run fails)" if not record["nominal_passes"] else "none"
    text = {"latency": f"{value:g} ms", "packet_loss": f"{100 * value:.4g} %",
            "payload": f"{value:.4g} kg"}[name]  # fmt: skip
    return f"margin >= {text} (range's end)" if record["beyond_range"][name] else f"margin {text}"


def evaluated_values(record: dict) -> dict[str, list[float]]:
    """Every search's evaluated values, in evaluation order (for comparing two measurements)."""
    return {key: [p["value"] for p in entry["points"]] for key, entry in
            record["searches"].items()}  # fmt: skip
