"""Robot descriptions: one folder per robot (``robots/<name>/<name>.xml``) and a loader.

The MJCF in a robot's folder describes the robot alone with its base (``link_0``, the first
body under ``worldbody``) at the world origin. :func:`load_robot` places the base in the world,
mounts a straight tool shaft on the flange, optionally adds reflected rotor inertia (armature),
and returns the same robot twice: as MJCF text for MuJoCo (the plant) and as a Pinocchio model
(the controller's model). Units are SI throughout: m, rad, kg, N m, s.

Frames (both models): ``link_0`` ... ``link_7`` (body frames), ``flange`` (on link_7, parallel
to it) and ``tool_tip`` (``tool_length`` beyond the flange along flange +z, parallel to it).
"""

from __future__ import annotations

import os
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

__all__ = ["RobotDescription", "RobotError", "available_robots", "load_robot"]

_ROOT = Path(__file__).resolve().parent
_FLANGE_SITE = "flange"


class RobotError(ValueError):
    """A robot cannot be loaded as asked (unknown name, bad argument, malformed description)."""


@dataclass(frozen=True, eq=False)
class RobotDescription:
    """A robot in the world, with a tool, as MJCF text and as a Pinocchio model.

    Arrays are read-only. ``n`` is the number of joints (7 for the iiwa).
    """

    name: str  # folder name, e.g. "iiwa7"
    joint_names: tuple[str, ...]  # ("A1", ..., "A7"), in the order of q
    link_names: tuple[str, ...]  # ("link_0", ..., "link_7"), base first
    q_lower: np.ndarray  # (n,) rad
    q_upper: np.ndarray  # (n,) rad
    velocity_limits: np.ndarray  # (n,) rad/s, |qdot| <= limit
    torque_limits: np.ndarray  # (n,) N m, symmetric |tau| <= limit
    q_home: np.ndarray  # (n,) rad, the "home" keyframe
    base_position: np.ndarray  # (3,) m, base (link_0) origin in the world
    base_rotation: np.ndarray  # (3, 3), base orientation in the world (columns: base axes)
    tool_length: float  # m, flange to tool tip along flange z
    tool_radius: float  # m, radius of the shaft geom "tool_shaft"
    armature: np.ndarray  # (n,) kg m^2, reflected rotor inertia added to M's diagonal
    mjcf_xml: str  # complete MJCF of the robot in the world, for mujoco.MjModel.from_xml_string
    pin_model: pin.Model  # the same robot in Pinocchio (gravity, limits, armature, frames)

    @property
    def nq(self) -> int:
        """Number of joint coordinates (= number of velocities, all joints revolute)."""
        return len(self.joint_names)

    def make_spec(self) -> mujoco.MjSpec:
        """Return a fresh, editable ``MjSpec`` of :attr:`mjcf_xml` (to add a scene to it)."""
        return mujoco.MjSpec.from_string(self.mjcf_xml)


def available_robots() -> list[str]:
    """Names of the folders in ``robots/`` that hold a robot (``<name>/<name>.xml``), sorted."""
    return sorted(p.name for p in _ROOT.iterdir() if (p / f"{p.name}.xml").is_file())


def load_robot(
    name: str = "iiwa7",
    *,
    base_position: Sequence[float] = (0.0, 0.0, 0.0),
    base_rpy_deg: Sequence[float] = (0.0, 0.0, 0.0),
    tool_length: float = 0.1742,
    tool_radius: float = 0.004,
    armature: float | Sequence[float] = 0.0,
) -> RobotDescription:
    """Load robot ``name`` with its base at a pose in the world and a tool on its flange.

    Args:
        name: a folder of ``robots/`` (see :func:`available_robots`).
        base_position: (3,) m, origin of ``link_0`` in the world.
        base_rpy_deg: (3,) deg, roll, pitch, yaw of the base: R = Rz(yaw) Ry(pitch) Rx(roll).
            The paper's placement is ``base_position=(0, 0, -0.34), base_rpy_deg=(0, 0, 180)``.
        tool_length: m, > 0, flange to tool tip along flange +z (massless shaft).
        tool_radius: m, > 0, shaft radius (the shaft never collides in MuJoCo).
        armature: kg m^2, >= 0, scalar or one per joint; added to both models' M diagonal.

    Raises:
        RobotError: unknown robot, or an argument of the wrong shape or sign.
    """
    position, rotation = _check_placement(name, base_position, base_rpy_deg)
    _check_tool(tool_length, tool_radius)

    root = ET.parse(_ROOT / name / f"{name}.xml").getroot()
    joints = [j for j in root.iter("joint") if j.get("name")]
    joint_names = tuple(j.get("name", "") for j in joints)
    arm = _armature(armature, len(joints))
    xml = _edit_mjcf(root, joints, arm, position, rotation, tool_length, tool_radius)
    mj = _read_mujoco(name, xml, joint_names)
    model = _build_pinocchio(name, xml, pin.SE3(rotation, position), mj, arm, joint_names)

    return RobotDescription(
        name=name,
        joint_names=joint_names,
        link_names=mj.link_names,
        q_lower=_ro(mj.q_lower),
        q_upper=_ro(mj.q_upper),
        velocity_limits=_ro(mj.velocity),
        torque_limits=_ro(mj.torque),
        q_home=_ro(mj.q_home),
        base_position=_ro(position),
        base_rotation=_ro(rotation),
        tool_length=float(tool_length),
        tool_radius=float(tool_radius),
        armature=_ro(arm),
        mjcf_xml=xml,
        pin_model=model,
    )


