"""Joint limits on a lateral motion at depth, and a virtual fixture: the numbers of the README's
"Joint limits" and "Virtual fixtures".

    python docs/lateral_study.py            # writes docs/lateral_study.json, docs/figures/

Variants of configs/lateral.yaml, each run with both solvers: as shipped; with the joint limits
off; in the paper's placement of the robot (10 cm closer to the trocar, q0 the paper's), with the
limits on and off; and the paper's placement with the cascade's ``task`` objective. Then
``hqp compare`` of configs/virtual_fixture.yaml, with its figures.
"""

from __future__ import annotations

import copy
import json
import shutil
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import yaml

import hqp
from hqp.run import simulate

ROOT = Path(__file__).resolve().parents[1]
KEYS = [
    "stable", "stop_reason", "rcm_distance_max_m", "tooltip_error_max_m",
    "joint_limit_excess_max_deg", "joint_limit_margin_min_deg", "joint_velocity_ratio_max",
    "solver_failures", "wall_time_s",
]  # fmt: skip
PAPER_Q0 = [15.2, 31.9, 50.5, 115.9, -127.3, 49.0, 0.0]


def variant(name: str) -> dict:
    data = yaml.safe_load((ROOT / "configs" / "lateral.yaml").read_text())
    data = copy.deepcopy(data)
    if "paper_placement" in name:
        data["robot"]["base"]["position"] = [0.0, 0.0, -0.34]
        data["robot"]["q0_deg"] = PAPER_Q0
        data["robot"]["initial_tool"] = None
    if "limits_off" in name:
        del data["controller"]["joint_limits"]
        data["controller"]["stack"] = [
            t for t in data["controller"]["stack"] if t["type"] != "joint_limit_avoidance"
        ]
    if "task_objective" in name:
        data["controller"]["qp"] = {"objective": "task"}
    return data


def run(job: tuple[str, str]) -> tuple[str, str, dict]:
    name, solver = job
    result = simulate(hqp.parse_scenario(variant(name), name), solver=solver)
    return name, solver, {key: result.summary[key] for key in KEYS}


def main() -> int:
    names = [
        "shipped", "limits_off", "paper_placement", "paper_placement_limits_off",
        "paper_placement_task_objective",
    ]  # fmt: skip
    jobs = [(name, solver) for name in names for solver in hqp.SOLVERS]
    out: dict = {}
    with ProcessPoolExecutor(2) as pool:
        for name, solver, numbers in pool.map(run, jobs):
            out.setdefault(name, {})[solver] = numbers
            print(name, solver, numbers, flush=True)
    out["virtual_fixture"] = virtual_fixture()
    (ROOT / "docs" / "lateral_study.json").write_text(json.dumps(out, indent=2) + "\n")
    return 0


def virtual_fixture() -> dict:
    """Both solvers on configs/virtual_fixture.yaml; figures into docs/figures/."""
    from hqp.compare import compare
    from hqp.plots import paper_figures

    report, runs = compare(hqp.load_scenario(ROOT / "configs" / "virtual_fixture.yaml"))
    figures = ROOT / "docs" / "figures"
    with tempfile.TemporaryDirectory() as tmp:
        first, second = runs.values()
        paper_figures(first, Path(tmp), others=[second])
        for name in ("fixtures", "tooltip"):
            shutil.copy(Path(tmp) / f"{name}.png", figures / f"virtual_fixture_{name}.png")
    keys = [*KEYS, "fixture_penetration_max_m"]
    return {solver: {key: report[solver][key] for key in keys} for solver in runs}


if __name__ == "__main__":
    sys.exit(main())
