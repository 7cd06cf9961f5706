"""Strict scenario loading: every bad input is one clear message with the file and key path."""

from __future__ import annotations

import copy
import subprocess
import sys

import numpy as np
import pytest
import yaml
from conftest import CONFIGS, ROOT

import hqp
from hqp.config.scenario import parse_scenario

PAPER = yaml.safe_load((CONFIGS / "paper.yaml").read_text())

DROP = object()


def mutate(path: str, value):
    """The paper's data with the entry at a dotted path (``a.b[0].c``) replaced or dropped."""
    data = copy.deepcopy(PAPER)
    keys = []
    for part in path.replace("]", "").split("."):
        name, *indices = part.split("[")
        keys.append(name)
        keys.extend(int(i) for i in indices)
    node = data
    for key in keys[:-1]:
        node = node[key]
    if value is DROP:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    return data


TIP = "controller.stack[0]"
RCM = "controller.stack[1]"
POSTURE = "controller.stack[2]"

# (id, data, key path expected in the message, words expected in the message)
BAD = [
    ("unknown top key", {**PAPER, "simluation": {}}, "simluation", "unknown key"),
    ("misspelled robot key", mutate("robot.q0", [0] * 7), "robot.q0", "unknown key"),
    ("misspelled task key", mutate(f"{TIP}.stifness", 700), f"{TIP}.stifness", "unknown key"),
    ("missing q0", mutate("robot.q0_deg", DROP), "robot.q0_deg", "missing"),
    ("missing stack", mutate("controller.stack", DROP), "controller.stack", "missing"),
    ("empty stack", mutate("controller.stack", []), "controller.stack", "at least 1"),
    ("unknown task type", mutate(f"{RCM}.type", "rcmm"), f"{RCM}.type", "unknown type 'rcmm'"),
    ("unknown robot", mutate("robot.model", "iiwa99"), "robot.model", "unknown robot"),
    ("unknown frame", mutate(f"{TIP}.frame", "tooltip"), f"{TIP}.frame", "unknown frame 'tooltip'"),
    ("unknown solver", mutate("controller.solver", "qp"), "controller.solver", "unknown solver"),
    ("negative gain", mutate(f"{TIP}.stiffness", -700.0), f"{TIP}.stiffness", "number >= 0"),
    ("string gain", mutate(f"{TIP}.damping", "70"), f"{TIP}.damping", "got '70'"),
    ("nan gain", mutate(f"{RCM}.stiffness", float("nan")), f"{RCM}.stiffness", "finite"),
    (
        "inf gain",
        mutate(f"{POSTURE}.stiffness", float("inf")),
        f"{POSTURE}.stiffness",
        "number >= 0",
    ),
    (
        "gain of wrong size",
        mutate(f"{TIP}.stiffness", [700, 700]),
        f"{TIP}.stiffness",
        "expected a scalar, 3",
    ),
    (
        "joint gain wrong size",
        mutate(f"{POSTURE}.stiffness", [100] * 6),
        f"{POSTURE}.stiffness",
        "7",
    ),
    (
        "asymmetric gain",
        mutate(f"{TIP}.stiffness", [[1, 2, 0], [0, 1, 0], [0, 0, 1]]),
        f"{TIP}.stiffness",
        "symmetric",
    ),
    (
        "non-square gain",
        mutate(f"{TIP}.stiffness", [[1, 0], [0, 1, 0]]),
        f"{TIP}.stiffness",
        "square",
    ),
    (
        "negative damping ratio",
        mutate(f"{POSTURE}.damping_ratio", -1.0),
        f"{POSTURE}.damping_ratio",
        "greater than or equal to 0",
    ),
    (
        "duplicate task names",
        mutate(f"{RCM}.name", "tool_tip"),
        "controller.stack",
        "unique, repeated: tool_tip",
    ),
    ("q0 wrong length", mutate("robot.q0_deg", [0.0] * 6), "robot.q0_deg", "expected 7"),
    (
        "q0 outside limits",
        mutate("robot.q0_deg", [0, 0, 0, 125.0, 0, 0, 0]),
        "robot.q0_deg",
        "A4 = 125 deg",
    ),
    ("q0 not numbers", mutate("robot.q0_deg", "zero"), "robot.q0_deg", "valid list"),
    (
        "trocar out of reach",
        mutate("scene.trocar", [0.0, 2.0, 0.1]),
        "scene.trocar",
        "out of reach",
    ),
    ("trocar wrong shape", mutate("scene.trocar", [0.0, 0.5]), "scene.trocar", "at least 3"),
    ("rcm without trocar", mutate("scene.trocar", DROP), "scene.trocar", "RCM task"),
    (
        "non-positive torque limit",
        mutate("robot.torque_limits", {"per_joint": [176, 176, 110, 110, 110, 40, 0]}),
        "robot.torque_limits.per_joint[6]",
        "greater than 0",
    ),
    (
        "torque scale zero",
        mutate("robot.torque_limits", {"scale": 0.0}),
        "robot.torque_limits.scale",
        "greater than 0",
    ),
    (
        "torque limits wrong length",
        mutate("robot.torque_limits", {"per_joint": [100.0] * 3}),
        "robot.torque_limits.per_joint",
        "expected 7",
    ),
    ("zero duration", mutate("simulation.duration", 0.0), "simulation.duration", "greater than 0"),
    (
        "negative timestep",
        mutate("simulation.timestep", -0.001),
        "simulation.timestep",
        "greater than 0",
    ),
    (
        "timestep above 1 ms",
        mutate("simulation.timestep", 0.002),
        "simulation.timestep",
        "less than or equal to 0.001",
    ),
    (
        "control period not a multiple",
        mutate("simulation.control_period", 0.0011),
        "simulation",
        "whole multiple",
    ),
    (
        "unknown integrator",
        mutate("simulation.integrator", "rk4"),
        "simulation.integrator",
        "'RK4'",
    ),
    (
        "reference window reversed",
        mutate(f"{TIP}.reference.t_end", 0.0),
        f"{TIP}.reference.t_end",
        "greater than 0",
    ),
    (
        "reference point wrong shape",
        mutate(f"{TIP}.reference.goal", [0.0, 0.55]),
        f"{TIP}.reference.goal",
        "at least 3",
    ),
    (
        "unknown reference type",
        mutate(f"{TIP}.reference.type", "spline"),
        f"{TIP}.reference.type",
        "unknown type 'spline'",
    ),
    (
        "unknown rcm formulation",
        mutate(f"{RCM}.formulation", "angle"),
        f"{RCM}.formulation",
        "'distance' or 'vector'",
    ),
    (
        "collision unknown link",
        mutate("events[0].link", "link_9"),
        "events[0].link",
        "unknown link",
    ),
    ("collision window reversed", mutate("events[0].t_end", 2.0), "events[0]", "must be after"),
    ("tool length zero", mutate("robot.tool.length", 0.0), "robot.tool.length", "greater than 0"),
    ("bool as number", mutate(f"{RCM}.stiffness", True), f"{RCM}.stiffness", "valid number"),
    ("top level not a mapping", [1, 2], "", "expected a mapping"),
]


