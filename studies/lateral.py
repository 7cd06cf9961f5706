"""Joint limits on a lateral motion at depth, and a virtual fixture: the numbers of the README's
"Joint limits" and "Virtual fixtures".

    python studies/lateral.py                   # writes studies/lateral.json, docs/figures/
    python studies/lateral.py virtual_fixture   # only the fixture's entry and figures

First the arm's self-motion at the insertion target (the tool's pose fixed, the elbow free):
the wrist angle A6 and the smallest joint margin along it, from which lateral.yaml's seed
posture is chosen. Then variants of configs/lateral.yaml, each run with both solvers: as
shipped; with the joint limits off; with the paper's elbow posture (its q0 as the seed); with
paper_improved's controller (that seed, the ``torque`` objective, observer gain 200 /s); in the
paper's placement of the robot (10 cm closer to the trocar, q0 the paper's), with the limits on
and off, with the ``torque`` objective, with both, and with the projector saturating the
limits. Then ``hqp compare`` of
configs/virtual_fixture.yaml, with its figures.
"""

from __future__ import annotations

import json
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pinocchio as pin
from common import CONFIGS, STUDIES, copy_figures, load_data, parser, write_json

import hqp
from hqp.apps.compare import compare
from hqp.model.state import TOOL_TIP
from hqp.sim.run import simulate
from hqp.viz.plots import paper_figures

OUT = STUDIES / "lateral.json"
KEYS = [
    "stable", "stop_reason", "rcm_distance_max_m", "tooltip_error_max_m",
    "joint_limit_excess_max_deg", "joint_limit_margin_min_deg", "joint_velocity_ratio_max",
    "solver_failures", "wall_time_s",
]  # fmt: skip
PAPER_Q0 = [15.2, 31.9, 50.5, 115.9, -127.3, 49.0, 0.0]
#: the insertion's target: where the circle starts, and the tool pose of the self-motion study
TARGET = [0.0, 0.55, 0.05]


def variant(name: str) -> dict:
    data, _ = load_data("lateral")
    controller = data["controller"]
    if "paper_placement" in name:
        data["robot"]["base"]["position"] = [0.0, 0.0, -0.34]
        data["robot"]["q0_deg"] = PAPER_Q0
        data["robot"]["initial_tool"] = None
    if name in ("paper_seed", "paper_improved_controller"):
        data["robot"]["initial_tool"]["seed_deg"] = PAPER_Q0
    if "torque_objective" in name or name == "paper_improved_controller":
        controller["qp"] = {"objective": "torque"}
    if name == "paper_improved_controller":
        controller["external_torque"]["observer_gain"] = 200.0
    if "saturation" in name:  # the projector keeps the limits too: the avoidance task goes
        controller["joint_limits"]["projector"] = "saturation"
    if "limits_off" in name:
        del data["controller"]["joint_limits"]
        data["controller"]["stack"] = [
            t for t in data["controller"]["stack"] if t["type"] != "joint_limit_avoidance"
        ]
    return data


