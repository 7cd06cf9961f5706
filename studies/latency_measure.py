"""The latency study's runs and their numbers (``latency.py``): a configuration's data run in
closed loop, the numbers kept of a run, the targets, and a run's line in the tables."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from latency_conditions import D_TARGET, TIP_TARGET

import hqp
from hqp.sim.run import RunResult
from hqp.sim.run import simulate as run_scenario


def scenario(data: dict, base: Path) -> hqp.Scenario:
    """The scenario of ``data`` (relative paths from ``base``)."""
    return hqp.parse_scenario(data, "latency_study", base)


def simulate(data: dict, base: Path) -> RunResult:
    """A closed-loop run of ``data`` (its backend, its observer's torque as it says)."""
    return run_scenario(scenario(data, base))


KEYS = [
    "stable",
    "rcm_distance_max_m",
    "rcm_distance_max_collision_m",
    "tooltip_error_max_m",
    "posture_deflection_max_deg",
    "posture_recovery_error_deg",
    "tau_c_peak_nm",
    "collision_external_torque_peak_nm",
    "fixture_penetration_max_m",
    "joint_limit_margin_min_deg",
    "joint_velocity_ratio_max",
    "torque_saturation_fraction",
    "solver_failures",
    "packets_lost",
    "stop_reason",
]


def numbers(result: RunResult, data: dict | None = None) -> dict:
    out = {k: result.summary.get(k) for k in KEYS}
    out["passes"] = passes(out)
    allowed = None if data is None else allowed_tip_error(result, data)
    if allowed is not None:  # (a fixture refuses part of the reference: judged against the rest)
        out["tooltip_error_vs_allowed_max_m"] = allowed
        out["passes"] = passes(out | {"tooltip_error_max_m": allowed})
    return out


def measure(data: dict, base: Path) -> dict:
    """``numbers`` of a run of ``data``."""
    return numbers(simulate(data, base), data)


def allowed_tip_error(result: RunResult, data: dict) -> float | None:
    """With a plane fixture on the tip: the tip's largest distance from its reference moved
    onto the plane where the reference is beyond it (what the fixture allows) [m]; else None."""
    planes = [t for t in data["controller"]["stack"] if t["type"] == "plane_fixture"]
    if not planes or not len(result.log["t"]):
        return None
    ref = result.log["tooltip_ref"].copy()
    for plane in planes:
        n = np.asarray(plane["normal"], dtype=float)
        n /= np.linalg.norm(n)
        h = (ref - np.asarray(plane["point"], dtype=float)) @ n
        ref -= np.minimum(h, 0.0)[:, None] * n
    return float(np.linalg.norm(ref - result.log["tooltip"], axis=1).max())


def passes(s: dict) -> bool:
    """The target: stable, D max ≤ 0.5 mm, tip error max ≤ 2 mm."""
    return bool(
        s["stable"]
        and s["rcm_distance_max_m"] is not None
        and s["rcm_distance_max_m"] <= D_TARGET
        and s["tooltip_error_max_m"] is not None
        and s["tooltip_error_max_m"] <= TIP_TARGET
    )


def line(label: str, s: dict) -> str:
    def mm(k, width=6):
        return " " * (width - 1) + "-" if s.get(k) is None else f"{1e3 * s[k]:{width}.3f}"

    def f(k, fmt):
        return "-" if s.get(k) is None else format(s[k], fmt)

    pen = s.get("fixture_penetration_max_m")
    extra = "" if pen is None else f" pen {1e3 * pen:.4f}"
    if s.get("tooltip_error_vs_allowed_max_m") is not None:
        extra += f" tip/allowed {1e3 * s['tooltip_error_vs_allowed_max_m']:.3f}"
    why = "" if s["stable"] else "  " + s["stop_reason"][:60]
    return (
        f"{label:44s} {'pass' if s.get('passes') else 'FAIL'} {s['stable']!s:5s} "
        f"D {mm('rcm_distance_max_m')} tip {mm('tooltip_error_max_m')} "
        f"post {f('posture_deflection_max_deg', '5.2f')} "
        f"rec {f('posture_recovery_error_deg', '6.3f')} "
        f"tau {f('tau_c_peak_nm', '5.1f')}{extra}{why}"
    )


def rounded(x):
    """A float to 4 decimals (the JSON's numbers), anything else as it is."""
    return round(x, 4) if isinstance(x, float) else x
