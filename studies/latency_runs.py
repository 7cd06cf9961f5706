"""(c) of the latency study (``latency.py``): the runs of one configuration, nominal and under
the combined condition, with today's gains and the retuned ones, each observer's torque; the
observer gains; the payload; the worst of each group."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from common import apply
from latency_conditions import (
    CONDITIONS,
    LATENCY_30S,
    NOISE,
    PAYLOAD,
    PERIOD,
    SAMPLE,
    VARIANTS,
    conditions,
    payload_mass,
)
from latency_inertias import python_tick
from latency_measure import line, measure

from hqp.sim.run import RunResult

REPORTED = {"controller.external_torque.observer_torque": "reported"}
#: the combined condition's first seed, with the payload error either way
FIRST_SEEDS = ("combined+0.2kg_seed0", "combined-0.2kg_seed0")


def record(runs: dict, key: str, data: dict, base: Path) -> None:
    """``runs[key]``: the numbers of a run of ``data``, printed as a line of the table."""
    runs[key] = measure(data, base)
    print("    " + line(key, runs[key]), flush=True)


def condition_runs(runs: dict, today: dict, data: dict, base: Path) -> None:
    """Today's gains and the retuned ones, either observer torque, under every condition, and
    30 s at 3 ms latency alone."""
    for label, d in (("today", today), ("retuned", data)):
        for observer in ("commanded", "reported"):
            dd = apply(d, {"controller.external_torque.observer_torque": observer})
            for cond, changes in conditions(data).items():
                if cond == "nominal" and observer == "reported":
                    continue  # (the same run: nothing delays or loses a command)
                record(runs, f"{label}/{observer}/{cond}", apply(dd, changes), base)
            record(runs, f"{label}/{observer}/latency_3ms_30s", apply(dd, LATENCY_30S), base)


def observer_gain_runs(runs: dict, data: dict, base: Path) -> None:
    """The observer gain at 200, 500 and 1000 1/s (the retuned gains, the reported torque),
    without noise and with the sweep's."""
    for gain in (200.0, 500.0, 1000.0):
        dd = apply(data, REPORTED | {"controller.external_torque.observer_gain": gain})
        for cond in [c for c in FIRST_SEEDS if c in conditions(data)]:
            for suffix, noise in (("", {}), ("+noise", NOISE)):
                key = f"retuned/reported/K_O={gain:g}/{cond}{suffix}"
                record(runs, key, apply(dd, CONDITIONS[cond] | noise), base)


def variant_runs(runs: dict, name: str, data: dict, base: Path) -> None:
    """``VARIANTS`` of the file, nominal and under the first seeds."""
    for variant, changes in VARIANTS.get(name, {}).items():
        dd = apply(data, REPORTED | changes)
        for cond in ("nominal", *FIRST_SEEDS):
            record(runs, f"retuned/reported/{variant}/{cond}", apply(dd, CONDITIONS[cond]), base)


def payload_runs(runs: dict, data: dict, base: Path, nominal_today: RunResult) -> dict | None:
    """The retuned gains with the tool off the flange (both models), or, for a file without a
    payload, with the study's payload: then its gravity torque against the limits, returned."""
    dd = apply(data, REPORTED)
    if payload_mass(data) > 0.0:
        latency = LATENCY_30S | {"simulation.duration": data["simulation"]["duration"]}
        for cond, changes in (("nominal", {}), ("latency_3ms", latency)):
            key = f"retuned/reported/no_payload/{cond}"
            record(runs, key, apply(dd, {"robot.payload": None} | changes), base)
        return None
    heavy_tool = apply(dd, {"robot.payload": PAYLOAD})
    gravity = gravity_against_limits(heavy_tool, base, nominal_today)
    print(f"    with a {PAYLOAD['mass']:g} kg payload: {gravity}")
    for cond in ("nominal", *FIRST_SEEDS):
        key = f"retuned/reported/payload_{PAYLOAD['mass']:g}kg/{cond}"
        record(runs, key, apply(heavy_tool, CONDITIONS[cond]), base)
    return gravity


def gravity_against_limits(data: dict, base: Path, result: RunResult) -> dict:
    """The gravity torque along ``result``'s run with ``data``'s payload, its largest share of
    each joint's torque limit, and the payload at which the most loaded joint's gravity alone
    reaches its limit (gravity is affine in the payload's mass)."""
    c, c0 = python_tick(data, base), python_tick(apply(data, {"robot.payload": None}), base)
    limit = c.limits.upper
    g, g0 = [], []
    for k in range(0, len(result.log["t"]), round(SAMPLE / PERIOD)):
        q, v = result.log["q"][k], np.zeros_like(result.log["q"][k])
        g.append(c.state.update(q, v).gravity().copy())
        g0.append(c0.state.update(q, v).gravity().copy())
    g, g0 = np.abs(np.array(g)), np.abs(np.array(g0))
    share = (g / limit).max(axis=0)
    j = int(np.argmax(share))
    k = int(np.argmax(g[:, j]))
    per_kg = (g[k, j] - g0[k, j]) / payload_mass(data)
    return {
        "joint": j + 1,
        "gravity_max_nm": float(g[:, j].max()),
        "limit_nm": float(limit[j]),
        "gravity_without_payload_nm": float(g0[k, j]),
        "payload_at_limit_kg": float((limit[j] - g0[k, j]) / per_kg) if per_kg > 0 else None,
    }


def summary_rows(runs: dict) -> dict:
    """Per gains and observer: the worst D, tip error and stability over the combined runs."""
    rows = {}
    for label in ("today", "retuned"):
        for observer in ("commanded", "reported"):
            keys = [k for k in runs if k.startswith(f"{label}/{observer}/combined")]
            worst = {
                "D_max_mm": max(1e3 * runs[k]["rcm_distance_max_m"] for k in keys),
                "tip_error_max_mm": max(1e3 * runs[k]["tooltip_error_max_m"] for k in keys),
                "tip_error_vs_allowed_max_mm": max(
                    (
                        1e3 * runs[k]["tooltip_error_vs_allowed_max_m"]
                        for k in keys
                        if "tooltip_error_vs_allowed_max_m" in runs[k]
                    ),
                    default=None,
                ),
                "stable": all(runs[k]["stable"] for k in keys),
                "passes": sum(runs[k]["passes"] for k in keys),
                "runs": len(keys),
            }
            rows[f"{label}/{observer}"] = worst
    return rows
