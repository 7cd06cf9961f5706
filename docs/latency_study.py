"""Latency study: the improved stacks retuned for a real arm's fieldbus (README, "Real-arm
conditions" and "Stability margins").

    python docs/latency_study.py                 # everything: tables, docs/latency_study.json
    python docs/latency_study.py CONFIG ...      # only these (names of configs/), same tables
    python docs/latency_study.py rule [CONFIG ...] # (a) and (b) only
    python docs/latency_study.py try CONFIG [reported|commanded] '{"dotted.path": value}' ...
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

The reported torque: where the installed hqp has ``observer_torque`` the runs use it (the
file's backend, the compiled tick); otherwise, or with ``--emulate``, it is emulated: the Python
tick runs and, before each tick, the controller's record of its previous command is replaced by
the torque the plant was given over that period (what FRI and libfranka echo). ``cross_check``
runs both on paper_improved under the condition (the same runs, to rounding). With no latency
and no loss the reported torque is the commanded one. The configurations are read from this
checkout's configs/ (data), whatever checkout the installed hqp package comes from.
"""

from __future__ import annotations

import copy
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import yaml

import hqp
from hqp.config.build import build_controller
from hqp.core.contract import augmented_jacobians
from hqp.core.linalg import whiten
from hqp.sim.mujoco_plant import Plant
from hqp.sim.mujoco_plant import run as runmod

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "latency_study.json"
CONFIGS = ["paper_improved", "torque_limited", "lateral", "virtual_fixture", "panda_rcm"]

# -- the rule --------------------------------------------------------------------------------
PERIOD = 0.001  # [s] the control period (every configuration's)
LATENCY = 3  # [periods] the command latency the gains are designed for
T_BUDGET = (LATENCY + 0.5) * PERIOD  # [s] the latency + half the zero-order hold
PHI_M = math.radians(45.0)  # the phase margin kept at the crossover
OMEGA_MAX = PHI_M / T_BUDGET  # [rad/s] 224: the largest crossover
ZETA = 1.0  # the damping ratio kept where it is lowest
#: the tool tip's lateral damping ratio at the insertion's lateral error peak, where ζ = 1
#: misses the target under the condition: of ``LATERAL_ZETAS``, the one whose worst combined
#: run is furthest inside the criteria (``lateral_damping``)
LATERAL_ZETA = {"virtual_fixture": 1.25}
LATERAL_ZETAS = (1.0, 1.25, 1.5, 1.75)
K_O_MAX = 1.0 / PERIOD  # [1/s] the observer's pole 1 - K_O dt at 0
K_O = 500.0  # [1/s] the observer's gain: 2 OMEGA_MAX = 448, rounded up
#: the sweep's measurement noise (hqp.apps.sweep's defaults), for the observer-gain runs
NOISE = {"simulation.noise": {"q_std_deg": 0.01, "qdot_std_deg_s": 0.5, "seed": 0}}
#: a direction whose J M⁻¹ N Jᵀ eigenvalue is below this fraction of J M⁻¹ Jᵀ's largest is
#: blocked by the levels above (its Λ unbounded): left out
BLOCKED = 1e-6
SAMPLE = 0.02  # [s] between the samples of the inertias along a run

# -- the condition ---------------------------------------------------------------------------
PAYLOAD = {"mass": 1.0, "com": [0.0, 0.0, 0.05]}  # an instrument and its drive on the flange
PAYLOAD_ERROR = 0.2  # [kg]: 20 % of it, either way
SEEDS = [0, 1, 2]  # of the packet losses
D_TARGET, TIP_TARGET = 0.5e-3, 2.0e-3  # [m]


def payload_mass(data: dict) -> float:
    """The payload the controller knows [kg] (0 without one)."""
    return float((data["robot"].get("payload") or {}).get("mass", 0.0))


def conditions(data: dict) -> dict:
    """``CONDITIONS`` less those whose plant payload would be negative (no nominal payload)."""
    m0 = payload_mass(data)
    return {
        k: v
        for k, v in CONDITIONS.items()
        if not v or m0 + v["simulation.plant"]["payload_error"]["mass"] >= 0.0
    }


def combined(sign: float, seed: int) -> dict:
    """The dotted-path changes of the combined condition (the payload error's sign, the seed)."""
    return {
        "simulation.link": {
            "command_latency": LATENCY,
            "packet_loss": 0.01,
            "max_burst": 3,
            "seed": seed,
        },
        "simulation.plant": {
            "coulomb_friction": 1.0,
            "payload_error": {"mass": sign * PAYLOAD_ERROR, "com": [0.0, 0.0, 0.0]},
        },
    }


