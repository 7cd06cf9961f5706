"""The Panda description against its public sources: Franka's modified DH table and limits, and
the inertial parameters of Gaz et al. (IEEE RA-L 2019), independently of the MJCF.

(Pinocchio against MuJoCo at 100 random configurations: ``tests/test_robot.py``, both robots.)
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from hqp.robots import load_robot

# Franka's modified (Craig) DH parameters: a_{i-1} [m], d_i [m], alpha_{i-1} [rad]; the flange
# last (d = 0.107 along link 7's z).
DH = [
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -np.pi / 2),
    (0.0, 0.316, np.pi / 2),
    (0.0825, 0.0, np.pi / 2),
    (-0.0825, 0.384, -np.pi / 2),
    (0.0, 0.0, np.pi / 2),
    (0.088, 0.0, np.pi / 2),
]
FLANGE_D = 0.107

# Gaz et al. 2019, links 1-7: mass [kg], COM in the link frame [m], inertia about the COM in the
# link frame (Ixx, Iyy, Izz, Ixy, Ixz, Iyz) [kg m²].
GAZ = {
    "link1": (4.970684, (3.875e-3, 2.081e-3, -4.762e-2),
              (7.0337e-1, 7.0661e-1, 9.117e-3, -1.39e-4, 6.772e-3, 1.9169e-2)),
    "link2": (0.646926, (-3.141e-3, -2.872e-2, 3.495e-3),
              (7.962e-3, 2.811e-2, 2.5995e-2, -3.925e-3, 1.0254e-2, 7.04e-4)),
    "link3": (3.228604, (2.7518e-2, 3.9252e-2, -6.6502e-2),
              (3.7242e-2, 3.6155e-2, 1.083e-2, -4.761e-3, -1.1396e-2, -1.2805e-2)),
    "link4": (3.587895, (-5.317e-2, 1.04419e-1, 2.7454e-2),
              (2.5853e-2, 1.9552e-2, 2.8323e-2, 7.796e-3, -1.332e-3, 8.641e-3)),
    "link5": (1.225946, (-1.1953e-2, 4.1065e-2, -3.8437e-2),
              (3.5549e-2, 2.9474e-2, 8.627e-3, -2.117e-3, -4.037e-3, 2.29e-4)),
    "link6": (1.666555, (6.0149e-2, -1.4117e-2, -1.0517e-2),
              (1.964e-3, 4.354e-3, 5.433e-3, 1.09e-4, -1.158e-3, 3.41e-4)),
    "link7": (7.35522e-1, (1.0517e-2, -4.252e-3, 6.1597e-2),
              (1.2516e-2, 1.0027e-2, 4.815e-3, -4.28e-4, -1.196e-3, -7.41e-4)),
}  # fmt: skip


def dh_flange(q: np.ndarray) -> np.ndarray:
    """The flange's pose (4 × 4) in the base frame from the DH table:
    T_i = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(q_i) Tz(d_i)."""

    def rx(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])

    def rz(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])

    def translate(x, z):
        T = np.eye(4)
        T[0, 3], T[2, 3] = x, z
        return T

    T = np.eye(4)
    for (a, d, alpha), qi in zip(DH, q, strict=True):
        T = T @ rx(alpha) @ translate(a, 0.0) @ rz(qi) @ translate(0.0, d)
    return T @ translate(0.0, FLANGE_D)


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def test_the_flange_follows_frankas_dh_table(panda):
    model, data = panda.pin_model, panda.pin_model.createData()
    rng = np.random.default_rng(7)
    for q in [np.zeros(7), panda.q_home, *rng.uniform(panda.q_lower, panda.q_upper, (20, 7))]:
        pin.framesForwardKinematics(model, data, q)
        flange = data.oMf[model.getFrameId("flange")]
        T = dh_flange(q)
        np.testing.assert_allclose(flange.translation, T[:3, 3], atol=1e-12)
        np.testing.assert_allclose(flange.rotation, T[:3, :3], atol=1e-12)
    pin.framesForwardKinematics(model, data, np.zeros(7))  # the stretched-up posture
    np.testing.assert_allclose(
        data.oMf[model.getFrameId("flange")].translation, [0.088, 0, 0.926], atol=1e-15
    )


def test_inertials_are_the_identified_set(panda):
    mj = mujoco.MjModel.from_xml_string(panda.mjcf_xml)
    for body, (mass, com, (ixx, iyy, izz, ixy, ixz, iyz)) in GAZ.items():
        b = mj.body(body)
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, b.iquat)
        R = R.reshape(3, 3)
        expected = [[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]
        np.testing.assert_allclose(R @ np.diag(b.inertia) @ R.T, expected, atol=1e-12)
        np.testing.assert_allclose(b.ipos, com, atol=1e-12)
        assert b.mass[0] == pytest.approx(mass, abs=1e-12)
    assert mj.body("link0").mass[0] == 0.0  # fixed: it enters neither M nor g
    assert mujoco.mj_getTotalmass(mj) == pytest.approx(16.062132)


def test_limits_are_frankas_and_the_model_steps_without_warnings(panda):
    np.testing.assert_allclose(
        panda.q_upper, [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
    )
    np.testing.assert_allclose(
        panda.q_lower, [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
    )
    np.testing.assert_allclose(panda.velocity_limits, [2.175] * 4 + [2.61] * 3)
    np.testing.assert_allclose(panda.torque_limits, [87.0] * 4 + [12.0] * 3)
    np.testing.assert_allclose(panda.pin_model.effortLimit, panda.torque_limits)
    np.testing.assert_allclose(panda.q_home, np.deg2rad([0, -45, 0, -135, 0, 90, 45]))
    assert panda.actuator_names == tuple(f"actuator{i}" for i in range(1, 8))
    assert panda.collision_links == tuple(f"link{i}" for i in range(1, 7))
    mj = mujoco.MjModel.from_xml_string(panda.mjcf_xml)
    md = mujoco.MjData(mj)
    mujoco.mj_resetDataKeyframe(mj, md, mj.key("home").id)
    for _ in range(100):
        mujoco.mj_step(mj, md)
    assert [w.number for w in md.warning] == [0] * len(md.warning)
    for field in ("dof_damping", "dof_frictionloss", "dof_armature"):
        np.testing.assert_array_equal(getattr(mj, field), 0.0)
    for g in range(mj.ngeom):
        geom = mj.geom(g)
        assert geom.conaffinity[0] == 0  # the arm collides with the scene only
