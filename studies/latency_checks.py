"""(d) and (e) of the latency study (``latency.py``), and its cross-check: the delay model
where it predicts instability, the tip's lateral damping chosen by the runs, and the reported
torque in the Python tick against the compiled tick."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from common import apply, load_data
from latency_conditions import (
    CONDITIONS,
    D_TARGET,
    LATENCY,
    LATERAL_ZETA,
    LATERAL_ZETAS,
    PERIOD,
    T_BUDGET,
    TIP_TARGET,
    TODAY,
    conditions,
)
from latency_measure import line, measure, numbers, simulate
from latency_rule import damping_matrix


def lateral_damping(name: str, data: dict, base: Path, tip_rule: dict) -> dict:
    """(e) The tip's lateral damping ratio at the lateral error's peak, for a file where ζ = 1
    misses the target: each of ``LATERAL_ZETAS`` under the six combined runs; the score of a
    ratio is its worst run's max(D max / 0.5 mm, tip error max / 2 mm) (below 1: every run
    passes), and the file's ratio should be the lowest score's."""
    K, L = tip_rule["stiffness"], tip_rule["Lambda_lateral_at_peak"]
    axis = np.asarray(tip_rule["axis"])
    axial = damping_matrix(axis, 1.0, 0.0)  # (a aᵀ: the file's axial damping is kept)
    D_file = np.asarray(
        next(t for t in data["controller"]["stack"] if t["name"] == "tool_tip")["damping"]
    )
    D_axial = float(axis @ D_file @ axis)
    base_data = apply(data, {"controller.external_torque.observer_torque": "reported"})
    rows: dict = {}
    print("(e) lateral damping: the tip's damping ratio across the shaft at the error peak")
    for zeta in LATERAL_ZETAS:
        D_lat = round(2.0 * zeta * math.sqrt(K * L), -1)
        D = D_axial * axial + D_lat * (np.eye(3) - axial)
        dd = apply(base_data, {"controller.stack.@tool_tip.damping": D.tolist()})
        worst_D = worst_tip = 0.0
        stable = True
        for cond, changes in conditions(data).items():
            if cond == "nominal":
                continue
            s = measure(apply(dd, changes), base)
            tip = s.get("tooltip_error_vs_allowed_max_m", s["tooltip_error_max_m"])
            stable &= bool(s["stable"])
            worst_D = max(worst_D, s["rcm_distance_max_m"] or math.inf)
            worst_tip = max(worst_tip, tip if tip is not None else math.inf)
        nominal = measure(dd, base)
        score = max(worst_D / D_TARGET, worst_tip / TIP_TARGET) if stable else math.inf
        rows[f"{zeta:g}"] = {
            "damping_lateral": D_lat,
            "stable": stable,
            "D_max_mm": 1e3 * worst_D,
            "tip_error_max_mm": 1e3 * worst_tip,
            "score": score,
            "nominal_tip_error_mm": 1e3
            * nominal.get("tooltip_error_vs_allowed_max_m", nominal["tooltip_error_max_m"]),
        }
        print(
            f"    zeta {zeta:4g}: D_lat {D_lat:6.0f} N s/m; worst of the condition D "
            f"{1e3 * worst_D:.3f} mm, tip {1e3 * worst_tip:.3f} mm, score {score:.3f}; nominal "
            f"tip {rows[f'{zeta:g}']['nominal_tip_error_mm']:.3f} mm",
            flush=True,
        )
    best = min(rows, key=lambda z: rows[z]["score"])
    print(f"    lowest score: zeta {best} (the file's: {LATERAL_ZETA[name]:g})")
    return {"rows": rows, "best": float(best), "file": LATERAL_ZETA[name]}


def calibration() -> dict:
    """The rule's delay model checked where it predicts instability: paper_improved (today's
    gains, the payload, the reported torque) at 3 ms latency alone, the RCM's and the tip's
    damping raised past ω_c T = 90° (D = (π / 2T) Λ_min)."""
    data, base = load_data("paper_improved")
    d = apply(
        data,
        TODAY["paper_improved"]
        | {
            "controller.external_torque.observer_torque": "reported",
            "simulation.link": {"command_latency": LATENCY},
        },
    )
    out = {"predicted_crossover_at_0_margin_rad_s": math.pi / (2.0 * T_BUDGET)}
    w0 = out["predicted_crossover_at_0_margin_rad_s"]
    print(f"\n=== the delay model: 90 deg of phase lost at {w0:.0f} rad/s")
    for path, values in (
        ("controller.stack.@rcm.damping", (200.0, 250.0, 300.0)),
        ("controller.stack.@tool_tip.damping", (3000.0, 3500.0, 4500.0)),
    ):
        for value in values:
            r = simulate(apply(d, {path: value}), base)
            s = numbers(r)
            t, v = r.log["t"], r.log["qdot"]
            late = t >= 1.8
            x = v[late] - v[late].mean(axis=0)
            spectrum = np.abs(np.fft.rfft(x * np.hanning(len(x))[:, None], axis=0)).sum(axis=1)
            f = np.fft.rfftfreq(len(x), PERIOD)
            s["oscillation_hz"] = float(f[1 + int(np.argmax(spectrum[1:]))])
            out[f"{path}={value:g}"] = s
            label = f"{path.split('.')[-2]} D={value:g}"
            print(f"    {line(label, s)}  peak {s['oscillation_hz']:.1f} Hz")
    return out


def cross_check() -> dict:
    """The reported torque in the Python tick against the compiled tick: paper_improved.yaml as
    retuned, under the combined condition and 3 ms latency alone (the same runs, to rounding)."""
    data, base = load_data("paper_improved")
    out = {}
    print("\n=== the reported torque, the Python tick against the compiled tick (paper_improved)")
    for cond, changes in (
        ("combined+0.2kg_seed0", CONDITIONS["combined+0.2kg_seed0"]),
        ("latency_3ms", {"simulation.link": {"command_latency": LATENCY}}),
    ):
        runs = {
            backend: simulate(apply(data, changes | {"controller.backend": backend}), base)
            for backend in ("python", "compiled")
        }
        python, compiled = runs["python"], runs["compiled"]
        diff = {
            k: float(np.abs(python.log[k] - compiled.log[k]).max())
            for k in ("q", "tau_c", "rcm_distance")
        }
        out[cond] = {
            backend: numbers(run) | {"backend": run.summary["backend"]}
            for backend, run in runs.items()
        } | {"max_abs_difference": diff}
        for backend in runs:
            label = f"{cond} {backend} ({out[cond][backend]['backend']})"
            print(f"    {line(label, out[cond][backend])}")
        print(f"    largest differences: {diff}")
    return out
