"""Robot descriptions and their loader: an MJCF arm, plus what the model cannot say in a
metadata file beside it (``robot.yaml``, see ``robots.metadata``).

A robot is a folder of ``robots/`` given by name (``iiwa7``, ``panda``), or a path: an MJCF
file (with the ``robot.yaml`` beside it, if any), a folder holding one, or a ``robot.yaml``
that names its model. :func:`load_robot` reads the model (includes and asset files resolved
against its own directory), finds the arm in it (``robots.contract``: its joints, torque
limits, velocity limits, flange, home posture, collision geometry), locks every other joint,
gives each arm joint a torque actuator where it has none, places the base in the world, mounts
a straight tool shaft on the flange, optionally sets the reflected rotor inertia (armature)
and fixes a payload to the flange (``Payload``: the tool's mass), and returns the same robot
twice: as MJCF text for MuJoCo (the plant) and as a Pinocchio model (the controller's model),
checked to agree. Units are SI throughout: m, rad, kg, N m, s.

Frames (both models): the links (body frames), ``flange`` (where the tool mounts, its +z along
the tool) and ``tool_tip`` (``tool_length`` beyond the flange along flange +z, parallel to it).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from . import mjcf
from .assemble import PAYLOAD, PAYLOAD_RADIUS, Assembled, Payload, assemble, mount_payload
from .contract import Arm, read_arm
from .errors import RobotError
from .metadata import METADATA_FILE, RobotMetadata, read_metadata

__all__ = [
    "PAYLOAD",
    "PAYLOAD_RADIUS",
    "Payload",
    "RobotDescription",
    "RobotError",
    "RobotSource",
    "available_robots",
    "find_robot",
    "is_robot_name",
    "load_robot",
    "mount_payload",
]

_ROOT = Path(__file__).resolve().parent


@dataclass(frozen=True, eq=False)
class RobotDescription:
    """A robot in the world, with a tool, as MJCF text and as a Pinocchio model.

    Arrays are read-only and in the order of q. ``n`` is the number of arm joints (7 for the
    iiwa and the Panda).
    """

    name: str  # e.g. "iiwa7"
    source: Path  # the MJCF file it was read from
    joint_names: tuple[str, ...]  # the arm's joints, base first: the order of q
    actuator_names: tuple[str, ...]  # each arm joint's torque actuator in mjcf_xml
    link_names: tuple[str, ...]  # every body but the world, base first
    collision_geoms: Mapping[str, str]  # link -> the geom a collision event presses on
    collision_links: tuple[str, ...]  # moving links with one, the flange's body excluded
    flange_body: str  # the link that carries the flange (and the tool)
    q_lower: np.ndarray  # (n,) rad
    q_upper: np.ndarray  # (n,) rad
    velocity_limits: np.ndarray  # (n,) rad/s, |qdot| <= limit
    torque_limits: np.ndarray  # (n,) N m, symmetric |tau| <= limit
    q_home: np.ndarray  # (n,) rad, the home posture
    joint_damping: np.ndarray  # (n,) N m s/rad, the model's own viscous joint friction
    joint_frictionloss: np.ndarray  # (n,) N m, the model's own dry (Coulomb) joint friction
    base_position: np.ndarray  # (3,) m, base origin in the world
    base_rotation: np.ndarray  # (3, 3), base orientation in the world (columns: base axes)
    tool_length: float  # m, flange to tool tip along flange z
    tool_radius: float  # m, radius of the shaft geom "tool_shaft"
    armature: np.ndarray  # (n,) kg m^2, reflected rotor inertia on M's diagonal
    payload: Payload | None  # the mass fixed to the flange, in both models (None: none)
    mjcf_xml: str  # complete MJCF of the robot in the world, for mujoco.MjModel.from_xml_string
    pin_model: pin.Model  # the same robot in Pinocchio (gravity, limits, armature, frames)

    @property
    def nq(self) -> int:
        """Number of joint coordinates (= number of velocities, all joints revolute)."""
        return len(self.joint_names)

    def make_spec(self) -> mujoco.MjSpec:
        """Return a fresh, editable ``MjSpec`` of :attr:`mjcf_xml` (to add a scene to it)."""
        return mujoco.MjSpec.from_string(self.mjcf_xml)


@dataclass(frozen=True)
class RobotSource:
    """Where a robot's files are: its name, its MJCF and its metadata."""

    name: str
    mjcf: Path
    metadata: RobotMetadata


