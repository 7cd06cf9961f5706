"""The robot descriptions (iiwa7, panda): Pinocchio against MuJoCo, against the data sheets, and
the loader's API."""

from __future__ import annotations

import os
import tempfile

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from hqp.robots import PAYLOAD, Payload, RobotError, available_robots, load_robot

PAPER_BASE = {"base_position": (0.0, 0.0, -0.34), "base_rpy_deg": (0.0, 0.0, 180.0)}
#: each robot with a base placement that is not the identity (panda: configs/panda_rcm.yaml's)
PLACED = {
    "iiwa7": {"name": "iiwa7", **PAPER_BASE},
    "panda": {"name": "panda", "base_position": (0.0, -0.1, 0.0), "base_rpy_deg": (0.0, 0.0, 90.0)},
}
Q0 = np.deg2rad([15.2, 31.9, 50.5, 115.9, -127.3, 49.0, 0.0])  # the paper's q(0)
SITES = ("flange", "tool_tip")
TOL = 1e-9

# CAD inertial set of the reference file: mass, com (x, y, z), Ixx Iyy Izz Ixy Ixz Iyz.
INERTIALS = {
    "link_0": (4.855658, (-0.012857, 0, 0.069964), (0.017839, 0.022294, 0.021334, 0, 0.000781, 0)),
    "link_1": (3.394011, (0, -0.034819, 0.123299), (0.021383, 0.020403, 0.007563, 0, 0, 0.003797)),
    "link_2": (4.031991, (0, 0.029293, 0.086944), (0.031697, 0.030080, 0.009666, 0, 0, 0.005889)),
    "link_3": (3.394011, (0, 0.034819, 0.123299), (0.021383, 0.020403, 0.007563, 0, 0, -0.003797)),
    "link_4": (4.031989, (0, -0.029293, 0.086944), (0.031695, 0.030079, 0.009665, 0, 0, -0.005889)),
    "link_5": (1.529239, (0, -0.029824, 0.076267), (0.008485, 0.007136, 0.003848, 0, 0, 0.002806)),
    "link_6": (2.403626, (0, 0.000320, 0.004950), (0.007067, 0.006804, 0.004629, 0, 0, 0.000311)),
    "link_7": (0.259474, (0.000003, -0.000002, 0.013782), (0.000171, 0.000171, 0.000299, 0, 0, 0)),
}


def _raw_pinocchio(xml: str) -> pin.Model:
    """pin.buildModelFromMJCF on ``xml`` as is, without the loader's base correction."""
    fd, path = tempfile.mkstemp(suffix=".xml")
    with os.fdopen(fd, "w") as f:
        f.write(xml)
    try:
        return pin.buildModelFromMJCF(path)
    finally:
        os.unlink(path)


def _both(robot):
    """MuJoCo (model, data) and Pinocchio (model, data) of one description."""
    mj = mujoco.MjModel.from_xml_string(robot.mjcf_xml)
    return mj, mujoco.MjData(mj), robot.pin_model, robot.pin_model.createData()


def _mujoco(mj, md, q, v):
    """MuJoCo's M, bias forces (C v + g) and site poses {name: (position, rotation)}."""
    md.qpos[:], md.qvel[:] = q, v
    mujoco.mj_forward(mj, md)
    M = np.zeros((mj.nv, mj.nv))
    mujoco.mj_fullM(mj, md, M)
    sites = {s: (md.site(s).xpos.copy(), md.site(s).xmat.reshape(3, 3).copy()) for s in SITES}
    return M, md.qfrc_bias.copy(), sites


def _pinocchio(model, data, q, v):
    """Pinocchio's M (symmetrised), g, nle = C v + g and frame poses."""
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    g = pin.computeGeneralizedGravity(model, data, q).copy()
    h = pin.nonLinearEffects(model, data, q, v).copy()
    pin.framesForwardKinematics(model, data, q)
    frames = {s: data.oMf[model.getFrameId(s)] for s in SITES}
    return M, g, h, {s: (f.translation.copy(), f.rotation.copy()) for s, f in frames.items()}