@pytest.mark.parametrize(("data", "path", "words"), [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_config_gives_one_clear_message(data, path, words):
    with pytest.raises(hqp.ConfigError) as info:
        parse_scenario(data, "bad.yaml")
    message = str(info.value)
    lines = [line for line in message.splitlines() if line.startswith(f"bad.yaml: {path}")]
    assert lines, message
    assert words in lines[0], message
    assert len(info.value.problems) == 1, message


def test_catalogue_is_large():
    assert len(BAD) >= 30


def test_paper_config_holds_the_paper_parameters(paper_scenario):
    tip, rcm, posture = paper_scenario.controller.stack
    assert (tip.stiffness, tip.damping) == (700.0, 70.0)
    assert (rcm.stiffness, rcm.damping, rcm.formulation) == (500.0, 50.0, "distance")
    assert (posture.stiffness, posture.damping_ratio, posture.reference.t_latch) == (
        100.0,
        30.0,
        2.7,
    )
    assert paper_scenario.robot.q0_deg == [15.2, 31.9, 50.5, 115.9, -127.3, 49.0, 0.0]
    assert paper_scenario.scene.trocar == [0.0, 0.5, 0.1]
    assert tip.reference.goal == [0.0, 0.55, 0.05]
    (collision,) = paper_scenario.events
    assert (collision.link, collision.t_start, collision.t_end, collision.stiffness) == (
        "link_3",
        3.0,
        4.0,
        30.0,
    )


def test_malformed_yaml_names_the_line(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("robot:\n  model: iiwa7\n  q0_deg: [0, 0\ncontroller: {}\n")
    with pytest.raises(hqp.ConfigError) as info:
        hqp.load_scenario(path)
    assert str(path) in str(info.value) and "malformed YAML at line" in str(info.value)


def test_cli_check_exits_2_without_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(mutate(f"{TIP}.stifness", 700)))
    run = subprocess.run(
        [sys.executable, "-m", "hqp.apps.cli", "check", str(CONFIGS / "paper.yaml"), str(bad)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert run.returncode == 2
    assert "Traceback" not in run.stderr
    assert f"{bad}: {TIP}.stifness: unknown key" in run.stderr
    assert "paper.yaml: ok" in run.stdout


def test_every_shipped_config_validates():
    for path in sorted(CONFIGS.glob("*.yaml")):
        hqp.load_scenario(path)


def test_a_key_given_twice_is_an_error(tmp_path):
    path = tmp_path / "twice.yaml"
    text = (
        (CONFIGS / "paper.yaml")
        .read_text()
        .replace("      stiffness: 700.0", "      stiffness: 700.0\n      stiffness: 900.0", 1)
    )
    path.write_text(text)
    with pytest.raises(hqp.ConfigError) as info:
        hqp.load_scenario(path)
    assert "the key 'stiffness' is given twice" in str(info.value)


def test_a_yaml_exponent_read_as_text_gets_a_hint():
    with pytest.raises(hqp.ConfigError) as info:
        parse_scenario(mutate(f"{TIP}.stiffness", "7e2"), "bad.yaml")
    assert "YAML reads '7e2' as text" in str(info.value)


def _lateral_data():
    return yaml.safe_load((ROOT / "configs" / "lateral.yaml").read_text())


def test_initial_tool_is_solved_into_q0_within_the_limits():
    import pinocchio as pin

    data = _lateral_data()
    scenario = parse_scenario(data, "lateral.yaml")
    assert scenario.robot.initial_tool is None and len(scenario.robot.q0_deg) == 7
    robot = hqp.build_robot(scenario.robot)
    q0 = np.deg2rad(scenario.robot.q0_deg)
    assert np.all(q0 >= robot.q_lower + np.deg2rad(2.0) - 1e-12)
    assert np.all(q0 <= robot.q_upper - np.deg2rad(2.0) + 1e-12)
    model = robot.pin_model
    d = model.createData()
    pin.framesForwardKinematics(model, d, q0)
    tip = d.oMf[model.getFrameId("tool_tip")]
    np.testing.assert_allclose(tip.translation, [0.0, 0.5, 0.1], atol=1e-9)
    axis = np.array([0.0, 0.7071, -0.7071]) / np.linalg.norm([0.0, 0.7071, -0.7071])
    np.testing.assert_allclose(tip.rotation[:, 2], axis, atol=1e-9)
    # the dumped scenario loads again, with q0 explicit
    again = parse_scenario(scenario.model_dump(), "dumped")
    assert again.robot.q0_deg == scenario.robot.q0_deg


def test_initial_tool_errors():
    data = _lateral_data()
    data["robot"]["initial_tool"]["tip"] = [0.0, 1.6, 0.1]
    with pytest.raises(hqp.ConfigError, match=r"robot.initial_tool: no posture within the joint"):
        parse_scenario(data, "far.yaml")
    data = _lateral_data()
    data["robot"]["q0_deg"] = [0.0] * 7
    with pytest.raises(hqp.ConfigError, match="q0_deg or as initial_tool, not both"):
        parse_scenario(data, "both.yaml")
    data = _lateral_data()
    del data["robot"]["initial_tool"]["axis"]  # the tip is at the trocar: no direction
    with pytest.raises(hqp.ConfigError, match=r"initial_tool\.axis: give the shaft's axis"):
        parse_scenario(data, "axis.yaml")


def test_a_shaft_that_starts_off_the_trocar_is_refused_unless_intended():
    data = copy.deepcopy(PAPER)
    data["robot"]["q0_deg"][6] = 10.0  # rolls the tool only: still through the trocar
    parse_scenario(data, "roll.yaml")
    data["robot"]["base"]["position"] = [0.0, 0.0, -0.30]  # 4 cm up: the shaft misses it
    with pytest.raises(hqp.ConfigError, match=r"scene.trocar: the shaft passes 40.2 mm"):
        parse_scenario(data, "offset.yaml")
    data["scene"]["initial_offset_ok"] = True
    parse_scenario(data, "intended.yaml")
