"""The robot contract (README, "Adding a robot"): a model as a user brings it, loaded by path from
anywhere, and every piece it lacks or gets wrong reported as one error naming the file.

The model is robots/panda/panda.xml rewritten as a model library would ship it: split over
included files, a mesh asset beside it, a hand with two sliding fingers (coupled by a tendon and
an equality, driven by one actuator, read by a sensor), position servos with force limits in
place of torque motors, no site named "flange", collision capsules not named after their links,
velocity limits nowhere in the MJCF, and a keyframe that includes the fingers.
"""

from __future__ import annotations

import copy
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import CONFIGS, ROOT
from test_robot import _max_differences

import hqp
from hqp.robots import RobotError, load_robot
from hqp.sim.run import simulate

PANDA = ROOT / "robots" / "panda" / "panda.xml"
VELOCITY = [2.175] * 4 + [2.61] * 3
TETRAHEDRON = "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0 0 0.05\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"


def library_model(folder: Path, metadata: dict | None = None, edit=None) -> Path:
    """Write the user's model into ``folder`` (``arm.xml`` including ``parts/bodies.xml``, a
    mesh in ``assets/``, ``robot.yaml`` with ``metadata``); ``edit(root)`` changes the tree
    first. Returns the main file."""
    root = ET.parse(PANDA).getroot()
    link7 = next(b for b in root.iter("body") if b.get("name") == "link7")
    site = link7.find("site")
    site.set("name", "attachment")
    hand = ET.SubElement(link7, "body", name="hand", pos="0 0 0.107")
    ET.SubElement(hand, "inertial", pos="0 0 0.03", mass="0.73", diaginertia="0.001 0.0025 0.0017")
    ET.SubElement(
        hand, "geom", name="hand_visual", type="mesh", mesh="hand_mesh", contype="0",
        conaffinity="0",
    )  # fmt: skip
    for side, sign in (("left", 1), ("right", -1)):
        finger = ET.SubElement(hand, "body", name=f"{side}_finger", pos="0 0 0.0584")
        ET.SubElement(
            finger, "inertial", pos="0 0 0.02", mass="0.015", diaginertia="2e-6 2e-6 1e-6"
        )
        ET.SubElement(
            finger, "joint", name=f"finger_{side}", type="slide", axis=f"0 {sign} 0",
            range="0 0.04",
        )  # fmt: skip
    for geom in root.iter("geom"):  # capsules named after what they are, not after the link
        name = geom.get("name", "")
        if name.endswith("_collision"):
            geom.set("name", name.replace("_collision", "_capsule"))
    actuator = root.find("actuator")
    for motor in list(actuator):  # position servos with the torque limits as force limits
        limit = motor.get("ctrlrange").split()[1]
        actuator.remove(motor)
        ET.SubElement(
            actuator, "general", name=motor.get("name"), joint=motor.get("joint"),
            gainprm="4500", biastype="affine", biasprm="0 -4500 -450", ctrlrange="-3 3",
            forcerange=f"-{limit} {limit}", forcelimited="true",
        )  # fmt: skip
    ET.SubElement(actuator, "general", name="gripper", tendon="split", ctrlrange="0 255")
    tendon = ET.SubElement(ET.SubElement(root, "tendon"), "fixed", name="split")
    for side in ("left", "right"):
        ET.SubElement(tendon, "joint", joint=f"finger_{side}", coef="0.5")
    ET.SubElement(
        ET.SubElement(root, "equality"), "joint", joint1="finger_left", joint2="finger_right"
    )
    ET.SubElement(ET.SubElement(root, "sensor"), "jointpos", name="grip", joint="finger_left")
    ET.SubElement(root.find("sensor"), "actuatorfrc", name="grip_force", actuator="gripper")
    key = root.find("keyframe/key")
    key.set("qpos", key.get("qpos") + " 0.04 0.04")
    key.set("ctrl", " ".join(["0"] * 8))
    ET.SubElement(ET.SubElement(root, "asset"), "mesh", name="hand_mesh", file="hand.obj")
    root.find("compiler").set("meshdir", "assets")
    if edit is not None:
        edit(root)
    # the kinematic tree in an included file
    world = root.find("worldbody")
    parts = folder / "parts"
    parts.mkdir(parents=True, exist_ok=True)
    (parts / "bodies.xml").write_text(
        ET.tostring(ET.Element("mujoco"), encoding="unicode").replace(
            "<mujoco />", f"<mujoco>{ET.tostring(world, encoding='unicode')}</mujoco>"
        )
    )
    index = list(root).index(world)
    root.remove(world)
    root.insert(index, ET.Element("include", file="parts/bodies.xml"))
    (folder / "assets").mkdir(exist_ok=True)
    (folder / "assets" / "hand.obj").write_text(TETRAHEDRON)
    main = folder / "arm.xml"
    main.write_text(ET.tostring(root, encoding="unicode"))
    meta = {"velocity_limits": VELOCITY, "flange": {"site": "attachment"}}
    if metadata is not None:
        meta = {k: v for k, v in {**meta, **metadata}.items() if v is not None}
    (folder / "robot.yaml").write_text(yaml.safe_dump(meta))
    return main


