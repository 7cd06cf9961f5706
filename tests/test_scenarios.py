"""Every shipped scenario runs, and its physical outcome is asserted (not just that it ran)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import CONFIGS, ROOT, without_events

import hqp
from hqp.sim.run import simulate


def with_formulation(scenario: hqp.Scenario, formulation: str) -> hqp.Scenario:
    stack = [
        t.model_copy(update={"formulation": formulation}) if t.type == "rcm" else t
        for t in scenario.controller.stack
    ]
    return scenario.model_copy(
        update={"controller": scenario.controller.model_copy(update={"stack": stack})}
    )


@pytest.fixture(scope="module")
def paper_run(paper_scenario):
    return simulate(paper_scenario)


@pytest.fixture(scope="module")
def improved_run():
    return simulate(hqp.load_scenario(CONFIGS / "paper_improved.yaml"))


def test_paper_scenario_is_stable_and_bounded(paper_run):
    s = paper_run.summary
    assert s["stable"] and s["ticks"] == 6000 and s["steps"] == 24000
    # the faithful reproduction: D is bounded but well above the paper's 0.5 mm (README)
    assert 0.5e-3 < s["rcm_distance_max_before_collision_m"] < 10e-3
    assert s["tooltip_error_max_m"] < 0.05
    assert s["collision_external_torque_peak_nm"] > 3.0
    assert s["posture_deflection_max_deg"] > 2.0
    assert s["torque_saturation_fraction"] == 0.0


def test_paper_latch_freezes_the_posture_reference(paper_run):
    log = paper_run.log
    t = log["t"]
    before = t < 2.7
    np.testing.assert_allclose(log["q_d"][before], log["q"][before])  # q_d = q until 2.7 s
    after = t >= 2.7
    latched = np.broadcast_to(log["q"][after][0], log["q_d"][after].shape)
    np.testing.assert_allclose(log["q_d"][after], latched)  # then q(2.7 s)


def test_improved_scenario_meets_its_targets(improved_run):
    s = improved_run.summary
    assert s["stable"]
    assert s["rcm_distance_max_m"] <= 0.5e-3
    assert s["tooltip_error_max_m"] < 2e-3
    assert s["collision_external_torque_peak_nm"] >= 3.0
    assert s["posture_deflection_max_deg"] >= 2.0
    assert s["posture_recovery_error_deg"] <= 0.5


def test_minimum_jerk_reference_is_logged(improved_run):
    log = improved_run.log
    np.testing.assert_allclose(log["tooltip_ref"][0], [0.0, 0.5, 0.1])
    np.testing.assert_allclose(log["tooltip_ref"][-1], [0.0, 0.55, 0.05], atol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("formulation", ["distance", "vector"])
def test_paper_scenario_stays_stable_for_30_s(paper_scenario, formulation):
    result = simulate(with_formulation(paper_scenario, formulation), duration=30.0)
    assert result.summary["stable"], result.stop_reason
    assert result.summary["ticks"] == 30000


@pytest.mark.slow
def test_improved_scenario_stays_within_half_a_millimetre_for_30_s():
    result = simulate(hqp.load_scenario(CONFIGS / "paper_improved.yaml"), duration=30.0)
    assert result.summary["stable"], result.stop_reason
    assert result.summary["rcm_distance_max_m"] <= 0.5e-3


@pytest.fixture(scope="module")
def panda_run():
    return simulate(hqp.load_scenario(CONFIGS / "panda_rcm.yaml"))


def test_panda_scenario_meets_its_targets(panda_run):
    """paper_improved's stack on the Panda (README, "A second robot")."""
    s = panda_run.summary
    assert s["stable"] and s["ticks"] == 6000
    assert s["rcm_distance_max_m"] <= 0.5e-3
    assert s["tooltip_error_max_m"] <= 2e-3
    assert s["collision_external_torque_peak_nm"] >= 3.0  # the collision did push
    assert s["posture_deflection_max_deg"] >= 2.0
    assert s["posture_recovery_error_deg"] <= 0.5
    assert s["joint_limit_excess_max_deg"] == 0.0 and s["torque_saturation_fraction"] == 0.0
    assert s["collisions"][0]["link"] == "link3"
    np.testing.assert_allclose(panda_run.log["tooltip_ref"][0], [0.5, 0.0, 0.15])


@pytest.mark.slow
def test_panda_scenario_stays_within_half_a_millimetre_for_30_s():
    result = simulate(hqp.load_scenario(CONFIGS / "panda_rcm.yaml"), duration=30.0)
    assert result.summary["stable"], result.stop_reason
    assert result.summary["rcm_distance_max_m"] <= 0.5e-3
    assert result.summary["tooltip_error_max_m"] <= 2e-3


def test_every_shipped_config_runs_shortened():
    for path in sorted(CONFIGS.glob("*.yaml")):
        scenario = hqp.load_scenario(path)
        result = simulate(scenario, duration=0.5)
        s = result.summary
        assert s["stable"], f"{path.name}: {result.stop_reason}"
        if s["rcm_distance_max_m"] is not None:
            assert s["rcm_distance_max_m"] < 5e-3, path.name
        assert s["tooltip_error_max_m"] < 5e-3, path.name


def test_cli_run_writes_the_outputs(tmp_path):
    out = tmp_path / "run"
    config = without_events(CONFIGS / "paper.yaml", tmp_path)  # (0.3 s: before the collision)
    cmd = [sys.executable, "-m", "hqp.apps.cli", "run", str(config)]
    run = subprocess.run(
        [*cmd, "--out", str(out), "--duration", "0.3", "--quiet"],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert run.returncode == 0, run.stderr
    summary = json.loads((out / "summary.json").read_text())
    for key in (
        "solver", "duration_s", "steps", "wall_time_s", "stable", "rcm_distance_max_m",
        "rcm_distance_max_before_collision_m", "rcm_distance_max_collision_m",
        "tooltip_error_max_m", "tooltip_error_rms_m", "collision_external_torque_peak_nm",
        "posture_deflection_max_deg", "posture_recovery_error_deg", "torque_saturation_fraction",
    ):  # fmt: skip
        assert key in summary
    assert summary["duration_s"] == 0.3 and summary["steps"] == 1200
    log = np.load(out / "log.npz")
    for key in ("t", "q", "qdot", "tau_c", "tooltip", "tooltip_ref", "rcm_distance", "tau_ext"):
        assert log[key].shape[0] == 300
    for name in ("rcm_distance.png", "tooltip.png", "joints.png"):
        assert (out / name).stat().st_size > 10_000
    d_max = f"{1e3 * summary['rcm_distance_max_m']:.3g} mm"  # (the table's row, in mm)
    assert any(line.split() == ["RCM", "distance", "D", "max", *d_max.split()]
               for line in run.stdout.splitlines()), run.stdout  # fmt: skip
