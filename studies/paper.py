"""The paper's claims against this project's reproduction: runs, numbers and figures for the
README's "Reproducing the paper" and "Going beyond the paper".

    python studies/paper.py            # writes docs/figures/*.png and studies/paper.json
    python studies/paper.py variations # only the variations below, into studies/paper.json

Each number of the README's tables comes from studies/paper.json of the latest run, and so do
the numbers of the variations the README quotes beside them (``VARIATIONS``: the robot without
its armature or its friction, the controller's model 10 % off with either external-torque
estimate, the tip's feed-forward), under ``variations/...``.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np
from common import CONFIGS, FIGURES, STUDIES, copy_figures, parser, with_tasks, write_json

import hqp
from hqp.apps.compare import compare, write_compare
from hqp.apps.outdir import write_outputs
from hqp.core.linalg import nullspace_task_inertia
from hqp.sim.run import RunResult, simulate

OUT = STUDIES / "paper.json"
KEYS = [
    "stable", "stop_reason", "rcm_distance_max_m", "rcm_distance_max_before_collision_m",
    "rcm_distance_max_collision_m", "tooltip_error_max_m", "tooltip_error_rms_m",
    "collision_external_torque_peak_nm", "posture_deflection_max_deg",
    "posture_recovery_error_deg", "tau_c_peak_nm", "wall_time_s",
]  # fmt: skip
COMPARE_KEYS = ["tau_max_abs_diff_nm", "q_max_abs_diff_rad", "rcm_distance_max_abs_diff_m",
                "tooltip_max_abs_diff_m"]  # fmt: skip
COMPARE_SOLVER_KEYS = [
    "stable", "rcm_distance_max_m", "tooltip_error_max_m", "torque_saturation_fraction",
    "clipped_fraction", "solver_failures", "tau_c_peak_nm", "rcm_distance_max_before_collision_m",
]  # fmt: skip


def load(config: str) -> hqp.Scenario:
    return hqp.load_scenario(CONFIGS / f"{config}.yaml")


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


def formulation_runs(results: dict) -> dict[str, tuple[hqp.Scenario, RunResult]]:
    """paper and paper_improved with either RCM formulation, 6 s and 30 s, into ``results``."""
    runs = {}
    for config in ("paper", "paper_improved"):
        for formulation in ("distance", "vector"):
            scenario = with_tasks(load(config), "rcm", formulation=formulation)
            for duration in (6.0, 30.0):
                key = f"{config}/{formulation}/{duration:g}s"
                print(f"running {key}", file=sys.stderr, flush=True)
                result = simulate(scenario, duration=duration)
                results[key] = {k: result.summary[k] for k in KEYS} | windows(result.log)
                runs[key] = (scenario, result)
    return runs


def shipped_figures(runs: dict[str, tuple[hqp.Scenario, RunResult]]) -> None:
    """The figures of the two shipped configurations, as ``hqp run`` writes them."""
    for config, formulation in (("paper", "distance"), ("paper_improved", "vector")):
        _, result = runs[f"{config}/{formulation}/6s"]
        with tempfile.TemporaryDirectory() as tmp:
            write_outputs(result, Path(tmp))
            copy_figures(Path(tmp), ("rcm_distance", "tooltip", "joints"), config)


def rcm_inertia_along(scenario: hqp.Scenario, log) -> dict:
    """The RCM's inertia in the null space of the tool-tip task, Λ_{RCM|N} [kg], along a run
    (every 20 ticks), its natural frequency √(K_R/Λ) [rad/s] and damping ratio D_R/(2√(K_R Λ)),
    and the RCM's acceleration that the tip task's torque and the RCM's own cause. The Python
    tick: these read its ``RobotState``, which the compiled tick does not update."""
    controller = hqp.build_controller(scenario, backend="python")
    rcm = next(c for c in scenario.controller.stack if c.type == "rcm")
    out: dict[str, list] = {k: [] for k in ("t", "lambda_kg", "omega_rad_s", "zeta",
                                            "tip_induced_rcm_accel", "own_rcm_accel")}  # fmt: skip
    for k in range(0, len(log["t"]), 20):
        step = controller.compute(log["t"][k], log["q"][k], log["qdot"][k])
        st = controller.state
        J_tip, J_rcm = step.terms[0].J, step.terms[1].J
        L = nullspace_task_inertia(J_rcm, J_tip, st.M_chol, damping=0.0)
        value = float(np.linalg.eigvalsh(L).max())
        out["t"].append(float(log["t"][k]))
        out["lambda_kg"].append(value)
        out["omega_rad_s"].append(float(np.sqrt(rcm.stiffness / value)))
        out["zeta"].append(float(rcm.damping / (2 * np.sqrt(rcm.stiffness * value))))
        levels = step.solution.deltas
        out["tip_induced_rcm_accel"].append(float(np.linalg.norm(J_rcm @ st.M_inv @ levels[0])))
        out["own_rcm_accel"].append(float(np.linalg.norm(J_rcm @ st.M_inv @ levels[1])))
    return out


def inertia_numbers(inertia: dict) -> dict:
    """The README's samples of ``rcm_inertia_along`` (at 1 s and 2.5 s; 1-2 s: the insertion,
    once the RCM row has left the span of the tip rows)."""
    induced = np.array(inertia["tip_induced_rcm_accel"][50:100])
    own = np.maximum(np.array(inertia["own_rcm_accel"][50:100]), 1e-12)
    return {
        "lambda_kg_at_1s": inertia["lambda_kg"][50],
        "lambda_kg_at_2_5s": inertia["lambda_kg"][125],
        "omega_rad_s_at_2_5s": inertia["omega_rad_s"][125],
        "zeta_at_2_5s": inertia["zeta"][125],
        "tip_induced_over_own_rcm_accel_median_1_2s": float(np.median(induced / own)),
    }


def inertia_figure(inertia: dict) -> None:
    """docs/figures/paper_rcm_inertia.png: Λ_RCM|N, ζ and ω along the paper's run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
    FIGURES.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGURES / "paper_rcm_inertia.png", dpi=120)
    plt.close(fig)