def test_a_library_model_loads_by_path_from_any_directory(tmp_path, monkeypatch):
    main = library_model(tmp_path / "models")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # the include and the mesh resolve against the model file
    robot = load_robot(main, base_position=(0.0, -0.1, 0.0), base_rpy_deg=(0.0, 0.0, 90.0))
    assert robot.name == "arm" and robot.source == main
    assert robot.joint_names == tuple(f"joint{i}" for i in range(1, 8))  # the fingers: locked
    assert robot.actuator_names == tuple(f"joint{i}" for i in range(1, 8))  # derived motors
    np.testing.assert_array_equal(robot.torque_limits, [87] * 4 + [12] * 3)  # the forceranges
    np.testing.assert_array_equal(robot.velocity_limits, VELOCITY)
    np.testing.assert_allclose(robot.q_home, np.deg2rad([0, -45, 0, -135, 0, 90, 45]))
    assert robot.collision_links == tuple(f"link{i}" for i in range(1, 7))
    assert robot.collision_geoms["link3"] == "link3_capsule"
    assert {"hand", "left_finger", "right_finger"} <= set(robot.link_names)
    worst = _max_differences(robot, n_samples=25)
    assert all(e < 1e-9 for e in worst.values()), worst
    mj = mujoco.MjModel.from_xml_string(robot.mjcf_xml)
    assert mj.nq == 7 and mj.nu == 7 and mj.ntendon == 0 and mj.neq == 0 and mj.nsensor == 0
    for a in range(mj.nu):  # τ = ctrl within the limit: torque motors
        assert mj.actuator_biastype[a] == 0 and mj.actuator_gear[a, 0] == 1.0
        assert mj.actuator_ctrlrange[a, 1] == robot.torque_limits[a]
    # the hand is carried: heavier than the bare arm at the same posture
    bare = load_robot("panda")
    g = [
        pin.computeGeneralizedGravity(r.pin_model, r.pin_model.createData(), r.q_home)
        for r in (robot, bare)
    ]
    assert abs(g[0][3]) > abs(g[1][3]) + 0.5


@pytest.mark.parametrize(
    "flange", [{"site": "attachment"}, {"body": "link7", "position": [0.0, 0.0, 0.107]}]
)
def test_the_flange_by_site_or_by_body_and_pose(tmp_path, flange):
    robot = load_robot(library_model(tmp_path, {"flange": flange}), tool_length=0.2)
    reference = load_robot("panda", tool_length=0.2)
    tips = []
    for r in (robot, reference):
        data = r.pin_model.createData()
        pin.framesForwardKinematics(r.pin_model, data, r.q_home)
        tips.append(data.oMf[r.pin_model.getFrameId("tool_tip")].translation.copy())
    np.testing.assert_allclose(tips[0], tips[1], atol=1e-12)


def test_a_geared_torque_motor_gives_its_limit_and_an_own_motor_is_kept(tmp_path):
    def edit(root):
        actuator = root.find("actuator")
        for general in list(actuator)[:2]:
            actuator.remove(general)
        ET.SubElement(
            actuator, "motor", name="geared", joint="joint1", gear="2", ctrlrange="-43.5 43.5"
        )
        ET.SubElement(actuator, "motor", name="direct", joint="joint2", ctrlrange="-80 80")

    robot = load_robot(library_model(tmp_path, None, edit))
    np.testing.assert_array_equal(robot.torque_limits[:3], [87.0, 80.0, 87.0])
    assert robot.actuator_names[:3] == ("joint1", "direct", "joint3")  # τ = ctrl: kept


