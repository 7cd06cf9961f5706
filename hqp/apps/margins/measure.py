"""The measurement of ``hqp margins``: the nominal run, then rounds of closed-loop runs on the
sweep's back ends until every search is done; ``margins.json``'s content."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from hqp.apps.margins.search import SEARCHES, MarginOptions, Search, passes
from hqp.config.scenario import Scenario, parse_scenario

if TYPE_CHECKING:
    from hqp.apps.sweep.variants import Variant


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
            _finish_all(searches, reason)
        while not interrupted and not all(s.done for s in searches.values()):
            rounds += 1
            batch = [(s.key, v) for s in searches.values() for v in s.propose(options.points)]
            got = evaluate(batch)
            if progress is not None:
                progress(f"round {rounds}: {len(got)} runs")
            if interrupted:
                break
            _record_round(searches, got, options)
    finally:
        backend.close()
    record = _record(scenario, options, searches, rows, nominal, rounds, backend, duration,
                     solver, source, time.perf_counter() - start, interrupted)  # fmt: skip
    return MarginResult(record, searches, nominal, interrupted)


def _finish_all(searches: dict[str, Search], reason: str) -> None:
    """End every search not yet done without a margin (``reason``: why)."""
    for search in searches.values():
        if not search.done:
            search.finish(reason)


def _record_round(searches: dict[str, Search], got: list[dict], options: MarginOptions) -> None:
    """Give each search the (signed value, passed) of its runs of the round."""
    by_key: dict[str, list[tuple[float, bool]]] = {}
    for row in got:
        by_key.setdefault(row["search"], []).append((row["value"], passes(row, options)))
    for key, results in by_key.items():
        searches[key].record(results)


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
        "qp_engine": scenario.controller.qp.engine,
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
