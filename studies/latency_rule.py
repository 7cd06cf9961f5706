"""(b) of the latency study (``latency.py``): the bandwidth rule's gains per level from the
inertias of (a), and a level's gains checked against it."""

from __future__ import annotations

import json
import math

import numpy as np
from latency_conditions import K_O, K_O_MAX, LATERAL_ZETA, OMEGA_MAX, PHI_M, T_BUDGET, ZETA
from latency_inertias import directions, heaviest, inertia_ranges, lightest
from latency_measure import rounded

from hqp.sim.run import RunResult
from hqp.tasks.gains import gain_matrix


def phase_margin(K: float, D: float, L: float, T: float = T_BUDGET) -> tuple[float, float]:
    """The crossover [rad/s] and phase margin [deg] of (D s + K) e^(−sT) / (L s²)."""
    a, w2 = D / L, K / L
    wc = math.sqrt(0.5 * (a * a + math.sqrt(a**4 + 4.0 * w2 * w2)))
    return wc, math.degrees(math.atan2(a * wc, w2) - wc * T)


def check_level(task: dict, level: dict, heavy: dict | None = None) -> dict:
    """A level's gains against the rule over the samples (every free direction of each; a
    latched posture's stiffness from its latch on): the
    largest rate of Λ⁻¹D (ω_c, the lightest plant), the lowest damping ratio (the heaviest
    plant, ``heavy``, if given) and the exact phase margin where the crossover is highest (the
    direction the latency limits; the lightest plant)."""
    out = {"rate_max": 0.0, "zeta_min": math.inf, "crossover_max": 0.0}
    reference = task.get("reference") or {}
    # a latched posture has no stiffness until it latches (q_d = q): only its damping then
    springs_from = reference.get("t_latch", 0.0) if reference.get("type") == "latch" else 0.0
    for which, samples in (("light", level), ("heavy", heavy or level)):
        for t, Linv, M in zip(samples["t"], samples["Linv"], samples["M"], strict=True):
            m = Linv.shape[0]
            K = gain_matrix(task["stiffness"], m, "stiffness")
            posture = task["type"] == "joint_compliance"
            D = task["damping_ratio"] * M if posture else gain_matrix(task["damping"], m, "damping")
            lam, V = directions(Linv)
            if which == "light" and lam.size:
                rate = float(np.linalg.eigvals(Linv @ D).real.max())
                if rate > out["rate_max"]:
                    out["rate_max"], out["t_rate"] = rate, t
            for j in range(lam.size if t >= springs_from else 0):
                v, L = V[:, j], float(lam[j])
                Kj = float(v @ K @ v)
                Dj = task["damping_ratio"] * L if posture else float(v @ D @ v)
                if Kj <= 0.0:
                    continue
                if which == "heavy":
                    zeta = Dj / (2.0 * math.sqrt(Kj * L))
                    if zeta < out["zeta_min"]:
                        out["zeta_min"], out["t_zeta"], out["lambda_zeta"] = zeta, t, L
                else:
                    wc, pm = phase_margin(Kj, Dj, L)
                    if wc > out["crossover_max"]:
                        out["crossover_max"], out["pm_deg"], out["lambda_pm"] = wc, pm, L
    return out


def rule(name: str, data: dict, samples: dict, light: float, heavy: float, t_lat: float) -> dict:
    """The gains the rule gives each level (see the module's docstring), from the samples of
    the lightest and the heaviest plant; ``t_lat``: when the nominal run's lateral tip error
    peaks."""
    stack = {task["name"]: task for task in data["controller"]["stack"]}
    out: dict = {"omega_max": OMEGA_MAX, "T_s": T_BUDGET, "phi_m_deg": math.degrees(PHI_M)}
    lo, hi = samples[light], samples[heavy]
    if "rcm" in lo:
        L_min, L_max = lightest(lo["rcm"]), heaviest(hi["rcm"])
        D = OMEGA_MAX * L_min
        out["rcm"] = {
            "Lambda_min": L_min,
            "Lambda_max": L_max,
            "damping": D,
            "stiffness": D * D / (4.0 * ZETA**2 * L_max),
        }
    if "tool_tip" in lo:
        tip = stack["tool_tip"]
        K = float(np.mean(np.diag(gain_matrix(tip["stiffness"], 3, "stiffness"))))
        axis = insertion_axis(tip["reference"])
        ranges = inertia_ranges(lo["tool_tip"])
        k = int(np.argmin(np.abs(np.asarray(hi["tool_tip"]["t"]) - t_lat)))
        lam, _ = directions(hi["tool_tip"]["Linv"][k])
        L_lat = float(lam[-1])  # the heavier lateral direction at t_lat
        zeta_lat = LATERAL_ZETA.get(name, ZETA)
        D_lat = 2.0 * zeta_lat * math.sqrt(K * L_lat)
        D_ax = _largest_axial(lo["tool_tip"], axis, D_lat)
        out["tool_tip"] = {
            "Lambda_axial_min": lightest(lo["tool_tip"]),
            "Lambda_lateral_min": ranges[1]["min"] if len(ranges) > 1 else None,
            "t_lateral_error_peak": t_lat,
            "Lambda_lateral_at_peak": L_lat,
            "zeta_lateral": zeta_lat,
            "stiffness": K,
            "axis": axis.tolist(),
            "damping_lateral": D_lat,
            "damping_axial": D_ax,
            "damping_axial_alone": OMEGA_MAX * lightest(lo["tool_tip"]),
            "damping_matrix": damping_matrix(axis, D_ax, D_lat).tolist(),
        }
    if "posture" in lo:
        post = stack["posture"]
        d = float(post["damping_ratio"])
        roll = lightest(lo["posture"])
        out["posture"] = {
            "damping_ratio": d,
            "Lambda_min": roll,
            "stiffness_lightest": d * d * roll / (4.0 * ZETA**2),
        }
    out["observer_gain_max"] = K_O_MAX
    out["observer_gain"] = K_O
    return out