CONDITIONS = {"nominal": {}} | {
    f"combined{'+' if s > 0 else '-'}{PAYLOAD_ERROR:g}kg_seed{seed}": combined(s, seed)
    for s in (1.0, -1.0)
    for seed in SEEDS
}
LATENCY_30S = {"simulation.link": {"command_latency": LATENCY}, "simulation.duration": 30.0}

#: other changes of a retuned file, each run alone on top of it (name: changes)
VARIANTS = {
    "virtual_fixture": {"compensate_levels=2": {"controller.external_torque.compensate_levels": 2}},
}

#: today's gains (main's configs/*.yaml before this retuning), as changes of the retuned file;
#: "@name" picks the stack entry of that name
_IIWA = {
    "controller.external_torque.observer_gain": 200.0,
    "controller.stack.@rcm.stiffness": 500.0,
    "controller.stack.@rcm.damping": 50.0,
    "controller.stack.@tool_tip.stiffness": 5000.0,
    "controller.stack.@tool_tip.damping": 1500.0,
    "controller.stack.@posture.stiffness": 100.0,
    "controller.stack.@posture.damping_ratio": 30.0,
}
TODAY = {
    "paper_improved": _IIWA,
    "torque_limited": _IIWA,
    "lateral": _IIWA | {"controller.external_torque.observer_gain": 500.0},
    "virtual_fixture": _IIWA | {"controller.external_torque.compensate_levels": 2},
    "panda_rcm": {
        "controller.external_torque.observer_gain": 200.0,
        "controller.stack.@rcm.stiffness": 620.0,
        "controller.stack.@rcm.damping": 62.0,
        "controller.stack.@tool_tip.stiffness": 3900.0,
        "controller.stack.@tool_tip.damping": 1180.0,
        "controller.stack.@posture.stiffness": 60.0,
        "controller.stack.@posture.damping_ratio": 30.0,
    },
}

# -- loading ---------------------------------------------------------------------------------


def load(name_or_path: str) -> tuple[dict, Path]:
    """The YAML data of a configuration (a name of configs/ or a path) and its folder."""
    path = Path(name_or_path)
    if not path.suffix:
        path = ROOT / "configs" / f"{name_or_path}.yaml"
    return yaml.safe_load(path.read_text()), path.parent


def apply(data: dict, changes: dict) -> dict:
    """A copy of ``data`` with each dotted path set (list items by index or ``@name``; the
    value None deletes the key)."""
    data = copy.deepcopy(data)
    for path, value in changes.items():
        node = data
        *head, last = path.split(".")
        for key in head:
            node = _child(node, key)
        if isinstance(node, list):
            node[_index(node, last)] = value
        elif value is None:
            node.pop(last, None)
        else:
            node[last] = copy.deepcopy(value)
    return data


def _index(node: list, key: str) -> int:
    if key.startswith("@"):
        return next(i for i, item in enumerate(node) if item.get("name") == key[1:])
    return int(key)


def _child(node, key: str):
    if isinstance(node, list):
        return node[_index(node, key)]
    if node.get(key) is None:
        node[key] = {}
    return node[key]


#: how the reported torque is obtained: ``native`` (hqp's ``observer_torque``, the file's
#: backend) where the installed hqp has it, else (or with ``--emulate``) ``emulated``
MODE = {"reported": "native"}


def native_reported() -> bool:
    """Whether the installed hqp knows ``controller.external_torque.observer_torque``."""
    from hqp.config.scenario import ExternalTorqueConfig

    return "observer_torque" in ExternalTorqueConfig.model_fields


def scenario(data: dict, base: Path, emulate: bool | None = None) -> tuple[hqp.Scenario, bool]:
    """The scenario of ``data`` and whether its observer's reported torque is to be emulated
    (then the key is left out of what hqp parses and the Python tick runs)."""
    data = copy.deepcopy(data)
    if emulate is None:
        emulate = MODE["reported"] == "emulated"
    external = data["controller"].get("external_torque") or {}
    if emulate or not native_reported():
        reported = external.pop("observer_torque", "commanded") == "reported"
        data["controller"]["backend"] = "python"
        return hqp.parse_scenario(data, "latency_study", base), reported
    return hqp.parse_scenario(data, "latency_study", base), False