def test_a_scenario_names_the_model_by_a_path_relative_to_itself(tmp_path, monkeypatch):
    library_model(tmp_path / "models")
    data = yaml.safe_load((CONFIGS / "panda_rcm.yaml").read_text())
    data["robot"]["model"] = "../models/arm.xml"
    data["events"][0]["link"] = "link4"
    scenarios = tmp_path / "scenarios"
    scenarios.mkdir()
    (scenarios / "mine.yaml").write_text(yaml.safe_dump(data))
    monkeypatch.chdir(ROOT)
    scenario = hqp.load_scenario(scenarios / "mine.yaml")
    assert scenario.robot.model == str((tmp_path / "models" / "arm.xml").resolve())
    result = simulate(scenario, duration=0.3)
    assert result.summary["stable"] and result.summary["rcm_distance_max_m"] < 0.5e-3
    assert result.summary["plant_joint_damping_from"] == "scenario"


def _drop(tag: str, name: str):
    def edit(root):
        for parent in root.iter():
            for child in list(parent):
                if child.tag == tag and child.get("name") == name:
                    parent.remove(child)

    return edit


def _set(tag: str, name: str, **attributes):
    """Set attributes of the element ``<tag name=name>`` (None: remove the attribute)."""

    def edit(root):
        for element in root.iter(tag):
            if element.get("name") == name:
                for key, value in attributes.items():
                    if value is None:
                        element.attrib.pop(key, None)
                    else:
                        element.set(key, value)

    return edit


def _add_free_body(root):
    body = ET.SubElement(root.find("worldbody"), "body", name="loose", pos="1 0 0")
    ET.SubElement(body, "freejoint")
    ET.SubElement(body, "geom", size="0.05")


def _mesh_only_link(root):
    link6 = next(b for b in root.iter("body") if b.get("name") == "link6")
    link6.remove(link6.find("inertial"))
    for geom in link6.findall("geom"):
        link6.remove(geom)
    ET.SubElement(link6, "geom", type="mesh", mesh="hand_mesh", contype="0", conaffinity="0")


# (id, metadata changes, tree edit, words the message must hold)
MISSING = [
    ("no flange", {"flange": None}, None, "no flange: add a site named 'flange'"),
    ("unknown flange site", {"flange": {"site": "tcp"}}, None, "no site named 'tcp'"),
    ("no velocity limits", {"velocity_limits": None}, None, "no velocity limits"),
    ("velocity limits of the wrong size", {"velocity_limits": [1.0] * 6}, None, "expected 7"),
    ("no torque limit", None, _set("general", "actuator3", forcelimited=None, forcerange=None),
     "no torque limit for joint 'joint3'"),
    ("no home posture", None, _drop("key", "home"), "no home posture"),
    ("a joint without range", None, _set("joint", "joint2", limited="false", range=None),
     "joint 'joint2' has no range"),
    ("unknown arm joint", {"arm_joints": ["joint1", "jointX"]}, None, "no joint named 'jointX'"),
    ("arm joints out of order", {"arm_joints": ["joint2", "joint1"]}, None, "in their order"),
    ("unknown metadata key", {"velocity_limit": VELOCITY}, None, "velocity_limit: unknown key"),
    ("torque limits beyond the model's", {"torque_limits": [100.0] * 7}, None,
     "beyond the model's own bound"),
    ("a floating body", None, _add_free_body, "is a free joint"),
    ("an inertia from a mesh", None, _mesh_only_link, "MuJoCo and Pinocchio read it differently"),
    ("a collision geom that is a mesh", {"collision_geoms": {"hand": "hand_visual"}}, None,
     "geom 'hand_visual' must be a capsule, cylinder or sphere"),
    ("a collision geom of another link", {"collision_geoms": {"link2": "link3_capsule"}}, None,
     "link 'link2' has no geom named 'link3_capsule'"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("kind", "metadata", "edit", "words"), MISSING, ids=[m[0] for m in MISSING]
)
def test_what_a_model_lacks_is_one_error_naming_the_file(tmp_path, kind, metadata, edit, words):
    main = library_model(tmp_path, metadata, edit)
    with pytest.raises(RobotError) as error:
        load_robot(main)
    message = str(error.value)
    assert words in message, message
    assert str(tmp_path) in message and "\n" not in message, message


def test_missing_files_name_themselves(tmp_path):
    main = library_model(tmp_path)
    (tmp_path / "assets" / "hand.obj").unlink()
    with pytest.raises(RobotError, match=r"arm\.xml: MuJoCo cannot compile it: .*hand\.obj"):
        load_robot(main)
    (tmp_path / "parts" / "bodies.xml").unlink()
    with pytest.raises(RobotError, match=r"the included file parts/bodies\.xml does not exist"):
        load_robot(main)
    with pytest.raises(RobotError, match="no such robot model file"):
        load_robot(tmp_path / "nothing.xml")


def test_the_cli_says_what_the_model_lacks_in_one_line(tmp_path):
    library_model(tmp_path / "models", {"velocity_limits": None})
    data = copy.deepcopy(yaml.safe_load((CONFIGS / "panda_rcm.yaml").read_text()))
    data["robot"]["model"] = "models/arm.xml"
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(data))
    run = subprocess.run(
        [sys.executable, "-m", "hqp.apps.cli", "check", str(tmp_path / "bad.yaml")],
        capture_output=True, text=True, cwd=ROOT,
    )  # fmt: skip
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in run.stderr, run.stderr
    assert lines[0].startswith(f"{tmp_path / 'bad.yaml'}: robot.model: ")
    assert "arm.xml: no velocity limits" in lines[0]


