"""From the paper's placement and posture (configs/lateral_paper.yaml: paper.yaml's base and q0,
lateral.yaml's stack): both solvers meet the targets, and the projector's joint-limit avoidance
leaves a stack that is stable without it stable (its rows the levels above fix are dropped:
hqp.runtime.fixed_rows), there and on the shipped file that has it."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import CONFIGS

import hqp
from hqp.sim.run import simulate

D_MAX, TIP_MAX = 0.5e-3, 2e-3  # [m]


def _checked(summary: dict) -> None:
    assert summary["stable"], summary["stop_reason"]
    assert summary["joint_limit_excess_max_deg"] == 0.0
    assert summary["joint_velocity_ratio_max"] <= 1.0
    assert summary["rcm_distance_max_m"] <= D_MAX
    assert summary["tooltip_error_max_m"] <= TIP_MAX


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["cascade_qp", "projector"])
def test_the_paper_placement_meets_the_targets_with_either_solver(solver):
    _checked(simulate(hqp.load_scenario(CONFIGS / "lateral_paper.yaml"), solver=solver).summary)


@pytest.mark.slow
@pytest.mark.parametrize("config", ["lateral_paper", "lateral"])
def test_the_projectors_avoidance_keeps_a_stable_stack_stable(config):
    """The projector with and without its joint_limit_avoidance level: both within every
    limit; with the level, no joint moves faster than without it by more than a tenth of its
    velocity limit (lateral_paper.yaml's A7 reached 1.5 times its limit before the drop)."""
    scenario = hqp.load_scenario(CONFIGS / f"{config}.yaml")
    data = scenario.model_dump()
    data["controller"]["stack"] = [
        t for t in data["controller"]["stack"] if t["type"] != "joint_limit_avoidance"
    ]
    without = hqp.parse_scenario(data, f"{config} without the avoidance")
    robot = hqp.build_robot(scenario.robot)
    speeds = {}
    for name, s in (("with", scenario), ("without", without)):
        run = simulate(s, solver="projector")
        _checked(run.summary)
        speeds[name] = (np.abs(run.log["qdot"]) / robot.velocity_limits).max(axis=0)
    assert np.all(speeds["with"] <= speeds["without"] + 0.1), speeds
