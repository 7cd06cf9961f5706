"""What the arm cannot hold at the start (``hqp.config.feasibility``): a scenario whose gravity
torque at q0, payload included, exceeds a torque limit is refused in one line naming the joint,
the torque and the limit (``hqp check`` exits 2), unless ``below_gravity_ok``; above 90 % of a
limit ``hqp check`` warns."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import CONFIGS

import hqp
from hqp.apps.cli import main
from hqp.config.feasibility import GRAVITY_WARNING, gravity_load, scenario_warnings
from hqp.core.errors import ConfigError


def _data(**limits) -> dict:
    data = yaml.safe_load((CONFIGS / "paper_improved.yaml").read_text())
    data["robot"]["torque_limits"] = limits
    return data


def _a4_limit_fraction(fraction: float) -> list[float]:
    """Per-joint limits at the robot's own, A4's at ``fraction`` of the gravity torque it needs
    at q0 (paper_improved.yaml: A4 carries the most, 21 N m)."""
    scenario = hqp.parse_scenario(_data(), "paper_improved")
    robot = hqp.build_robot(scenario.robot)
    q0 = np.deg2rad(scenario.robot.q0_deg)
    g = pin.computeGeneralizedGravity(robot.pin_model, robot.pin_model.createData(), q0)
    limits = [float(x) for x in robot.torque_limits]
    limits[3] = abs(float(g[3])) * fraction
    return limits


def test_gravity_at_q0_beyond_a_limit_is_refused_naming_the_joint():
    with pytest.raises(ConfigError) as error:
        hqp.parse_scenario(_data(per_joint=_a4_limit_fraction(0.8)), "weak A4")
    text = str(error.value)
    assert "robot.torque_limits" in text and "A4 needs 21." in text
    assert "125 % of its limit 17." in text and len(text.strip().splitlines()) == 1, text
    # the payload counts: without it the same limits hold the arm
    light = _data(per_joint=_a4_limit_fraction(0.8))
    light["robot"]["payload"] = None
    hqp.parse_scenario(light, "no payload")


def test_an_intended_limit_below_gravity_loads_and_is_warned_of():
    data = _data(per_joint=_a4_limit_fraction(0.8), below_gravity_ok=True)
    scenario = hqp.parse_scenario(data, "weak A4, intended")
    warnings = scenario_warnings(scenario, hqp.build_robot(scenario.robot))
    assert len(warnings) == 1 and "A4" in warnings[0] and "125 %" in warnings[0]


def test_hqp_check_exits_2_on_gravity_beyond_a_limit_and_warns_above_90_percent(tmp_path, capsys):
    over, near = tmp_path / "over.yaml", tmp_path / "near.yaml"
    over.write_text(yaml.safe_dump(_data(per_joint=_a4_limit_fraction(0.95))))
    near.write_text(yaml.safe_dump(_data(per_joint=_a4_limit_fraction(1.0 / 0.95))))
    assert main(["check", str(over)]) == 2
    err = capsys.readouterr().err
    assert "A4 needs" in err and "105 %" in err
    assert main(["check", str(near)]) == 0
    out = capsys.readouterr()
    assert "ok:" in out.out and "warning: A4 needs" in out.err and "95 %" in out.err


def test_every_shipped_scenario_holds_its_arm_within_the_warning():
    for path in sorted(CONFIGS.glob("*.yaml")):
        scenario = hqp.load_scenario(path)
        g, limit = gravity_load(scenario, hqp.build_robot(scenario.robot))
        assert np.all(np.abs(g) <= GRAVITY_WARNING * limit), path.name