def insertion_axis(reference: dict) -> np.ndarray:
    """The unit direction of the tip reference's first move (the insertion, along the shaft)."""
    ref = reference["segments"][0] if reference["type"] == "sequence" else reference
    if ref["type"] == "min_jerk_waypoints":
        start, goal = ref["points"][0], ref["points"][1]
    else:
        start, goal = ref["start"], ref["goal"]
    a = np.asarray(goal, dtype=float) - np.asarray(start, dtype=float)
    return a / np.linalg.norm(a)


def damping_matrix(axis: np.ndarray, axial: float, lateral: float) -> np.ndarray:
    """D = axial a aᵀ + lateral (I − a aᵀ)."""
    return lateral * np.eye(3) + (axial - lateral) * np.outer(axis, axis)


def _largest_axial(level: dict, axis: np.ndarray, lateral: float) -> float:
    """The largest axial damping with which Λ⁻¹ D's largest rate over the samples is ≤ ω_max
    (the lateral one given): bisection."""

    def rate(axial: float) -> float:
        D = damping_matrix(axis, axial, lateral)
        return max(float(np.linalg.eigvals(L @ D).real.max()) for L in level["Linv"])

    lo, hi = 0.0, OMEGA_MAX * min(directions(L)[0][0] for L in level["Linv"])
    if rate(lo) > OMEGA_MAX:
        return 0.0
    if rate(hi) <= OMEGA_MAX:
        return hi
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if rate(mid) <= OMEGA_MAX else (lo, mid)
    return lo


def lateral_error_peak(result: RunResult, axis: np.ndarray) -> float:
    """When the tip error's component across ``axis`` is largest [s]."""
    e = result.log["tooltip_ref"] - result.log["tooltip"]
    lateral = e - np.outer(e @ axis, axis)
    return float(result.log["t"][int(np.argmax(np.linalg.norm(lateral, axis=1)))])


def rule_and_checks(name: str, data: dict, today: dict, inertias: tuple) -> tuple[dict, dict]:
    """(b): the rule's gains for ``data`` from (a)'s ``inertias`` (the nominal run, the samples
    per payload mass, the masses), and today's and the file's gains against it, printed."""
    nominal_today, samples, masses = inertias
    light, heavy = masses[0], masses[-1]
    tip = next((t for t in data["controller"]["stack"] if t["name"] == "tool_tip"), None)
    t_lat = lateral_error_peak(nominal_today, insertion_axis(tip["reference"])) if tip else 0.0
    gains = rule(name, data, samples, light, heavy, t_lat)
    print(
        f"(b) rule: T = {T_BUDGET * 1e3:g} ms, phi_m = {math.degrees(PHI_M):g} deg -> "
        f"omega_max = {OMEGA_MAX:.0f} rad/s, zeta >= {ZETA:g}, K_O = {K_O:g} 1/s (<= {K_O_MAX:g})"
    )
    levels = {k: v for k, v in gains.items() if isinstance(v, dict)}
    print("    " + json.dumps(levels, default=rounded))
    checks = {}
    for label, d in (("today", today), ("retuned", data)):
        checks[label] = {
            task["name"]: check_level(
                task, samples[light][task["name"]], samples[heavy][task["name"]]
            )
            for task in d["controller"]["stack"]
            if task["name"] in samples[light] and "stiffness" in task
        }
        for lvl, c in checks[label].items():
            print(
                f"    {label:8s} {lvl:10s} rate max {c['rate_max']:6.1f} rad/s (<= "
                f"{OMEGA_MAX:.0f}), zeta min {c['zeta_min']:.2f} (Lambda "
                f"{c.get('lambda_zeta', math.nan):.4g}), highest crossover "
                f"{c['crossover_max']:.0f} rad/s: exact PM {c.get('pm_deg', math.nan):.1f} deg "
                f"(Lambda {c.get('lambda_pm', math.nan):.4g})"
            )
    return gains, checks