def test_an_event_on_a_link_without_collision_geometry_is_a_config_error():
    data = yaml.safe_load((CONFIGS / "panda_rcm.yaml").read_text())
    data["events"][0]["link"] = "link9"
    with pytest.raises(hqp.ConfigError, match=r"events\[0\]\.link: unknown link 'link9'"):
        hqp.parse_scenario(data, "events", CONFIGS)
    data = yaml.safe_load((CONFIGS / "paper.yaml").read_text())
    data["robot"]["model"] = str(ROOT / "robots" / "iiwa7" / "iiwa7.xml")
    scenario = hqp.parse_scenario(data, "by path", CONFIGS)  # the same robot, by its file
    assert scenario.robot.model.endswith("iiwa7.xml")


def test_the_model_s_own_damping_and_armature_are_kept_unless_the_scenario_sets_them(tmp_path):
    main = library_model(tmp_path, None, _set("joint", "joint4", damping="2.5", armature="0.2"))
    robot = load_robot(main)
    assert robot.joint_damping[3] == 2.5 and robot.armature[3] == 0.2
    assert robot.pin_model.armature[3] == 0.2
    np.testing.assert_array_equal(load_robot(main, armature=0.01).armature, np.full(7, 0.01))
    data = yaml.safe_load((CONFIGS / "panda_rcm.yaml").read_text())
    data["robot"]["model"] = str(main)
    for key in ("armature", "joint_damping"):
        del data["robot"][key]
    result = simulate(hqp.parse_scenario(data, "own damping"), duration=0.05)
    assert result.summary["plant_joint_damping_from"] == "robot model"
    assert result.summary["plant_joint_damping"][3] == 2.5


def test_the_reach_is_the_arm_s_own():
    """Over the joint ranges, not the q = 0 posture's (the Panda is not stretched at q = 0: its
    tool tip is 0.61 m from the shoulder there, against a reach of 1.04 m with a 0.2 m tool)."""
    from hqp.config.ik import arm_reach

    rng = np.random.default_rng(3)
    for name, tool in (("iiwa7", 0.1742), ("panda", 0.2)):
        robot = load_robot(name, tool_length=tool)
        shoulder, reach = arm_reach(robot.pin_model)
        model, data = robot.pin_model, robot.pin_model.createData()
        sampled = []
        for q in rng.uniform(robot.q_lower, robot.q_upper, (500, 7)):
            pin.framesForwardKinematics(model, data, q)
            sampled.append(
                np.linalg.norm(data.oMf[model.getFrameId("tool_tip")].translation - shoulder)
            )
        assert max(sampled) <= reach  # no posture reaches further
        if name == "iiwa7":
            assert reach == pytest.approx(0.926 + tool, abs=1e-12)  # the stretched arm
        else:
            pin.framesForwardKinematics(model, data, np.zeros(7))
            at_zero = np.linalg.norm(data.oMf[model.getFrameId("tool_tip")].translation - shoulder)
            assert at_zero < 0.65 and 1.0 < reach < 1.05
    data = yaml.safe_load((CONFIGS / "panda_rcm.yaml").read_text())
    for distance, refused in ((reach - 0.01, False), (reach + 0.01, True)):
        data["scene"]["trocar"] = [distance, 0.0, 0.333]  # (the shoulder is at 0.333 m)
        with pytest.raises(hqp.ConfigError) as error:  # (the tool does not start there)
            hqp.parse_scenario(copy.deepcopy(data), "reach", CONFIGS)
        assert ("out of reach" in str(error.value)) == refused, str(error.value)