def self_motion(step: float = 0.01, count: int = 400) -> list[dict]:
    """The arm's self-motion at the insertion target: the tool tip at TARGET, the shaft along
    trocar → TARGET, A1–A6 moved along the null space of those five rows (A7, the tool's
    roll, kept), both ways from the IK solution nearest the paper's q0, until a joint leaves
    its range. Every 10th step: A1–A6 [deg], A6 and the smallest margin to a limit [deg]."""
    data = variant("shipped")
    robot = hqp.build_robot(hqp.parse_scenario(data, "lateral").robot)
    model, pdata = robot.pin_model, robot.pin_model.createData()
    frame = model.getFrameId(TOOL_TIP)
    tip = np.array(TARGET)
    axis = tip - np.array(data["scene"]["trocar"])
    axis /= np.linalg.norm(axis)

    def rows(q):  # the five rows (tip, shaft direction) and their Jacobian, A7 left out
        pin.computeJointJacobians(model, pdata, q)
        pin.framesForwardKinematics(model, pdata, q)
        pose = pdata.oMf[frame]
        z = pose.rotation[:, 2]
        J = pin.getFrameJacobian(model, pdata, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        J = np.vstack([J[:3], -pin.skew(z) @ J[3:]])[:, :6]
        return np.concatenate([tip - pose.translation, axis - z]), J

    def project(q):  # back onto the tool pose (Gauss-Newton)
        for _ in range(50):
            e, J = rows(q)
            if np.linalg.norm(e) < 1e-12:
                break
            q[:6] += J.T @ np.linalg.solve(J @ J.T + 1e-12 * np.eye(6), e)
        return q

    start = project(np.radians(PAPER_Q0))
    out = []
    for sign in (1, -1):
        q, previous = start.copy(), None
        for k in range(count):
            _, J = rows(q)
            direction = np.linalg.svd(J)[2][-1]
            if previous is not None and direction @ previous < 0:
                direction = -direction
            previous = direction
            q = project(q + np.concatenate([sign * step * direction, [0.0]]))
            margin = np.degrees(np.min(np.minimum(q - robot.q_lower, robot.q_upper - q)[:6]))
            if k % 10 == 0:
                out.append({"step": sign * (k + 1), "q_deg": np.degrees(q[:6]).round(1).tolist(),
                            "a6_deg": round(float(np.degrees(q[5])), 1),
                            "margin_min_deg": round(float(margin), 1)})  # fmt: skip
            if margin < 0:
                break
    return sorted(out, key=lambda row: row["step"])


def run(job: tuple[str, str]) -> tuple[str, str, dict]:
    name, solver = job
    result = simulate(hqp.parse_scenario(variant(name), name), solver=solver)
    numbers = {key: result.summary[key] for key in KEYS}
    # how close the wrist came to its singularity (A6 = 0: A5 and A7 aligned)
    numbers["a6_min_abs_deg"] = float(np.degrees(np.min(np.abs(result.log["q"][:, 5]))))
    return name, solver, numbers


#: lateral.yaml's variants, each run with both solvers (``variant``)
VARIANTS = [
    "shipped", "limits_off", "paper_seed", "paper_improved_controller", "paper_placement",
    "paper_placement_limits_off", "paper_placement_torque_objective",
    "paper_placement_limits_off_torque_objective", "paper_placement_saturation",
]  # fmt: skip


def virtual_fixture() -> dict:
    """Both solvers on configs/virtual_fixture.yaml; figures into docs/figures/."""
    report, runs = compare(hqp.load_scenario(CONFIGS / "virtual_fixture.yaml"))
    with tempfile.TemporaryDirectory() as tmp:
        first, second = runs.values()
        paper_figures(first, Path(tmp), others=[second])
        copy_figures(Path(tmp), ("fixtures", "tooltip"), "virtual_fixture")
    keys = [*KEYS, "fixture_penetration_max_m"]
    return {solver: {key: report[solver][key] for key in keys} for solver in runs}


def main(argv: list[str]) -> int:
    command = parser("lateral.py", __doc__)
    command.add_argument(
        "part",
        nargs="?",
        choices=["virtual_fixture"],
        help="only the fixture's entry (the rest as the last run wrote it)",
    )
    args = command.parse_args(argv)
    if args.part == "virtual_fixture":
        out = json.loads(OUT.read_text())
        out["virtual_fixture"] = virtual_fixture()
        print(json.dumps(out["virtual_fixture"], indent=2))
        write_json(OUT, out)
        return 0
    out: dict = {"self_motion": self_motion()}
    for row in out["self_motion"]:
        print(row, flush=True)
    jobs = [(name, solver) for name in VARIANTS for solver in hqp.SOLVERS]
    with ProcessPoolExecutor(2) as pool:
        for name, solver, numbers in pool.map(run, jobs):
            out.setdefault(name, {})[solver] = numbers
            print(name, solver, numbers, flush=True)
    out["virtual_fixture"] = virtual_fixture()
    write_json(OUT, out)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