def _max_differences(robot, n_samples=100, seed=0):
    """Largest |Pinocchio - MuJoCo| for M, g, nle, site positions and rotations."""
    mj, md, model, data = _both(robot)
    rng = np.random.default_rng(seed)
    worst = dict.fromkeys(("M", "g", "nle", "pos", "rot"), 0.0)
    for _ in range(n_samples):
        q = rng.uniform(robot.q_lower, robot.q_upper)
        v = rng.uniform(-robot.velocity_limits, robot.velocity_limits)
        M_mj, g_mj, sites = _mujoco(mj, md, q, np.zeros(robot.nq))
        _, h_mj, _ = _mujoco(mj, md, q, v)
        M_pin, g_pin, h_pin, frames = _pinocchio(model, data, q, v)
        err = {"M": M_pin - M_mj, "g": g_pin - g_mj, "nle": h_pin - h_mj}
        err["pos"] = np.concatenate([frames[s][0] - sites[s][0] for s in SITES])
        err["rot"] = np.concatenate([(frames[s][1] - sites[s][1]).ravel() for s in SITES])
        for key, e in err.items():
            worst[key] = max(worst[key], float(np.max(np.abs(e))))
    return worst


# 1. Pinocchio and MuJoCo are the same robot.


@pytest.mark.parametrize("armature", [0.0, 0.5])
@pytest.mark.parametrize("robot", list(PLACED))
def test_pinocchio_matches_mujoco(robot, armature):
    worst = _max_differences(load_robot(**PLACED[robot], armature=armature))
    assert all(e < TOL for e in worst.values()), worst


@pytest.mark.parametrize(
    "payload",
    [
        Payload(0.8, (0.0, 0.0, 0.06)),
        Payload(2.5, (0.03, -0.02, 0.12), 0.05),
        Payload(1.0, radius=0),
    ],
    ids=["on the axis", "off the axis", "point mass"],
)
@pytest.mark.parametrize("robot", list(PLACED))
def test_pinocchio_matches_mujoco_with_a_payload(robot, payload):
    """The payload (a body welded to the flange: MuJoCo keeps it, Pinocchio merges it into the
    last joint) gives both models the same M, g and C q̇ + g, and it is there: the gravity
    torque changes by more than the tolerance."""
    loaded = load_robot(**PLACED[robot], armature=0.01, payload=payload)
    worst = _max_differences(loaded)
    assert all(e < TOL for e in worst.values()), worst
    assert loaded.payload == payload and PAYLOAD in loaded.link_names
    bare = load_robot(**PLACED[robot], armature=0.01)
    q = bare.q_home + 0.3
    g = [
        pin.computeGeneralizedGravity(r.pin_model, r.pin_model.createData(), q)
        for r in (loaded, bare)
    ]
    assert np.abs(g[0] - g[1]).max() > 0.1  # [N m]


def test_a_bad_payload_is_a_robot_error():
    for payload, words in (
        (Payload(-1.0), "mass must be a finite number >= 0"),
        (Payload(1.0, (0.0, 0.0)), "centre must be 3 finite numbers"),  # type: ignore[arg-type]
        (Payload(1.0, radius=float("nan")), "radius must be a finite number >= 0"),
    ):
        with pytest.raises(RobotError, match=words) as info:
            load_robot("iiwa7", payload=payload)
        assert info.value.argument == "payload"


@pytest.mark.parametrize("robot", list(PLACED))
def test_armature_is_on_the_diagonal_of_both_models(robot):
    arm = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7])
    plain, heavy = load_robot(**PLACED[robot]), load_robot(**PLACED[robot], armature=arm)
    for robot in (plain, heavy):
        assert _max_differences(robot, n_samples=5)["M"] < TOL
    mj0, md0, model0, data0 = _both(plain)
    mj1, md1, model1, data1 = _both(heavy)
    zero, q = np.zeros(7), plain.q_home
    added_mj = _mujoco(mj1, md1, q, zero)[0] - _mujoco(mj0, md0, q, zero)[0]
    added_pin = pin.crba(model1, data1, q) - pin.crba(model0, data0, q)
    np.testing.assert_allclose(np.triu(added_mj), np.diag(arm), atol=TOL)
    np.testing.assert_allclose(np.triu(added_pin), np.diag(arm), atol=TOL)