def _check_placement(
    name: str, base_position: Sequence[float], base_rpy_deg: Sequence[float]
) -> tuple[np.ndarray, np.ndarray]:
    """Check the robot's name and base pose; return the base position and rotation."""
    robots = available_robots()
    if name not in robots:
        raise RobotError(f"unknown robot {name!r}; available robots: {', '.join(robots)}")
    position = _vector("base_position", base_position, 3)
    rpy = np.deg2rad(_vector("base_rpy_deg", base_rpy_deg, 3))
    return position, pin.rpy.rpyToMatrix(*rpy)


def _check_tool(tool_length: float, tool_radius: float) -> None:
    """RobotError unless the tool's length and radius are positive finite numbers."""
    for key, value in (("tool_length", tool_length), ("tool_radius", tool_radius)):
        number = isinstance(value, (int, float, np.number)) and not isinstance(value, bool)
        if not (number and np.isfinite(value) and value > 0):
            raise RobotError(f"{key} must be a positive number of metres, got {value!r}")


def _armature(armature: float | Sequence[float], n: int) -> np.ndarray:
    """``armature`` as n non-negative finite numbers (a scalar is repeated), else RobotError."""
    try:
        arm = np.array(armature, dtype=float)
    except (TypeError, ValueError):
        arm = np.full(n, np.nan)
    arm = np.full(n, float(arm)) if arm.ndim == 0 else arm
    if arm.shape != (n,) or not np.all(np.isfinite(arm)) or np.any(arm < 0):
        raise RobotError(
            f"armature must be a non-negative scalar or a sequence of {n} non-negative "
            f"numbers (kg m^2), got {armature!r}"
        )
    return arm


def _edit_mjcf(
    root: ET.Element,
    joints: Sequence[ET.Element],
    arm: np.ndarray,
    position: np.ndarray,
    rotation: np.ndarray,
    tool_length: float,
    tool_radius: float,
) -> str:
    """Edit the robot's MJCF (in place): base pose, armature, tool shaft and tip site on the
    flange's body; return it as text."""
    base = _find(root, "worldbody/body", "base body (first body under worldbody)")
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rotation.ravel())
    base.set("pos", _fmt(position))
    base.set("quat", _fmt(quat))
    for joint, a in zip(joints, arm, strict=True):
        joint.set("armature", repr(float(a)))
    flange = _find(root, f".//site[@name='{_FLANGE_SITE}']/..", f"site named {_FLANGE_SITE!r}")
    site = _find(flange, f"site[@name='{_FLANGE_SITE}']", f"site named {_FLANGE_SITE!r}")
    flange_pos = np.array([float(x) for x in site.get("pos", "0 0 0").split()])  # no quat
    tip = flange_pos + np.array([0.0, 0.0, tool_length])
    shaft = {"name": "tool_shaft", "type": "capsule", "fromto": _fmt([*flange_pos, *tip])}
    shaft |= {"size": repr(float(tool_radius)), "contype": "0", "conaffinity": "0", "group": "1"}
    ET.SubElement(flange, "geom", shaft)  # massless: every link has an explicit <inertial>
    ET.SubElement(flange, "site", name="tool_tip", pos=_fmt(tip))
    return ET.tostring(root, encoding="unicode")


def _find(element: ET.Element, path: str, what: str) -> ET.Element:
    """The first element at ``path`` below ``element``, or RobotError naming ``what``."""
    found = element.find(path)
    if found is None:
        raise RobotError(f"the robot's MJCF has no {what}")
    return found


@dataclass(frozen=True, eq=False)
class _MujocoRobot:
    """What the loader reads from the compiled MuJoCo model (arrays in the order of q)."""

    q_lower: np.ndarray  # (n,) rad
    q_upper: np.ndarray  # (n,) rad
    velocity: np.ndarray  # (n,) rad/s, the numeric "velocity_limits"
    torque: np.ndarray  # (n,) N m, upper end of the symmetric actuator ctrlranges
    q_home: np.ndarray  # (n,) rad, the "home" keyframe
    link_names: tuple[str, ...]  # bodies but the world, base first
    gravity: np.ndarray  # (3,) m/s^2