def is_robot_name(model: str | os.PathLike) -> bool:
    """Whether ``model`` names a folder of ``robots/`` rather than a path (no directory part,
    no file suffix)."""
    text = os.fspath(model)
    return (
        bool(text) and Path(text).name == text and not Path(text).suffix and text not in (".", "..")
    )


def available_robots() -> list[str]:
    """Names of the folders in ``robots/`` that hold a robot (``<name>/<name>.xml`` or a
    ``robot.yaml``), sorted."""
    return sorted(
        p.name
        for p in _ROOT.iterdir()
        if p.is_dir() and ((p / f"{p.name}.xml").is_file() or (p / METADATA_FILE).is_file())
    )


def find_robot(model: str | os.PathLike) -> RobotSource:
    """The files of ``model``: a folder name of ``robots/``, or a path (an MJCF file, a folder
    holding ``<folder>.xml`` or a ``robot.yaml``, or a ``robot.yaml``); relative paths are
    relative to the current directory. RobotError if there is no such robot."""
    if is_robot_name(model):
        name = os.fspath(model)
        if name not in available_robots():
            raise RobotError(
                f"unknown robot {name!r}; available robots: {', '.join(available_robots())} "
                "(or give the path of an MJCF file)"
            )
        return _from_folder(_ROOT / name)
    path = Path(model).expanduser()
    if path.is_dir():
        return _from_folder(path)
    if path.suffix in (".yaml", ".yml"):
        meta = read_metadata(path)
        if meta.model is None:
            raise RobotError(f"{path}: model: required key is missing (the robot's MJCF file)")
        return RobotSource(meta.name or path.parent.name, path.parent / meta.model, meta)
    if not path.is_file():
        raise RobotError(f"{path}: no such robot model file")
    beside = path.parent / METADATA_FILE
    meta = read_metadata(beside if beside.is_file() else None)
    if meta.model is not None and (path.parent / meta.model).resolve() != path.resolve():
        raise RobotError(
            f"{path}: the {METADATA_FILE} beside it describes {meta.model}: give that file, or "
            "the folder"
        )
    return RobotSource(meta.name or path.stem, path, meta)


def _from_folder(folder: Path) -> RobotSource:
    beside = folder / METADATA_FILE
    meta = read_metadata(beside if beside.is_file() else None)
    mjcf_path = folder / (meta.model or f"{folder.name}.xml")
    if not mjcf_path.is_file():
        raise RobotError(
            f"{folder}: no robot model: expected {mjcf_path.name} (or name the MJCF as model: "
            f"in {METADATA_FILE})"
        )
    return RobotSource(meta.name or folder.name, mjcf_path, meta)


def load_robot(
    name: str | os.PathLike = "iiwa7",
    *,
    base_position: Sequence[float] = (0.0, 0.0, 0.0),
    base_rpy_deg: Sequence[float] = (0.0, 0.0, 0.0),
    tool_length: float = 0.1742,
    tool_radius: float = 0.004,
    armature: float | Sequence[float] | None = None,
    payload: Payload | None = None,
) -> RobotDescription:
    """Load robot ``name`` with its base at a pose in the world and a tool on its flange.

    Args:
        name: a folder of ``robots/`` (see :func:`available_robots`) or a path (see
            :func:`find_robot`).
        base_position: (3,) m, origin of the base body in the world (it replaces the pose the
            file gives the base).
        base_rpy_deg: (3,) deg, roll, pitch, yaw of the base: R = Rz(yaw) Ry(pitch) Rx(roll).
            The paper's placement is ``base_position=(0, 0, -0.34), base_rpy_deg=(0, 0, 180)``.
        tool_length: m, > 0, flange to tool tip along flange +z (massless shaft).
        tool_radius: m, > 0, shaft radius (the shaft never collides in MuJoCo).
        armature: kg m^2, >= 0, scalar or one per joint: the reflected rotor inertia of both
            models (it replaces the model's); None keeps the model's own.
        payload: a mass fixed to the flange in both models (the tool's; ``Payload``: mass
            [kg] >= 0, its centre [m] in the flange frame, the radius [m] >= 0 of the sphere
            whose inertia it has); None: none (the tool shaft itself is massless).

    Raises:
        RobotError: unknown robot, a model that lacks a piece of the contract (the message names
            the file and the piece), or an argument of the wrong shape or sign (``argument``
            names it).
    """
    position = _vector("base_position", base_position, 3)
    rotation = pin.rpy.rpyToMatrix(*np.deg2rad(_vector("base_rpy_deg", base_rpy_deg, 3)))
    _check_tool(tool_length, tool_radius)
    if payload is not None:
        payload = _payload(payload)
    source, root, raw, arm = _read(name)
    rotor = None if armature is None else _armature(armature, len(arm.joints))
    built = assemble(
        root,
        raw,
        arm,
        source.mjcf,
        position,
        rotation,
        float(tool_length),
        float(tool_radius),
        rotor,
        payload,
    )
    return _description(
        source, arm, built, position, rotation, tool_length, tool_radius, rotor, payload
    )