# -- the emulated reported torque -------------------------------------------------------------
_APPLIED: dict[str, np.ndarray] = {}
_EMULATE = {"on": False}
_plant_step = Plant.step
_build_controller = runmod.build_controller


def _step(self, tau, substeps, t):  # the torque the plant is given over the period
    _APPLIED["tau"] = np.array(tau, copy=True)
    return _plant_step(self, tau, substeps, t)


def _build(*args, **kwargs):
    controller = _build_controller(*args, **kwargs)
    if _EMULATE["on"]:
        compute = controller.compute

        def echoed(t, q, v, *rest, **kw):
            if controller.last is not None and "tau" in _APPLIED:
                controller.last.tau_c = _APPLIED["tau"]  # what the drives report having applied
            return compute(t, q, v, *rest, **kw)

        controller.compute = echoed
    return controller


Plant.step = _step
runmod.build_controller = _build


def simulate(data: dict, base: Path, emulate: bool | None = None) -> runmod.RunResult:
    """A closed-loop run of ``data``, the reported torque emulated if so (``scenario``)."""
    sc, reported = scenario(data, base, emulate)
    _APPLIED.clear()
    _EMULATE["on"] = reported
    try:
        return runmod.simulate(sc)
    finally:
        _EMULATE["on"] = False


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


def numbers(result: runmod.RunResult, data: dict | None = None) -> dict:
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


def allowed_tip_error(result: runmod.RunResult, data: dict) -> float | None:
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


# -- (a) the inertias along a run --------------------------------------------------------------


def level_samples(data: dict, base: Path, result: runmod.RunResult, masses) -> dict:
    """Per payload mass and level: the samples of Λ⁻¹ = J M⁻¹ N Jᵀ over ``result``'s run (m×m,
    blocked directions zeroed) and of M, with their times."""
    log = result.log
    step = max(1, round(SAMPLE / PERIOD))
    ticks = range(0, len(log["t"]), step)
    out: dict = {}
    for mass in masses:
        payload = PAYLOAD | {"mass": mass} if mass > 0.0 else None
        sc, _ = scenario(apply(data, {"robot.payload": payload}), base, emulate=True)
        controller = build_controller(sc, backend="python")
        per_level: dict[str, dict] = {}
        for k in ticks:
            t = float(log["t"][k])
            o = controller.compute(t, log["q"][k], log["qdot"][k])
            st = controller.state
            rows = augmented_jacobians(controller.solver, o.terms, st.M_chol)
            for i, (task, term) in enumerate(zip(controller.tasks, o.terms, strict=True)):
                J = term.bound.J if term.bound is not None else term.J
                Linv = _nullspace_mobility(J, rows.basis(i), st.M_chol)
                entry = per_level.setdefault(task.name, {"t": [], "Linv": [], "M": []})
                entry["t"].append(t)
                entry["Linv"].append(Linv)
                entry["M"].append(st.M.copy())
        out[mass] = per_level
    return out


def _nullspace_mobility(J, basis, M_chol) -> np.ndarray:
    """J M⁻¹ N Jᵀ (m × m) with the blocked directions' eigenvalues set to 0."""
    Jw = whiten(J, M_chol)
    P = Jw
    if basis is not None and basis.rank:
        W = whiten(basis.B, M_chol) / basis.sigma[:, None]
        P = P - (P @ W.T) @ W
    A = P @ P.T
    scale = float(np.linalg.eigvalsh(Jw @ Jw.T).max()) if Jw.size else 0.0
    w, V = np.linalg.eigh(A)
    w = np.where(w > BLOCKED * scale, w, 0.0) if scale > 0.0 else np.zeros_like(w)
    return (V * w) @ V.T


