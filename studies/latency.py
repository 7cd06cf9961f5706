"""Latency study: the improved stacks retuned for a real arm's fieldbus (README, "Real-arm
conditions" and "Stability margins").

    python studies/latency.py                 # everything: tables, studies/latency.json
    python studies/latency.py CONFIG ...      # only these (names of configs/), same tables
    python studies/latency.py rule [CONFIG ...] # (a) and (b) only
    python studies/latency.py try CONFIG [reported|commanded] '{"dotted.path": value}' ...
                                              # ad-hoc variants of one YAML, a line each

For each improved configuration (configs/paper_improved.yaml, torque_limited.yaml,
lateral.yaml, virtual_fixture.yaml, panda_rcm.yaml), as this checkout has it (retuned), and
with today's gains (``TODAY``, main's values put back into the same file):

(a) **The task-space inertias along the nominal run** (today's gains, the nominal payload):
    every 20 ms, each level's Λ_{i|N} = (J_i M⁻¹ N_i J_iᵀ)⁻¹ in the null space of the equality
    levels above it (the rows the solver itself uses; the fixture's exact row), its eigenvalues
    sorted, each one's smallest and largest over the run; a direction the levels above block
    (an eigenvalue of J_i M⁻¹ N_i J_iᵀ below 1e-6 of J_i M⁻¹ J_iᵀ's largest) is left out. They
    are evaluated for the plant's payload 20 % lighter and heavier too (the lightest plant sets
    the damping bounds, the heaviest the damping ratios).
(b) **The bandwidth rule.** A velocity loop whose crossover is ω_c and whose torque acts T late
    keeps the phase margin 90° − ω_c T. T = the command latency + half the zero-order hold =
    3.5 ms; with φ_m = 45° the crossover may reach ω_max = φ_m / T = 224 rad/s. At 45° the loop
    also keeps a delay margin of φ_m / ω_max = T = 3.5 ms: a burst of up to 3 lost packets (the
    drives hold the last command: 3 ms more delay) does not use it up. Per level:
      - damping: the largest rate of Λ⁻¹ D over the run (its generalized eigenvalues, ω_c in
        each direction; D / Λ_min for a scalar D) at most ω_max: D ≤ ω_max Λ_min;
      - stiffness: the damping ratio ζ = D / (2 √(K Λ)) ≥ 1 in the direction where it is
        lowest: the heaviest for a constant D (K ≤ D² / (4 Λ_max)), the lightest for the
        posture's D_j = d_j M (ζ = d_j √(Λ / K) / 2, so K ≤ d_j² Λ_min / 4);
      - the tool tip's stiffness is the iiwa's Cartesian-impedance limit (kept); its pivoting
        (lateral) directions are damped critically (ζ = 1) where the insertion's lateral error
        peaks (their heavier Λ there; ζ from (e) where that misses), its axial direction as
        much as the rate bound leaves;
      - the momentum observer integrating the reported torque has no latency inside its loop;
        its discrete pole is 1 − K_O Δt, non-negative (no ringing) up to K_O = 1/Δt = 1000 1/s.
        Its bandwidth is set at twice the fastest loop it serves, K_O = 2 ω_max = 448 → 500
        1/s: faster shortens a lag the loops no longer see, and passes more of the velocity
        noise (its estimate differentiates M q̇: the noise in it grows as K_O). The runs check
        200, 500 and 1000, without noise and with the sweep's (σ 0.01° on q, 0.5°/s on q̇).
    The exact phase margin of (D s + K) e^(−sT) / (Λ s²) in every direction and sample is
    printed as a check (the stiffness's lead and lag included).
(c) **The runs**, nominal and under the combined condition (3 ms command latency, 1 % of the
    packets lost in bursts of up to 3, Coulomb friction 1 N m on every joint, the payload 20 %
    off either way, loss seeds 0, 1, 2), with today's gains and the retuned ones, each with the
    momentum observer integrating the torque it commanded (today's) and the torque the drives
    report having applied (``controller.external_torque.observer_torque: reported``); and 30 s
    at 3 ms latency alone (a slow oscillation needs longer than the 6 s to show); the observer
    gain at 200, 500 and 1000 1/s; the retuned gains with the tool off the flange (both models:
    the inertias they were designed on are gone), or, for a file without a payload
    (torque_limited.yaml, whose derated A4 cannot hold 1 kg), the study's payload and its
    gravity torque against the limits.
(d) **The delay model checked** where it predicts instability (``calibration``): the RCM's and
    the tip's damping raised past ω_c T = 90° in paper_improved at 3 ms latency.
(e) **The lateral damping** (``lateral_damping``), for a file where ζ = 1 across the shaft misses
    the target (``LATERAL_ZETA``: virtual_fixture.yaml, 2.04 mm): the rate bound leaves the
    lateral damping far more room (ω_max Λ_lateral,min), but the joints' dry friction under
    the latency does not, so the ratio is chosen by the runs: of ζ = 1, 1.25, 1.5, 1.75, the one
    whose worst combined run is furthest inside the criteria (max(D / 0.5 mm, tip / 2 mm)).

virtual_fixture's tip error is large by design (its reference overshoots the plane by 5 mm,
which the fixture refuses); it is judged by D, by how deep the tip goes into the plane, and by
the tip's error from its reference moved back onto the plane where it lies beyond it. Its
``compensate_levels`` is 3 (the RCM, the plane, the tip): the plane, an inequality level, adds
no equality rows in the cascade, so main's 2 kept the external torque out of the RCM alone;
``VARIANTS`` runs the retuned file with 2.
The reported torque is hqp's own (``controller.external_torque.observer_torque: reported``: the
run loop passes the torque the plant was given over the last period, what FRI and libfranka
echo); ``cross_check`` runs paper_improved under the condition in the Python and the compiled
tick (the same runs, to rounding). With no latency and no loss the reported torque is the
commanded one. The parts of the study: ``latency_conditions`` (the design point, the condition,
today's gains), ``latency_measure`` (a run's numbers), ``latency_inertias`` (a), ``latency_rule``
(b), ``latency_runs`` (c), ``latency_checks`` (d), (e) and the cross-check.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

from common import STUDIES, apply, load_data, write_json
from latency_checks import calibration, cross_check, lateral_damping
from latency_conditions import (
    K_O,
    K_O_MAX,
    LATERAL_ZETA,
    OMEGA_MAX,
    PAYLOAD,
    PAYLOAD_ERROR,
    PHI_M,
    SEEDS,
    T_BUDGET,
    TODAY,
    ZETA,
    combined,
)
from latency_inertias import along_nominal_run, inertia_ranges
from latency_measure import line, measure, numbers, rounded, simulate
from latency_rule import rule_and_checks
from latency_runs import (
    condition_runs,
    observer_gain_runs,
    payload_runs,
    summary_rows,
    variant_runs,
)

from hqp.sim.summary import machine_description

OUT = STUDIES / "latency.json"
#: the configurations studied (names of configs/)
STUDIED = ["paper_improved", "torque_limited", "lateral", "virtual_fixture", "panda_rcm"]


def study(name: str, runs_too: bool = True) -> dict:
    """(a), (b) and, with ``runs_too``, (c) and (e) of configs/<name>.yaml."""
    data, base = load_data(name)
    today = apply(data, TODAY[name])
    reported = data["controller"]["external_torque"].get("observer_torque") == "reported"
    print(f"\n=== {name} ({'reported' if reported else 'commanded'} torque in the file)")
    out: dict = {"file": f"configs/{name}.yaml"}
    start = time.perf_counter()
    inertias = along_nominal_run(data, today, base)
    nominal_today, samples, masses = inertias
    out["inertias"] = {
        f"payload_{m:g}kg": {lvl: inertia_ranges(s) for lvl, s in samples[m].items()}
        for m in masses
    }
    out["rule"], out["checks"] = rule_and_checks(name, data, today, inertias)
    if not runs_too:
        return out
    runs: dict = {}
    print("(c) runs (D, tip in mm; posture deflection, recovery in deg; peak tau_c in N m)")
    shipped = apply(
        today, {"robot.payload": None, "controller.external_torque.observer_torque": None}
    )
    runs["shipped/nominal"] = measure(shipped, base)
    print("    " + line("shipped (no payload)/nominal", runs["shipped/nominal"]))
    condition_runs(runs, today, data, base)
    observer_gain_runs(runs, data, base)
    variant_runs(runs, name, data, base)
    gravity = payload_runs(runs, data, base, nominal_today)
    if gravity is not None:
        out["payload_gravity"] = gravity
    out["runs"] = runs
    out["summary"] = summary_rows(runs)
    if name in LATERAL_ZETA:
        out["lateral_damping"] = lateral_damping(name, data, base, out["rule"]["tool_tip"])
    out["wall_time_s"] = time.perf_counter() - start
    return out


def try_variants(argv: list[str]) -> None:
    """``try CONFIG [reported|commanded] CHANGES...``: a line per JSON object of dotted-path
    changes (``"today": true`` for today's gains; ``"combined"``/``"combined-"``: the seed of
    the combined condition, the payload error + or −)."""
    data, base = load_data(argv[0])
    mode = argv[1] if len(argv) > 1 and argv[1] in ("reported", "commanded") else None
    specs = argv[2:] if mode else argv[1:]
    if mode:
        data = apply(data, {"controller.external_torque.observer_torque": mode})
    for spec in specs or ["{}"]:
        changes = json.loads(spec)
        d = data
        if changes.pop("today", None):
            d = apply(d, TODAY[Path(argv[0]).stem])
        for key in ("combined", "combined-"):  # shorthand for the condition: the seed
            if key in changes:
                seed = changes.pop(key)
                changes = combined(-1.0 if key.endswith("-") else 1.0, seed) | changes
        d = apply(d, changes)
        print(line(spec[:44], numbers(simulate(d, base), d)), flush=True)


def print_tables(results: dict) -> None:
    """The nominal runs and the worst over the combined runs, per configuration."""
    print("\nnominal (D, tip [mm], posture deflection, recovery [deg], peak tau_c [N m]):")
    for name, r in results["configs"].items():
        for key in ("shipped/nominal", "today/commanded/nominal", "retuned/commanded/nominal"):
            print(f"    {name:16s} {line(key, r['runs'][key])}")
    print("\nworst over the combined runs (D max, tip error max [mm], stable, passes/runs):")
    for name, r in results["configs"].items():
        for key, row in r["summary"].items():
            allowed = row.get("tip_error_vs_allowed_max_mm")
            extra = "" if allowed is None else f" (vs what the fixture allows {allowed:.3f})"
            print(
                f"    {name:16s} {key:20s} D {row['D_max_mm']:6.3f} tip "
                f"{row['tip_error_max_mm']:6.3f}{extra} stable {row['stable']!s:5s} "
                f"{row['passes']}/{row['runs']}"
            )


def main(argv: list[str]) -> int:
    if argv[:1] in (["-h"], ["--help"]):
        print(__doc__)
        return 0
    if argv[:1] == ["try"]:
        try_variants(argv[1:])
        return 0
    if argv[:1] == ["rule"]:
        for name in argv[1:] or STUDIED:
            study(name, runs_too=False)
        return 0
    names = argv or STUDIED
    results = json.loads(OUT.read_text()) if OUT.exists() and argv else {}
    results["rule"] = {
        "T_s": T_BUDGET, "phi_m_deg": math.degrees(PHI_M), "omega_max_rad_s": OMEGA_MAX,
        "zeta": ZETA, "observer_gain_max": K_O_MAX, "observer_gain": K_O, "payload": PAYLOAD,
        "payload_error_kg": PAYLOAD_ERROR, "seeds": SEEDS, "reported_torque": "native",
    }  # fmt: skip
    results.setdefault("configs", {})
    for name in names:
        results["configs"][name] = study(name)
        write_json(OUT, results, indent=1, default=rounded)
    if not argv:
        results["calibration"] = calibration()
        results["cross_check"] = cross_check()
    results["machine"] = machine_description()
    write_json(OUT, results, indent=1, default=rounded)
    print_tables(results)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