def _read_mujoco(name: str, xml: str, joint_names: Sequence[str]) -> _MujocoRobot:
    """Compile ``xml`` with MuJoCo and read the joint limits, home pose and links from it."""
    n = len(joint_names)
    mj = mujoco.MjModel.from_xml_string(xml)
    ids = {t: [_id(mj, t, j) for j in joint_names] for t in ("joint", "actuator")}
    vel = _id(mj, "numeric", "velocity_limits")
    key = _id(mj, "key", "home")
    if mj.nq != n or any(mj.jnt_type[i] != mujoco.mjtJoint.mjJNT_HINGE for i in ids["joint"]):
        raise RobotError(f"{name}: the loader expects a fixed base and {n} hinge joints")
    q_lower, q_upper = mj.jnt_range[ids["joint"]].T.copy()
    ctrl = mj.actuator_ctrlrange[ids["actuator"]]
    velocity = mj.numeric(vel).data.copy()
    if np.any(ctrl[:, 0] != -ctrl[:, 1]) or velocity.shape != (n,):
        raise RobotError(f"{name}: needs symmetric ctrlranges and {n} velocity_limits")
    return _MujocoRobot(
        q_lower=q_lower,
        q_upper=q_upper,
        velocity=velocity,
        torque=ctrl[:, 1].copy(),
        q_home=mj.key_qpos[key].copy(),
        link_names=tuple(mj.body(i).name for i in range(1, mj.nbody)),
        gravity=mj.opt.gravity.copy(),
    )


def _build_pinocchio(
    name: str,
    xml: str,
    base: pin.SE3,
    mj: _MujocoRobot,
    arm: np.ndarray,
    joint_names: tuple[str, ...],
) -> pin.Model:
    """The Pinocchio model of ``xml`` with MuJoCo's limits, gravity and ``arm``, checked
    against the MJCF (same joints, every link, flange and tool-tip frame)."""
    model = _pinocchio_model(xml, base, mj.link_names[0])
    model.lowerPositionLimit, model.upperPositionLimit = mj.q_lower, mj.q_upper
    model.velocityLimit, model.effortLimit = mj.velocity, mj.torque.copy()
    model.armature = arm.copy()
    model.gravity = pin.Motion(np.array([*mj.gravity, 0.0, 0.0, 0.0]))
    names = tuple(model.names[1:])
    n = len(joint_names)
    if names != joint_names or model.nq != n or model.nv != n:
        raise RobotError(f"{name}: Pinocchio joints {names} differ from the MJCF's")
    for frame in (*mj.link_names, _FLANGE_SITE, "tool_tip"):
        if not model.existFrame(frame):
            raise RobotError(f"{name}: Pinocchio model has no frame {frame!r}")
    return model


def _pinocchio_model(xml: str, base: pin.SE3, base_body: str) -> pin.Model:
    """Pinocchio model of ``xml``, with the base at ``base`` (world from base body).

    ``pin.buildModelFromMJCF`` ignores the pose of the first body under ``worldbody``; the
    correction (wanted base pose times the inverse of the parsed one) is applied to the first
    joint's placement and to every frame and inertia attached to the universe. If a future
    parser keeps the pose, the correction is the identity.
    """
    fd, path = tempfile.mkstemp(suffix=".xml")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(xml)
        model = pin.buildModelFromMJCF(path)
    finally:
        os.unlink(path)
    fix = base * model.frames[model.getFrameId(base_body)].placement.inverse()
    for j in range(1, model.njoints):
        if model.parents[j] == 0:
            model.jointPlacements[j] = fix * model.jointPlacements[j]
    for i, frame in enumerate(model.frames):
        if i > 0 and frame.parentJoint == 0:  # frame 0 is the universe itself
            frame.placement = fix * frame.placement
            model.frames[i] = frame
    model.inertias[0] = fix.act(model.inertias[0])
    return model


def _id(mj: mujoco.MjModel, kind: str, name: str) -> int:
    """Index of the MuJoCo object ``name`` of type ``kind`` ("joint", "key", ...), or RobotError."""
    index = mujoco.mj_name2id(mj, getattr(mujoco.mjtObj, f"mjOBJ_{kind.upper()}"), name)
    if index < 0:
        raise RobotError(f"the robot's MJCF has no {kind} named {name!r}")
    return index


def _vector(key: str, value: object, size: int) -> np.ndarray:
    """``value`` as a finite float array of shape (size,), else a RobotError naming ``key``."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        array = None
    if array is None or array.shape != (size,) or not np.all(np.isfinite(array)):
        raise RobotError(f"{key} must be {size} finite numbers, got {value!r}")
    return array


def _fmt(values: Sequence[float] | np.ndarray) -> str:
    """Space-separated full-precision numbers for an MJCF attribute."""
    return " ".join(repr(float(v)) for v in values)


def _ro(array: np.ndarray) -> np.ndarray:
    """A read-only float copy of ``array``."""
    out = np.array(array, dtype=float)
    out.flags.writeable = False
    return out