def directions(Linv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The free directions' inertias Λ_i (ascending) and their unit directions (columns)."""
    w, V = np.linalg.eigh(Linv)
    free = w > 1e-9 * max(float(w.max()), 0.0)  # (the zeroed ones come back as rounding)
    if not w.max() > 0.0:
        free[:] = False
    lam, V = 1.0 / w[free], V[:, free]
    order = np.argsort(lam)
    return lam[order], V[:, order]


def inertia_ranges(level: dict) -> list[dict]:
    """Each sorted eigenvalue's smallest and largest value over the samples (and when), over
    the samples with the usual number of free directions (at the start, with the tip at the
    trocar, the rows above can be dependent and leave a level more)."""
    per_sample = [directions(Linv)[0] for Linv in level["Linv"]]
    counts = [len(lam) for lam in per_sample]
    usual = max(set(counts), key=counts.count)
    ranges: list[dict] = [{"min": math.inf, "max": 0.0} for _ in range(usual)]
    for t, lam in zip(level["t"], per_sample, strict=True):
        if len(lam) != usual:
            continue
        for r, x in zip(ranges, lam, strict=True):
            if x < r["min"]:
                r["min"], r["t_min"] = float(x), t
            if x > r["max"]:
                r["max"], r["t_max"] = float(x), t
    if usual < max(counts):
        ranges[0]["samples_left_out"] = sum(c != usual for c in counts)
    return ranges


def lightest(level: dict) -> float:
    """The smallest free-direction inertia over every sample."""
    return min(float(directions(Linv)[0].min()) for Linv in level["Linv"] if Linv.any())


def heaviest(level: dict) -> float:
    """The largest free-direction inertia over every sample."""
    return max(float(directions(Linv)[0].max()) for Linv in level["Linv"] if Linv.any())


# -- (b) the rule ------------------------------------------------------------------------------


def phase_margin(K: float, D: float, L: float, T: float = T_BUDGET) -> tuple[float, float]:
    """The crossover [rad/s] and phase margin [deg] of (D s + K) e^(−sT) / (L s²)."""
    a, w2 = D / L, K / L
    wc = math.sqrt(0.5 * (a * a + math.sqrt(a**4 + 4.0 * w2 * w2)))
    return wc, math.degrees(math.atan2(a * wc, w2) - wc * T)


def gain_matrix(value, m: int) -> np.ndarray:
    if isinstance(value, (int, float)):
        return float(value) * np.eye(m)
    arr = np.asarray(value, dtype=float)
    return np.diag(arr) if arr.ndim == 1 else arr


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
            K = gain_matrix(task["stiffness"], m)
            posture = task["type"] == "joint_compliance"
            D = task["damping_ratio"] * M if posture else gain_matrix(task["damping"], m)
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
        K = float(np.mean(np.diag(gain_matrix(tip["stiffness"], 3))))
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


def lateral_error_peak(result: runmod.RunResult, axis: np.ndarray) -> float:
    """When the tip error's component across ``axis`` is largest [s]."""
    e = result.log["tooltip_ref"] - result.log["tooltip"]
    lateral = e - np.outer(e @ axis, axis)
    return float(result.log["t"][int(np.argmax(np.linalg.norm(lateral, axis=1)))])


# -- the study ---------------------------------------------------------------------------------


def study(name: str, runs_too: bool = True) -> dict:
    data, base = load(name)
    today = apply(data, TODAY[name])
    reported = data["controller"]["external_torque"].get("observer_torque") == "reported"
    print(f"\n=== {name} ({'reported' if reported else 'commanded'} torque in the file)")
    out: dict = {"file": f"configs/{name}.yaml"}
    start = time.perf_counter()

    # (a) the inertias along today's nominal run, for the payload as known and 20 % off
    nominal_today = simulate(today, base)
    m0 = payload_mass(data)
    masses = tuple(sorted({max(m0 - PAYLOAD_ERROR, 0.0), m0, m0 + PAYLOAD_ERROR}))
    samples = level_samples(today, base, nominal_today, masses)
    light, heavy = masses[0], masses[-1]
    out["inertias"] = {
        f"payload_{m:g}kg": {lvl: inertia_ranges(s) for lvl, s in samples[m].items()}
        for m in masses
    }
    print(
        f"(a) task-space inertias along today's nominal run (every {SAMPLE * 1e3:g} ms), "
        f"per direction (ascending), min-max; plant payload "
        f"{' / '.join(f'{m:g}' for m in masses)} kg"
    )
    for lvl in samples[m0]:
        per_mass = [inertia_ranges(samples[m][lvl]) for m in masses]
        text = "; ".join(
            " / ".join(f"{r[j]['min']:.4g}-{r[j]['max']:.4g}" for r in per_mass)
            for j in range(min(len(r) for r in per_mass))
        )
        print(f"    {lvl:12s} {text}")

    # (b) the rule, and the file's gains (and today's) against it
    tip = next((t for t in data["controller"]["stack"] if t["name"] == "tool_tip"), None)
    t_lat = lateral_error_peak(nominal_today, insertion_axis(tip["reference"])) if tip else 0.0
    out["rule"] = rule(name, data, samples, light, heavy, t_lat)
    print(
        f"(b) rule: T = {T_BUDGET * 1e3:g} ms, phi_m = {math.degrees(PHI_M):g} deg -> "
        f"omega_max = {OMEGA_MAX:.0f} rad/s, zeta >= {ZETA:g}, K_O = {K_O:g} 1/s (<= {K_O_MAX:g})"
    )
    print(
        "    "
        + json.dumps({k: v for k, v in out["rule"].items() if isinstance(v, dict)}, default=_round)
    )
    out["checks"] = {}
    for label, d in (("today", today), ("retuned", data)):
        checks = {}
        for task in d["controller"]["stack"]:
            if task["name"] in samples[light] and "stiffness" in task:
                checks[task["name"]] = check_level(
                    task, samples[light][task["name"]], samples[heavy][task["name"]]
                )
        out["checks"][label] = checks
        for lvl, c in checks.items():
            print(
                f"    {label:8s} {lvl:10s} rate max {c['rate_max']:6.1f} rad/s (<= "
                f"{OMEGA_MAX:.0f}), zeta min {c['zeta_min']:.2f} (Lambda "
                f"{c.get('lambda_zeta', math.nan):.4g}), highest crossover "
                f"{c['crossover_max']:.0f} rad/s: exact PM {c.get('pm_deg', math.nan):.1f} deg "
                f"(Lambda {c.get('lambda_pm', math.nan):.4g})"
            )

    if not runs_too:
        return out
    # (c) the runs
    runs: dict = {}
    print("(c) runs (D, tip in mm; posture deflection, recovery in deg; peak tau_c in N m)")
    shipped = apply(
        today, {"robot.payload": None, "controller.external_torque.observer_torque": None}
    )
    runs["shipped/nominal"] = measure(shipped, base)
    print("    " + line("shipped (no payload)/nominal", runs["shipped/nominal"]))
    for label, d in (("today", today), ("retuned", data)):
        for observer in ("commanded", "reported"):
            dd = apply(d, {"controller.external_torque.observer_torque": observer})
            for cond, changes in conditions(data).items():
                if cond == "nominal" and observer == "reported":
                    continue  # (the same run: nothing delays or loses a command)
                key = f"{label}/{observer}/{cond}"
                runs[key] = measure(apply(dd, changes), base)
                print("    " + line(key, runs[key]), flush=True)
            key = f"{label}/{observer}/latency_3ms_30s"
            runs[key] = measure(apply(dd, LATENCY_30S), base)
            print("    " + line(key, runs[key]), flush=True)
    # the observer gain, with the retuned gains and the reported torque
    for gain in (200.0, 500.0, 1000.0):
        dd = apply(
            data,
            {
                "controller.external_torque.observer_torque": "reported",
                "controller.external_torque.observer_gain": gain,
            },
        )
        for cond in [
            c for c in ("combined+0.2kg_seed0", "combined-0.2kg_seed0") if c in conditions(data)
        ]:
            for suffix, noise in (("", {}), ("+noise", NOISE)):
                key = f"retuned/reported/K_O={gain:g}/{cond}{suffix}"
                runs[key] = measure(apply(dd, CONDITIONS[cond] | noise), base)
                print("    " + line(key, runs[key]), flush=True)
    for variant, changes in VARIANTS.get(name, {}).items():
        dd = apply(data, {"controller.external_torque.observer_torque": "reported"} | changes)
        for cond in ("nominal", "combined+0.2kg_seed0", "combined-0.2kg_seed0"):
            key = f"retuned/reported/{variant}/{cond}"
            runs[key] = measure(apply(dd, CONDITIONS[cond]), base)
            print("    " + line(key, runs[key]), flush=True)
    # the payload: the retuned gains with the tool off the flange (both models), and, for a
    # file without one, with the study's payload and its gravity torque against the limits
    dd = apply(data, {"controller.external_torque.observer_torque": "reported"})
    if payload_mass(data) > 0.0:
        for cond, changes in (
            ("nominal", {}),
            ("latency_3ms", LATENCY_30S | {"simulation.duration": data["simulation"]["duration"]}),
        ):
            key = f"retuned/reported/no_payload/{cond}"
            runs[key] = measure(apply(dd, {"robot.payload": None} | changes), base)
            print("    " + line(key, runs[key]), flush=True)
    else:
        heavy_tool = apply(dd, {"robot.payload": PAYLOAD})
        out["payload_gravity"] = gravity_against_limits(heavy_tool, base, nominal_today)
        print(f"    with a {PAYLOAD['mass']:g} kg payload: {out['payload_gravity']}")
        for cond in ("nominal", "combined+0.2kg_seed0", "combined-0.2kg_seed0"):
            key = f"retuned/reported/payload_{PAYLOAD['mass']:g}kg/{cond}"
            runs[key] = measure(apply(heavy_tool, CONDITIONS[cond]), base)
            print("    " + line(key, runs[key]), flush=True)
    out["runs"] = runs
    out["summary"] = summary_rows(runs)
    if name in LATERAL_ZETA:
        out["lateral_damping"] = lateral_damping(name, data, base, out["rule"]["tool_tip"])
    out["wall_time_s"] = time.perf_counter() - start
    return out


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


def gravity_against_limits(data: dict, base: Path, result: runmod.RunResult) -> dict:
    """The gravity torque along ``result``'s run with ``data``'s payload, its largest share of
    each joint's torque limit, and the payload at which the most loaded joint's gravity alone
    reaches its limit (gravity is affine in the payload's mass)."""
    sc, _ = scenario(data, base, emulate=True)
    bare, _ = scenario(apply(data, {"robot.payload": None}), base, emulate=True)
    c, c0 = build_controller(sc, backend="python"), build_controller(bare, backend="python")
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


def _round(x):
    return round(x, 4) if isinstance(x, float) else x


def calibration() -> dict:
    """The rule's delay model checked where it predicts instability: paper_improved (today's
    gains, the payload, the reported torque) at 3 ms latency alone, the RCM's and the tip's
    damping raised past ω_c T = 90° (D = (π / 2T) Λ_min)."""
    data, base = load("paper_improved")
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
    """The emulated reported torque (the Python tick) against hqp's own (the compiled tick):
    paper_improved.yaml as retuned, under the combined condition and 3 ms latency alone."""
    if not native_reported():
        return {"skipped": "the installed hqp has no observer_torque"}
    data, base = load("paper_improved")
    out = {}
    print("\n=== the emulated reported torque against hqp's own (paper_improved)")
    for cond, changes in (
        ("combined+0.2kg_seed0", CONDITIONS["combined+0.2kg_seed0"]),
        ("latency_3ms", {"simulation.link": {"command_latency": LATENCY}}),
    ):
        d = apply(data, changes)
        emulated, native = simulate(d, base, emulate=True), simulate(d, base, emulate=False)
        diff = {
            k: float(np.abs(emulated.log[k] - native.log[k]).max())
            for k in ("q", "tau_c", "rcm_distance")
        }
        out[cond] = {
            "emulated": numbers(emulated),
            "native": numbers(native) | {"backend": native.summary["backend"]},
            "max_abs_difference": diff,
        }
        for label, s in (
            ("emulated (python)", out[cond]["emulated"]),
            (f"native ({native.summary['backend']})", out[cond]["native"]),
        ):
            print(f"    {line(f'{cond} {label}', s)}")
        print(f"    largest differences: {diff}")
    return out


def try_variants(argv: list[str]) -> None:
    data, base = load(argv[0])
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


def main(argv: list[str]) -> None:
    if argv[:1] == ["try"]:
        try_variants(argv[1:])
        return
    if argv[:1] == ["rule"]:
        for name in argv[1:] or CONFIGS:
            study(name, runs_too=False)
        return
    if "--emulate" in argv:
        argv = [a for a in argv if a != "--emulate"]
        MODE["reported"] = "emulated"
    if not native_reported():
        MODE["reported"] = "emulated"
    names = argv or CONFIGS
    results = json.loads(OUT.read_text()) if OUT.exists() and argv else {}
    results["rule"] = {
        "T_s": T_BUDGET,
        "phi_m_deg": math.degrees(PHI_M),
        "omega_max_rad_s": OMEGA_MAX,
        "zeta": ZETA,
        "observer_gain_max": K_O_MAX,
        "observer_gain": K_O,
        "payload": PAYLOAD,
        "payload_error_kg": PAYLOAD_ERROR,
        "seeds": SEEDS,
        "reported_torque": MODE["reported"],
    }
    results.setdefault("configs", {})
    for name in names:
        results["configs"][name] = study(name)
        OUT.write_text(json.dumps(results, indent=1, default=_round) + "\n")
    if not argv:
        results["calibration"] = calibration()
        results["cross_check"] = cross_check()
    from hqp.sim.summary import machine_description

    results["machine"] = machine_description()
    OUT.write_text(json.dumps(results, indent=1, default=_round) + "\n")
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


if __name__ == "__main__":
    main(sys.argv[1:])
