"""The paper's claims against this project's reproduction: runs, numbers and figures for the
README's "Reproducing the paper" and "Going beyond the paper".

    python docs/paper_study.py            # writes docs/figures/*.png and docs/paper_study.json
    python docs/paper_study.py variations # only the variations below, into paper_study.json

Each number of the README's tables comes from docs/paper_study.json of the latest run, and so do
the numbers of the variations the README quotes beside them (``VARIATIONS``: the robot without
its armature or its friction, the controller's model 10 % off with either external-torque
estimate, the tip's feed-forward), under ``variations/...``.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import hqp
from hqp.apps.outdir import write_outputs
from hqp.core.linalg import nullspace_task_inertia
from hqp.sim.run import simulate

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures"
KEYS = [
    "stable", "stop_reason", "rcm_distance_max_m", "rcm_distance_max_before_collision_m",
    "rcm_distance_max_collision_m", "tooltip_error_max_m", "tooltip_error_rms_m",
    "collision_external_torque_peak_nm", "posture_deflection_max_deg",
    "posture_recovery_error_deg", "tau_c_peak_nm", "wall_time_s",
]  # fmt: skip


def with_formulation(scenario, formulation):
    stack = [
        t.model_copy(update={"formulation": formulation}) if t.type == "rcm" else t
        for t in scenario.controller.stack
    ]
    return scenario.model_copy(
        update={"controller": scenario.controller.model_copy(update={"stack": stack})}
    )


def windows(log) -> dict:
    """Tool-tip error before and during the collision (3-4.5 s), and D after it."""
    t = log["t"]
    err = np.linalg.norm(log["tooltip_ref"] - log["tooltip"], axis=1)
    pick = {"before": (t >= 2.0) & (t < 3.0), "collision": (t >= 3.0) & (t <= 4.5)}
    out = {
        f"tooltip_error_max_{k}_m": float(err[m].max()) if m.any() else None
        for k, m in pick.items()
    }
    late = t >= 5.0
    out["rcm_distance_max_after_5s_m"] = (
        float(np.nanmax(log["rcm_distance"][late])) if late.any() else None
    )
    return out


def rcm_inertia_along(scenario, log) -> dict:
    """The RCM's inertia in the null space of the tool-tip task, Λ_{RCM|N}, along a run, and
    the share of the RCM's acceleration that the tip task's own torque causes. The Python
    tick: these read its ``RobotState``, which the compiled tick does not update."""
    controller = hqp.build_controller(scenario, backend="python")
    t_out, lam, omega, zeta, coupling, own = [], [], [], [], [], []
    rcm = next(c for c in scenario.controller.stack if c.type == "rcm")
    for k in range(0, len(log["t"]), 20):
        out = controller.compute(log["t"][k], log["q"][k], log["qdot"][k])
        st = controller.state
        J_tip, J_rcm = out.terms[0].J, out.terms[1].J
        L = nullspace_task_inertia(J_rcm, J_tip, st.M_chol, damping=0.0)
        value = float(np.linalg.eigvalsh(L).max())
        t_out.append(float(log["t"][k]))
        lam.append(value)
        omega.append(float(np.sqrt(rcm.stiffness / value)))
        zeta.append(float(rcm.damping / (2 * np.sqrt(rcm.stiffness * value))))
        coupling.append(float(np.linalg.norm(J_rcm @ st.M_inv @ out.solution.deltas[0])))
        own.append(float(np.linalg.norm(J_rcm @ st.M_inv @ out.solution.deltas[1])))
    return {"t": t_out, "lambda_kg": lam, "omega_rad_s": omega, "zeta": zeta,
            "tip_induced_rcm_accel": coupling, "own_rcm_accel": own}  # fmt: skip


def _robot(**changes):
    """A change of ``robot`` (a VARIATIONS entry)."""
    return lambda scenario: scenario.model_copy(
        update={"robot": scenario.robot.model_copy(update=changes)}
    )


def _model_error(mass_scale: float, estimator: str):
    """The controller's masses scaled by ``mass_scale``, the external torque from ``estimator``."""

    def change(scenario):
        c = scenario.controller
        error = c.model_error.model_copy(update={"mass_scale": mass_scale})
        external = c.external_torque.model_copy(update={"estimator": estimator})
        controller = c.model_copy(update={"model_error": error, "external_torque": external})
        return scenario.model_copy(update={"controller": controller})

    return change


def _feedforward(scenario):
    """The tool tip's impedance with the reference's acceleration fed forward."""
    stack = [
        t.model_copy(update={"feedforward": True}) if t.type == "cartesian_impedance" else t
        for t in scenario.controller.stack
    ]
    controller = scenario.controller.model_copy(update={"stack": stack})
    return scenario.model_copy(update={"controller": controller})


#: the README's variations of the shipped configurations: key -> (config, change, duration [s])
VARIATIONS = {
    "variations/paper/no_armature_no_friction/6s": (
        "paper", _robot(armature=0.0, joint_damping=0.0), 6.0),
    "variations/paper_improved/no_armature/6s": ("paper_improved", _robot(armature=0.0), 6.0),
    "variations/paper/no_friction/30s": ("paper", _robot(joint_damping=0.0), 30.0),
    **{
        f"variations/paper_improved/mass_scale_{scale:g}/{estimator}/6s": (
            "paper_improved", _model_error(scale, estimator), 6.0)
        for estimator in ("observer", "sensor")
        for scale in (0.9, 1.1)
    },
    "variations/paper/feedforward/6s": ("paper", _feedforward, 6.0),
    "variations/paper_improved/feedforward/6s": ("paper_improved", _feedforward, 6.0),
}  # fmt: skip
VARIATION_KEYS = ["stable", "stop_reason", "simulated_s", "rcm_distance_max_m",
                  "tooltip_error_max_m"]  # fmt: skip