def comparisons() -> dict:
    """Both solvers on the paper's scenario (they agree) and on torque_limited, as shipped and
    with the tip above the RCM (the limits bind): their differences, each one's numbers, and
    the figures docs/figures/compare_<case>_*.png."""
    limited = load("torque_limited")
    rcm, tip, posture = limited.controller.stack
    stack = [tip.model_copy(update={"stiffness": 700.0, "damping": 70.0}), rcm, posture]
    paper_order = limited.model_copy(update={
        "name": "torque_limited, tip above RCM",
        "controller": limited.controller.model_copy(update={"stack": stack}),
    })  # fmt: skip
    cases = {"paper": load("paper"), "torque_limited": limited,
             "torque_limited_paper_order": paper_order}  # fmt: skip
    results = {}
    for name, scenario in cases.items():
        print(f"comparing {name}", file=sys.stderr, flush=True)
        report, pair = compare(scenario)
        with tempfile.TemporaryDirectory() as tmp:
            write_compare(report, pair, Path(tmp))
            copy_figures(Path(tmp), ("rcm_distance", "tooltip"), f"compare_{name}")
        results[f"compare/{name}"] = {k: report[k] for k in COMPARE_KEYS} | {
            f"{solver}/{k}": report[solver][k]
            for solver in ("projector", "cascade_qp")
            for k in COMPARE_SOLVER_KEYS
        }
    return results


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
    return with_tasks(scenario, "cartesian_impedance", feedforward=True)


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
        print(f"running {key}", file=sys.stderr, flush=True)
        result = simulate(change(load(config)), duration=duration)
        results[key] = {k: result.summary[k] for k in VARIATION_KEYS}
    return results


def main(argv: list[str]) -> int:
    command = parser("paper.py", __doc__)
    command.add_argument(
        "part",
        nargs="?",
        choices=["variations"],
        help="only the variations (the rest of the JSON as the last run wrote it)",
    )
    args = command.parse_args(argv)
    if args.part == "variations":
        results = json.loads(OUT.read_text()) | variations()
        write_json(OUT, results)
        print(json.dumps({k: v for k, v in results.items() if k in VARIATIONS}, indent=2))
        return 0
    results: dict = {}
    runs = formulation_runs(results)
    shipped_figures(runs)
    # evidence: the RCM's effective inertia below the tip task along the paper's run
    scenario, result = runs["paper/distance/6s"]
    inertia = rcm_inertia_along(scenario, result.log)
    results["paper_rcm_inertia"] = inertia_numbers(inertia)
    inertia_figure(inertia)
    results.update(comparisons())
    results.update(variations())
    write_json(OUT, results)
    print(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