@pytest.mark.parametrize("robot", list(PLACED))
def test_the_comparison_catches_an_uncorrected_base(robot):
    """buildModelFromMJCF drops the base's pose: without the loader's fix the frames are off."""
    robot = load_robot(**PLACED[robot])
    mj, md, _, _ = _both(robot)
    raw = _raw_pinocchio(robot.mjcf_xml)
    _, _, _, frames = _pinocchio(raw, raw.createData(), robot.q_home, np.zeros(7))
    _, _, sites = _mujoco(mj, md, robot.q_home, np.zeros(7))
    assert np.linalg.norm(frames["flange"][0] - sites["flange"][0]) > 0.1


# 2. The data sheet's reference values.


@pytest.mark.parametrize("placement", [{}, PAPER_BASE])
def test_reference_gravity_and_inertia_at_q0(placement):
    robot = load_robot(**placement)
    model, data = robot.pin_model, robot.pin_model.createData()
    # Sign: the reference file's g(q0) is "the torque that holds the arm", i.e. tau with
    # M qdd + C qdot + g = tau and qdd = qdot = 0: tau = g = pin.computeGeneralizedGravity
    # (= MuJoCo's qfrc_bias at rest), not its negative.
    g = pin.computeGeneralizedGravity(model, data, Q0)
    np.testing.assert_allclose(g, [0, -11.358, -6.642, -16.715, -0.247, -0.201, 0], atol=1e-3)
    diag = np.diag(pin.crba(model, data, Q0))
    ref = [0.5992, 1.4305, 0.5278, 0.6476, 0.0131, 0.0099, 0.0003]
    np.testing.assert_allclose(diag, ref, atol=1e-4)


def test_holding_torque_of_a2_with_the_arm_horizontal():
    robot = load_robot()
    q = np.zeros(7)
    q[1] = np.pi / 2
    g = pin.computeGeneralizedGravity(robot.pin_model, robot.pin_model.createData(), q)
    assert abs(abs(g[1]) - 65.25) < 0.01, g