def variations() -> dict:
    """Each of ``VARIATIONS`` run: its summary's ``VARIATION_KEYS``."""
    results = {}
    for key, (config, change, duration) in VARIATIONS.items():
        scenario = change(hqp.load_scenario(ROOT / "configs" / f"{config}.yaml"))
        print(f"running {key}", file=sys.stderr, flush=True)
        result = simulate(scenario, duration=duration)
        results[key] = {k: result.summary[k] for k in VARIATION_KEYS}
    return results


def main(argv: list[str]) -> int:
    if argv == ["variations"]:  # (the rest of the json as the last full run wrote it)
        path = ROOT / "docs" / "paper_study.json"
        results = json.loads(path.read_text()) | variations()
        path.write_text(json.dumps(results, indent=2) + "\n")
        print(json.dumps({k: v for k, v in results.items() if k in VARIATIONS}, indent=2))
        return 0
    if argv:
        print("usage: python docs/paper_study.py [variations]", file=sys.stderr)
        return 2
    FIGURES.mkdir(parents=True, exist_ok=True)
    results = {}
    runs = {}
    for config in ("paper", "paper_improved"):
        base = hqp.load_scenario(ROOT / "configs" / f"{config}.yaml")
        for formulation in ("distance", "vector"):
            scenario = with_formulation(base, formulation)
            for duration in (6.0, 30.0):
                key = f"{config}/{formulation}/{duration:g}s"
                print(f"running {key}", file=sys.stderr, flush=True)
                result = simulate(scenario, duration=duration)
                results[key] = {k: result.summary[k] for k in KEYS}
                results[key].update(windows(result.log))
                runs[key] = (scenario, result)
    # the figures of the two shipped configurations, as `hqp run` writes them
    for config, formulation in (("paper", "distance"), ("paper_improved", "vector")):
        scenario, result = runs[f"{config}/{formulation}/6s"]
        out = ROOT / "runs" / f"study_{config}"
        write_outputs(result, out)
        for name in ("rcm_distance.png", "tooltip.png", "joints.png"):
            shutil.copy(out / name, FIGURES / f"{config}_{name}")
    # evidence: the RCM's effective inertia below the tip task along the paper's run
    scenario, result = runs["paper/distance/6s"]
    inertia = rcm_inertia_along(scenario, result.log)
    results["paper_rcm_inertia"] = {
        "lambda_kg_at_1s": inertia["lambda_kg"][50],
        "lambda_kg_at_2_5s": inertia["lambda_kg"][125],
        "omega_rad_s_at_2_5s": inertia["omega_rad_s"][125],
        "zeta_at_2_5s": inertia["zeta"][125],
        # 1-2 s: the insertion, once the RCM row has left the span of the tip rows
        "tip_induced_over_own_rcm_accel_median_1_2s": float(
            np.median(
                np.array(inertia["tip_induced_rcm_accel"][50:100])
                / np.maximum(np.array(inertia["own_rcm_accel"][50:100]), 1e-12)
            )
        ),
    }
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    a1.semilogy(inertia["t"], inertia["lambda_kg"])
    a1.set_ylabel("Λ_RCM|N [kg]")
    a1.set_title("paper.yaml: the RCM's inertia in the null space of the tool-tip task")
    a1.grid(alpha=0.3, which="both")
    a2.plot(inertia["t"], inertia["zeta"], label="damping ratio ζ = D_R / (2√(K_R Λ))")
    a2.plot(inertia["t"], np.array(inertia["omega_rad_s"]) / 10, label="ω = √(K_R/Λ) / 10 [rad/s]")
    a2.set_xlabel("time [s]")
    a2.legend(fontsize=8)
    a2.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(FIGURES / "paper_rcm_inertia.png", dpi=120)
    plt.close(fig)
    # the two solvers: agreement on the paper's scenario, and where the limits bind
    from hqp.apps.compare import compare, write_compare

    limited = hqp.load_scenario(ROOT / "configs" / "torque_limited.yaml")
    rcm, tip, posture = limited.controller.stack
    paper_order = limited.model_copy(update={
        "name": "torque_limited, tip above RCM",
        "controller": limited.controller.model_copy(
        update={"stack": [
            tip.model_copy(update={"stiffness": 700.0, "damping": 70.0}), rcm, posture]}
    )})  # fmt: skip
    cases = {
        "paper": hqp.load_scenario(ROOT / "configs" / "paper.yaml"),
        "torque_limited": limited,
        "torque_limited_paper_order": paper_order,
    }
    for name, scenario in cases.items():
        print(f"comparing {name}", file=sys.stderr, flush=True)
        report, pair = compare(scenario)
        out = ROOT / "runs" / f"study_compare_{name}"
        write_compare(report, pair, out)
        shutil.copy(out / "rcm_distance.png", FIGURES / f"compare_{name}_rcm_distance.png")
        shutil.copy(out / "tooltip.png", FIGURES / f"compare_{name}_tooltip.png")
        results[f"compare/{name}"] = {
            k: report[k]
            for k in ("tau_max_abs_diff_nm", "q_max_abs_diff_rad", "rcm_distance_max_abs_diff_m",
                      "tooltip_max_abs_diff_m")
        } | {
            f"{solver}/{k}": report[solver][k]
            for solver in ("projector", "cascade_qp")
            for k in ("stable", "rcm_distance_max_m", "tooltip_error_max_m",
                      "torque_saturation_fraction", "clipped_fraction", "solver_failures",
                      "tau_c_peak_nm", "rcm_distance_max_before_collision_m")
        }  # fmt: skip
    results.update(variations())
    (ROOT / "docs" / "paper_study.json").write_text(json.dumps(results, indent=2) + "\n")
    print(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
