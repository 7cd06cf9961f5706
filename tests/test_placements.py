"""From the paper's placement and posture (paper.yaml's base and q0; configs/lateral_paper.yaml,
lateral.yaml's stack, and configs/virtual_fixture_paper.yaml, virtual_fixture.yaml's, each with
the redundancy task as its lowest level): both solvers meet the targets, nominally and under the
real-arm condition; and the projector's joint-limit avoidance leaves a stack that is stable
without it stable (its rows the levels above fix are dropped: hqp.runtime.fixed_rows), on those
and on every shipped file."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import CONFIGS
from test_real_arm import _allowed_tip_error

import hqp
from hqp.sim.run import simulate

D_MAX, TIP_MAX = 0.5e-3, 2e-3  # [m]
PAPER_PLACEMENTS = ["lateral_paper", "virtual_fixture_paper"]
#: the avoidance level added where a shipped stack has none (lateral_paper.yaml's), above its
#: lowest level
AVOIDANCE = {
    "name": "joint_limits", "type": "joint_limit_avoidance", "margin_deg": 2.0,
    "zone_deg": 5.0, "stiffness": 200.0, "damping_ratio": 20.0,
}  # fmt: skip


def _in_limits(run, scenario: hqp.Scenario) -> None:
    s = run.summary
    assert s["stable"], s["stop_reason"]
    assert s["joint_limit_excess_max_deg"] == 0.0
    assert s["joint_velocity_ratio_max"] <= 1.0


def _checked(run, scenario: hqp.Scenario) -> None:
    _in_limits(run, scenario)
    assert run.summary["rcm_distance_max_m"] <= D_MAX
    assert _allowed_tip_error(run, scenario) <= TIP_MAX


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["cascade_qp", "projector"])
@pytest.mark.parametrize("config", PAPER_PLACEMENTS)
def test_the_paper_placement_meets_the_targets_with_either_solver(config, solver):
    scenario = hqp.load_scenario(CONFIGS / f"{config}.yaml")
    _checked(simulate(scenario, solver=solver), scenario)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("heavier", [True, False], ids=["heavier", "lighter"])
@pytest.mark.parametrize("solver", ["cascade_qp", "projector"])
@pytest.mark.parametrize("config", PAPER_PLACEMENTS)
def test_the_paper_placement_meets_the_targets_under_the_real_arm_condition(
    config, solver, heavier, seed
):
    """tests/test_real_arm.py's condition: 3 ms latency, 1 % of the packets lost, 1 N m of dry
    friction, the payload 0.2 kg off."""
    data = hqp.load_scenario(CONFIGS / f"{config}.yaml").model_dump()
    data["controller"]["solver"] = solver
    data["simulation"]["link"] = {
        "command_latency": 3, "packet_loss": 0.01, "max_burst": 3, "seed": seed
    }  # fmt: skip
    error = {"mass": 0.2 if heavier else -0.2, "com": [0.0, 0.0, 0.0]}
    data["simulation"]["plant"] = {"coulomb_friction": 1.0, "payload_error": error}
    scenario = hqp.parse_scenario(data, f"{config} under the real-arm condition")
    run = simulate(scenario)
    assert run.summary["packets_lost"] > 0
    _checked(run, scenario)


def _avoidance_pair(config: str) -> tuple[hqp.Scenario, hqp.Scenario]:
    """(with, without) the joint_limit_avoidance level: the file's where it has one, else
    AVOIDANCE added above its lowest level."""
    data = hqp.load_scenario(CONFIGS / f"{config}.yaml").model_dump()
    stack = data["controller"]["stack"]
    without = [t for t in stack if t["type"] != "joint_limit_avoidance"]
    with_ = stack if len(without) < len(stack) else [*without[:-1], AVOIDANCE, without[-1]]
    pair = []
    for name, levels in (("with", with_), ("without", without)):
        data["controller"]["stack"] = levels
        pair.append(hqp.parse_scenario(data, f"{config} {name} the avoidance"))
    return pair[0], pair[1]


#: torque_limited.yaml shows the projector losing the RCM under torque limits, with or without
#: the avoidance: it is not stable without it
UNSTABLE_PROJECTOR = {"torque_limited"}


@pytest.mark.slow
@pytest.mark.parametrize(
    "config", sorted(p.stem for p in CONFIGS.glob("*.yaml") if p.stem not in UNSTABLE_PROJECTOR)
)
def test_the_projectors_avoidance_keeps_a_stable_stack_stable(config):
    """The projector with and without a joint_limit_avoidance level: both within every limit;
    with the level, no joint moves faster than without it by more than a tenth of its velocity
    limit (lateral_paper.yaml's A7 reached 1.5 times its limit before the drop)."""
    with_, without = _avoidance_pair(config)
    robot = hqp.build_robot(with_.robot)
    speeds = {}
    for name, scenario in (("with", with_), ("without", without)):
        run = simulate(scenario, solver="projector")
        _in_limits(run, scenario)
        speeds[name] = (np.abs(run.log["qdot"]) / robot.velocity_limits).max(axis=0)
    assert np.all(speeds["with"] <= speeds["without"] + 0.1), speeds