def _read(name: str | os.PathLike) -> tuple[RobotSource, ET.Element, mujoco.MjModel, Arm]:
    """Robot ``name``'s source, its MJCF tree (includes expanded), the tree compiled as it is,
    and the arm ``read_arm`` finds in it."""
    source = find_robot(name)
    root = mjcf.read_tree(source.mjcf)
    if mjcf.frames(root):
        raise RobotError(
            f"{source.mjcf}: uses <frame> elements, which Pinocchio's MJCF parser does not read: "
            "give their children's poses in their bodies instead"
        )
    raw = mjcf.compile_text(mjcf.to_text(root), source.mjcf)
    return source, root, raw, read_arm(raw, source.metadata, source.mjcf)


def _description(
    source: RobotSource,
    arm: Arm,
    built: Assembled,
    position: np.ndarray,
    rotation: np.ndarray,
    tool_length: float,
    tool_radius: float,
    rotor: np.ndarray | None,
    payload: Payload | None,
) -> RobotDescription:
    """The loaded robot: what ``read_arm`` found in the model and ``assemble`` built from it,
    its arrays read-only."""
    return RobotDescription(
        name=source.name,
        source=source.mjcf,
        joint_names=arm.joint_names,
        actuator_names=built.actuator_names,
        link_names=built.link_names,
        collision_geoms=dict(arm.collision_geoms),
        collision_links=arm.collision_links,
        flange_body=built.flange_body,
        q_lower=_ro(arm.q_lower),
        q_upper=_ro(arm.q_upper),
        velocity_limits=_ro(arm.velocity),
        torque_limits=_ro(arm.torque),
        q_home=_ro(arm.q_home),
        joint_damping=_ro(arm.damping),
        joint_frictionloss=_ro(arm.frictionloss),
        base_position=_ro(position),
        base_rotation=_ro(rotation),
        tool_length=float(tool_length),
        tool_radius=float(tool_radius),
        armature=_ro(arm.armature if rotor is None else rotor),
        payload=payload,
        mjcf_xml=built.xml,
        pin_model=built.pin_model,
    )


def _check_tool(tool_length: float, tool_radius: float) -> None:
    """RobotError unless the tool's length and radius are positive finite numbers."""
    for key, value in (("tool_length", tool_length), ("tool_radius", tool_radius)):
        number = isinstance(value, (int, float, np.number)) and not isinstance(value, bool)
        if not (number and np.isfinite(value) and value > 0):
            raise RobotError(f"{key} must be a positive number of metres, got {value!r}", key)


def _payload(payload: Payload) -> Payload:
    """``payload`` with float fields, or RobotError (argument "payload") unless its mass is a
    finite number >= 0 [kg], its centre 3 finite numbers [m] and its radius finite and >= 0."""
    try:
        com = np.asarray(payload.com, dtype=float)
    except (TypeError, ValueError):
        com = np.full(0, np.nan)
    if com.shape != (3,) or not np.all(np.isfinite(com)):
        message = f"the payload's centre must be 3 finite numbers [m], got {payload.com!r}"
        raise RobotError(message, "payload")
    for what, value in (("mass", payload.mass), ("radius", payload.radius)):
        number = isinstance(value, (int, float, np.number)) and not isinstance(value, bool)
        if not (number and np.isfinite(value) and value >= 0):
            raise RobotError(
                f"the payload's {what} must be a finite number >= 0, got {value!r}", "payload"
            )
    return Payload(float(payload.mass), (float(com[0]), float(com[1]), float(com[2])),
                   float(payload.radius))  # fmt: skip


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
            f"numbers (kg m^2), got {armature!r}",
            "armature",
        )
    return arm


def _vector(key: str, value: object, size: int) -> np.ndarray:
    """``value`` as a finite float array of shape (size,), else a RobotError naming ``key``."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        array = None
    if array is None or array.shape != (size,) or not np.all(np.isfinite(array)):
        raise RobotError(f"{key} must be {size} finite numbers, got {value!r}", key)
    return array


def _ro(array: np.ndarray) -> np.ndarray:
    """A read-only float copy of ``array``."""
    out = np.array(array, dtype=float)
    out.flags.writeable = False
    return out
