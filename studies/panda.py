"""The Panda's scenario: its gains from paper_improved's, and its numbers (README, "A second
robot").

    python studies/panda.py            # writes studies/panda.json, docs/figures/panda_rcm_*

The gains: each level of paper_improved's stack keeps its natural frequency sqrt(K / Lambda) and
damping ratio D / (2 sqrt(K Lambda)) on the Panda when K and D are multiplied by the ratio of the
level's task-space inertia, Panda over iiwa. Both are taken at the insertion depth (the tip at
the target, the shaft through the trocar, at rest), each level in the null space of the levels
above it (dynamically consistent): the RCM's Lambda_R = (J_R M^-1 J_R^T)^-1 (2 x 2), the tip's
(J_T M^-1 N_2 J_T^T)^-1 (3 x 3), the posture's Z^T M Z with Z an orthonormal basis of the null
space of the five rows above (7 x 2); a level's inertia is the geometric mean of the
eigenvalues. Then configs/panda_rcm.yaml as shipped (6 s and 30 s, both solvers), with
paper_improved's gains unscaled, and without the armature and the friction of paper_improved's
plant.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np
from common import CONFIGS, STUDIES, apply, copy_figures, parser, write_json
from scipy.linalg import null_space

import hqp
from hqp.config.ik import solve_tool_pose
from hqp.sim.run import simulate
from hqp.viz.plots import paper_figures

OUT = STUDIES / "panda.json"
KEYS = [
    "stable", "rcm_distance_max_m", "rcm_distance_max_before_collision_m",
    "rcm_distance_max_collision_m", "tooltip_error_max_m",
    "collision_external_torque_peak_nm", "posture_deflection_max_deg",
    "posture_recovery_error_deg", "tau_c_peak_nm", "joint_limit_margin_min_deg",
    "joint_velocity_ratio_max", "solver_failures", "collisions",
]  # fmt: skip


def level_inertias(scenario: hqp.Scenario) -> dict:
    """Each level's task-space inertia at the insertion depth (see the module's docstring)."""
    robot = hqp.build_robot(scenario.robot)
    trocar = np.asarray(scenario.scene.trocar, dtype=float)
    tip_task = next(t for t in scenario.controller.stack if t.type == "cartesian_impedance")
    target = np.asarray(tip_task.reference.goal, dtype=float)
    q0, _ = hqp.initial_state(scenario)
    q = solve_tool_pose(robot.pin_model, target, target - trocar, q0)
    controller = hqp.build_controller(scenario, robot=robot, backend="python")
    zeros = np.zeros(robot.nq)  # (q̇ = 0; tau_applied, which a first tick does not integrate)
    out = controller.compute(2.5, q, zeros, None, zeros)
    M, M_inv = controller.state.M, controller.state.M_inv
    J_rcm, J_tip = out.terms[0].J, out.terms[1].J
    rcm = np.linalg.inv(J_rcm @ M_inv @ J_rcm.T)
    N = np.eye(robot.nq) - J_rcm.T @ rcm @ J_rcm @ M_inv
    tip = np.linalg.inv(J_tip @ M_inv @ N @ J_tip.T)
    Z = null_space(np.vstack([J_rcm, J_tip]))
    posture = Z.T @ M @ Z
    eig = {name: np.linalg.eigvalsh(0.5 * (L + L.T)) for name, L in
           (("rcm", rcm), ("tool_tip", tip), ("posture", posture))}  # fmt: skip
    return {
        "q_deg": np.rad2deg(q).round(2).tolist(),
        "eigenvalues": {k: v.tolist() for k, v in eig.items()},
        "geometric_mean": {k: float(np.exp(np.mean(np.log(v)))) for k, v in eig.items()},
    }


def scaled_gains(iiwa: dict, panda: dict, stack: list) -> dict:
    """paper_improved's K and D per level, times the Panda-over-iiwa inertia ratio (a gain
    given per direction or per joint, a matrix or a list, scaled entry by entry)."""

    def scaled(gain, ratio: float):
        return (np.asarray(gain, dtype=float) * ratio).tolist()

    out = {}
    for task in stack:
        ratio = panda["geometric_mean"][task.name] / iiwa["geometric_mean"][task.name]
        gains = {"ratio": ratio, "stiffness": scaled(task.stiffness, ratio)}
        if task.type != "joint_compliance":  # (D_j = d_j M scales with M by itself)
            gains["damping"] = scaled(task.damping, ratio)
        out[task.name] = gains
    return out


def run(scenario: hqp.Scenario, duration: float | None = None, solver: str | None = None) -> dict:
    result = simulate(scenario, duration=duration, solver=solver)
    summary = {k: result.summary.get(k) for k in KEYS}
    limits = hqp.build_robot(scenario.robot).torque_limits
    summary["torque_over_limit_max"] = float((np.abs(result.log["tau_c"]) / limits).max())
    return summary


def variant(data: dict, **changes) -> hqp.Scenario:
    """panda_rcm.yaml's ``data`` with ``changes`` (``common.apply``'s dotted paths)."""
    return hqp.parse_scenario(apply(data, changes), "variant of panda_rcm.yaml", CONFIGS)


def main(argv: list[str]) -> int:
    parser("panda.py", __doc__).parse_args(argv)
    improved = hqp.load_scenario(CONFIGS / "paper_improved.yaml")
    panda = hqp.load_scenario(CONFIGS / "panda_rcm.yaml")
    iiwa_levels, panda_levels = level_inertias(improved), level_inertias(panda)
    data = panda.model_dump()
    unscaled = {
        f"controller.stack.{i}.{key}": getattr(task, key)
        for i, task in enumerate(improved.controller.stack)
        for key in ("stiffness", "damping")
        if task.type != "joint_compliance" or key == "stiffness"
    }
    out = {
        "inertias": {"paper_improved": iiwa_levels, "panda_rcm": panda_levels},
        "scaled_gains": scaled_gains(iiwa_levels, panda_levels, improved.controller.stack),
        "runs": {
            "shipped_cascade_6s": run(panda),
            "shipped_cascade_30s": run(panda, duration=30.0),
            "shipped_projector_6s": run(panda, solver="projector"),
            "shipped_projector_30s": run(panda, duration=30.0, solver="projector"),
            "paper_improved_gains_6s": run(variant(data, **unscaled)),
            "no_armature_no_friction_30s": run(
                variant(
                    data,
                    **{
                        "robot.armature": None,
                        "robot.joint_damping": None,
                        "controller.compensation.joint_damping": 0.0,
                    },
                ),
                duration=30.0,
            ),
        },
    }
    write_json(OUT, out)
    figures(panda)
    print(json.dumps(out["scaled_gains"], indent=2))
    for name, summary in out["runs"].items():
        print(
            name, {k: summary[k] for k in ("stable", "rcm_distance_max_m", "tooltip_error_max_m")}
        )
    return 0


def figures(scenario: hqp.Scenario) -> None:
    """The paper's figures of the shipped run, as docs/figures/panda_rcm_*.png."""
    result = simulate(scenario)
    with tempfile.TemporaryDirectory() as tmp:
        paper_figures(result, Path(tmp))
        copy_figures(Path(tmp), ("rcm_distance", "tooltip", "joints"), "panda_rcm")


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