def test_mujoco_inertials_are_the_cad_table():
    """Checks fullinertia's order (Ixx Iyy Izz Ixy Ixz Iyz) independently of Pinocchio."""
    mj = mujoco.MjModel.from_xml_string(load_robot().mjcf_xml)
    for body, (mass, com, (ixx, iyy, izz, ixy, ixz, iyz)) in INERTIALS.items():
        b = mj.body(body)
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, b.iquat)
        R = R.reshape(3, 3)
        inertia = R @ np.diag(b.inertia) @ R.T
        expected = [[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]
        np.testing.assert_allclose(inertia, expected, atol=1e-12, err_msg=body)
        np.testing.assert_allclose(b.ipos, com, atol=1e-12, err_msg=body)
        assert b.mass[0] == pytest.approx(mass, abs=1e-12)
        assert b.pos[:2].tolist() == [0.0, 0.0]  # every joint origin on the z axis


# 3. Frames: the paper's scene.


def test_flange_and_tool_tip_in_the_paper_scene():
    robot = load_robot(**PAPER_BASE, tool_length=0.1742)
    mj, md, model, data = _both(robot)
    _, _, sites = _mujoco(mj, md, Q0, np.zeros(7))
    _, _, _, frames = _pinocchio(model, data, Q0, np.zeros(7))
    for pos, rot in (sites["flange"], frames["flange"]):
        np.testing.assert_allclose(pos, [-0.0001, 0.3769, 0.2232], atol=1e-3)
        np.testing.assert_allclose(rot[:, 2], [0.0007, 0.7081, -0.7061], atol=1e-3)
    for pos, _ in (sites["tool_tip"], frames["tool_tip"]):
        assert np.linalg.norm(pos - [0.0, 0.5, 0.1]) < 5e-4
    np.testing.assert_allclose(sites["tool_tip"][1], sites["flange"][1], atol=1e-12)
    tip = sites["flange"][0] + 0.1742 * sites["flange"][1][:, 2]
    np.testing.assert_allclose(sites["tool_tip"][0], tip, atol=1e-12)


def test_flange_height_at_zero():
    robot = load_robot()
    mj, md, model, data = _both(robot)
    _, _, sites = _mujoco(mj, md, np.zeros(7), np.zeros(7))
    _, _, _, frames = _pinocchio(model, data, np.zeros(7), np.zeros(7))
    for pos, rot in (sites["flange"], frames["flange"]):
        np.testing.assert_allclose(pos, [0, 0, 1.266], atol=1e-12)
        np.testing.assert_allclose(rot, np.eye(3), atol=1e-12)


def test_pinocchio_frames_and_joints():
    robot = load_robot(**PAPER_BASE)
    model = robot.pin_model
    assert model.nq == model.nv == 7 and model.njoints == 8
    assert tuple(model.names[1:]) == robot.joint_names == tuple(f"A{i}" for i in range(1, 8))
    for joint in list(model.joints)[1:]:  # revolute, bounded: RZ, RY or RevoluteUnaligned
        assert joint.shortname().startswith("JointModelR") and joint.nq == joint.nv == 1
    np.testing.assert_array_equal(model.gravity.linear, [0, 0, -9.81])
    for name in SITES:
        frame = model.frames[model.getFrameId(name)]
        assert frame.type == pin.FrameType.OP_FRAME and frame.parentJoint == 7
    data = model.createData()
    pin.framesForwardKinematics(model, data, Q0)
    mj, md, _, _ = _both(robot)
    _mujoco(mj, md, Q0, np.zeros(7))
    for link in robot.link_names:
        placement = data.oMf[model.getFrameId(link)]
        np.testing.assert_allclose(placement.translation, md.body(link).xpos, atol=TOL)
        np.testing.assert_allclose(placement.rotation, md.body(link).xmat.reshape(3, 3), atol=TOL)
    np.testing.assert_allclose(model.lowerPositionLimit, robot.q_lower)
    np.testing.assert_allclose(model.upperPositionLimit, robot.q_upper)
    np.testing.assert_allclose(model.velocityLimit, robot.velocity_limits)
    np.testing.assert_allclose(model.effortLimit, robot.torque_limits)


# 4. The MJCF itself.


def test_mjcf_steps_without_warnings_and_matches_the_data_sheet():
    robot = load_robot(**PAPER_BASE)
    mj = mujoco.MjModel.from_xml_string(robot.mjcf_xml)
    md = mujoco.MjData(mj)
    mujoco.mj_resetDataKeyframe(mj, md, mj.key("home").id)
    np.testing.assert_allclose(md.qpos, Q0, atol=1e-15)
    np.testing.assert_allclose(robot.q_home, Q0, atol=1e-15)
    for _ in range(100):
        mujoco.mj_step(mj, md)
    assert [w.number for w in md.warning] == [0] * len(md.warning)
    assert np.all(np.isfinite(md.qpos))
    assert mujoco.mj_getTotalmass(mj) == pytest.approx(23.90, abs=0.01)
    # link_0 is fixed: the moving mass is 23.90 - 4.855658 kg.
    assert sum(mj.body(f"link_{i}").mass[0] for i in range(1, 8)) == pytest.approx(19.044341)
    deg = np.deg2rad
    np.testing.assert_allclose(robot.q_upper, deg([170, 120, 170, 120, 170, 120, 175]))
    np.testing.assert_allclose(robot.q_lower, -robot.q_upper)
    np.testing.assert_allclose(robot.velocity_limits, deg([98, 98, 100, 130, 140, 180, 180]))
    np.testing.assert_allclose(robot.torque_limits, [176, 176, 110, 110, 110, 40, 40])
    ctrl = np.array([mj.actuator(j).ctrlrange for j in robot.joint_names])
    np.testing.assert_array_equal(ctrl, np.c_[-robot.torque_limits, robot.torque_limits])
    assert np.all(mj.actuator_ctrllimited == 1) and np.all(mj.actuator_gear[:, 0] == 1)
    assert np.all(mj.jnt_limited == 1)
    for field in ("dof_damping", "dof_frictionloss", "dof_armature"):
        np.testing.assert_array_equal(getattr(mj, field), 0.0)
    np.testing.assert_allclose(mj.opt.gravity, [0, 0, -9.81])
    assert mj.opt.timestep == 0.001
    # Robot geoms collide with the scene only; the tool shaft never collides.
    for g in range(mj.ngeom):
        geom = mj.geom(g)
        assert geom.conaffinity[0] == 0
        if geom.name.endswith("_collision"):
            assert geom.contype[0] == 1 and geom.type[0] == mujoco.mjtGeom.mjGEOM_CAPSULE
    shaft = mj.geom("tool_shaft")
    assert shaft.contype[0] == 0 and shaft.size[0] == robot.tool_radius
    assert mj.body(shaft.bodyid[0]).name == "link_7"


def test_base_placement_in_mujoco():
    robot = load_robot(base_position=(0.1, -0.2, 0.3), base_rpy_deg=(10.0, 20.0, 30.0))
    mj = mujoco.MjModel.from_xml_string(robot.mjcf_xml)
    md = mujoco.MjData(mj)
    mujoco.mj_forward(mj, md)
    np.testing.assert_allclose(md.body("link_0").xpos, [0.1, -0.2, 0.3], atol=1e-15)
    roll, pitch, yaw = np.deg2rad([10.0, 20.0, 30.0])
    R = pin.utils.rotate("z", yaw) @ pin.utils.rotate("y", pitch) @ pin.utils.rotate("x", roll)
    np.testing.assert_allclose(robot.base_rotation, R, atol=1e-15)
    np.testing.assert_allclose(md.body("link_0").xmat.reshape(3, 3), R, atol=1e-15)
    assert _max_differences(robot, n_samples=10)["pos"] < TOL


def test_make_spec_is_fresh_and_editable():
    robot = load_robot()
    spec = robot.make_spec()
    spec.worldbody.add_body(name="patient").add_geom(size=[0.1, 0, 0], conaffinity=1)
    assert mujoco.mj_name2id(spec.compile(), mujoco.mjtObj.mjOBJ_BODY, "patient") >= 0
    assert mujoco.mj_name2id(robot.make_spec().compile(), mujoco.mjtObj.mjOBJ_BODY, "patient") < 0


# 5. The loader's API and its errors.


def test_api():
    assert available_robots() == ["iiwa7", "panda"]
    robot = load_robot("iiwa7", tool_length=0.2, tool_radius=0.003)
    assert robot.name == "iiwa7" and robot.nq == 7
    assert robot.link_names == tuple(f"link_{i}" for i in range(8))
    assert (robot.tool_length, robot.tool_radius) == (0.2, 0.003)
    np.testing.assert_array_equal(robot.armature, np.zeros(7))
    with pytest.raises(ValueError):
        robot.q_home[0] = 1.0  # read-only


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"name": "iiwa14"}, "available robots: iiwa7, panda"),
        ({"tool_length": 0.0}, "tool_length"),
        ({"tool_length": -0.1}, "tool_length"),
        ({"tool_radius": 0.0}, "tool_radius"),
        ({"armature": [0.1, 0.2]}, "armature"),
        ({"armature": [0.1] * 6 + [-0.1]}, "non-negative"),
        ({"armature": -1.0}, "armature"),
        ({"base_position": (0.0, 0.0)}, "base_position"),
        ({"base_rpy_deg": (0.0, 0.0, float("nan"))}, "base_rpy_deg"),
    ],
)
def test_bad_input_raises(kwargs, message):
    with pytest.raises(RobotError, match=message):
        load_robot(**kwargs)
    assert issubclass(RobotError, ValueError)
