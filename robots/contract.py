"""What the loader needs of a robot, read from its compiled MJCF and its metadata (``robot.yaml``).

The contract (docs/howto/add-a-robot.md): a fixed base (the first body under
``worldbody``); the arm's hinge joints, each with a range; a torque limit per joint; velocity
limits; the flange where the tool mounts; the home posture; and, for collision events, one
capsule, cylinder or sphere per link. Each item is read from the model where MJCF can say it and
from the metadata where it cannot (or where the metadata overrides it); whatever is missing is
a ``RobotError`` naming the file and the item.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from .errors import RobotError
from .metadata import METADATA_FILE, RobotMetadata
from .mjcf import element_id, element_name
from .torque_limits import read_torque_limits

#: the site the loader's models carry where the tool mounts (and the default name to look for)
FLANGE_SITE = "flange"
#: geom types a collision event can be placed on (radius and half-length in geom_size[:2])
EVENT_GEOMS = {
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
}
_HINGE = int(mujoco.mjtJoint.mjJNT_HINGE)
_FREE = int(mujoco.mjtJoint.mjJNT_FREE)
_JOINT_TYPES = {0: "free", 1: "ball", 2: "slide", 3: "hinge"}


@dataclass(frozen=True, eq=False)
class Arm:
    """The arm of a compiled model (ids are the unedited model's), arrays in the order of q."""

    joints: tuple[int, ...]  # joint ids, base first
    joint_names: tuple[str, ...]
    locked: tuple[int, ...]  # the other joints: locked at the pose the file gives their bodies
    flange_body: int
    flange_site: int | None  # a site named "flange" already there, else None (one is added)
    flange_position: np.ndarray  # (3,) [m] in the flange body's frame
    flange_quat: np.ndarray  # (4,) in the flange body's frame
    q_lower: np.ndarray  # (n,) [rad]
    q_upper: np.ndarray  # (n,) [rad]
    velocity: np.ndarray  # (n,) [rad/s]
    torque: np.ndarray  # (n,) [N m]
    kept_actuators: dict[int, int]  # arm joint index -> actuator id kept as the joint's motor
    q_home: np.ndarray  # (n,) [rad]
    damping: np.ndarray  # (n,) [N m s/rad] the model's viscous joint friction
    frictionloss: np.ndarray  # (n,) [N m] the model's dry (Coulomb) joint friction
    armature: np.ndarray  # (n,) [kg m²] the model's reflected rotor inertia
    collision_geoms: dict[str, str]  # link -> the geom a collision event presses on
    collision_links: tuple[str, ...]  # the moving links below the flange's body that have one


def read_arm(mj: mujoco.MjModel, meta: RobotMetadata, path: Path) -> Arm:
    """The arm of ``mj`` (compiled from ``path``) and its metadata; RobotError if it lacks any
    piece of the contract."""
    fail = _Failure(path, meta)
    for j in range(mj.njnt):
        if mj.jnt_type[j] == _FREE:
            fail(
                f"joint {element_name(mj, 'joint', j)!r} is a free joint: the loader expects a "
                "fixed-base arm (give the arm's own MJCF, not a scene with floating bodies)"
            )
    flange_body, flange_site, position, quat = _flange(mj, meta, fail)
    chain = _chain(mj, flange_body)
    if chain[0] != 1:
        fail(
            f"the arm's base {element_name(mj, 'body', chain[0])!r} must be the first body under "
            "<worldbody>"
        )
    joints = _arm_joints(mj, meta, chain, fail)
    n = len(joints)
    names = tuple(element_name(mj, "joint", j) for j in joints)
    for j, name in zip(joints, names, strict=True):
        lo, hi = mj.jnt_range[j]
        if not mj.jnt_limited[j] or not lo < hi:
            fail(
                f'joint {name!r} has no range: give it range="lower upper" (and limited="true" '
                "without autolimits)"
            )
    torque, kept = read_torque_limits(mj, joints, names, meta, fail)
    first = int(mj.jnt_bodyid[joints[0]])
    moving = chain[chain.index(first) : chain.index(flange_body)]
    geoms = _collision_geoms(mj, meta, fail)
    return Arm(
        joints=joints,
        joint_names=names,
        locked=tuple(j for j in range(mj.njnt) if j not in joints),
        flange_body=flange_body,
        flange_site=flange_site,
        flange_position=position,
        flange_quat=quat,
        q_lower=mj.jnt_range[list(joints), 0].copy(),
        q_upper=mj.jnt_range[list(joints), 1].copy(),
        velocity=_velocity_limits(mj, n, meta, fail),
        torque=torque,
        kept_actuators=kept,
        q_home=_home(mj, joints, names, meta, fail),
        damping=mj.dof_damping[mj.jnt_dofadr[list(joints)]].copy(),
        frictionloss=mj.dof_frictionloss[mj.jnt_dofadr[list(joints)]].copy(),
        armature=mj.dof_armature[mj.jnt_dofadr[list(joints)]].copy(),
        collision_geoms=geoms,
        collision_links=tuple(
            element_name(mj, "body", b) for b in moving if element_name(mj, "body", b) in geoms
        ),
    )


class _Failure:
    """Raise a RobotError naming the model file (and the metadata file, where there is one)."""

    def __init__(self, path: Path, meta: RobotMetadata) -> None:
        self.path, self.meta = path, meta

    def __call__(self, message: str) -> None:
        raise RobotError(f"{self.path}: {message}")

    @property
    def metadata(self) -> str:
        """How to name the metadata file in a message."""
        return str(self.meta.path) if self.meta.path else f"{METADATA_FILE} beside the model"


def _flange(mj, meta, fail) -> tuple[int, int | None, np.ndarray, np.ndarray]:
    """The flange's body, the site named "flange" if it is the flange, and its pose in the body."""
    declared = meta.flange
    default = element_id(mj, "site", FLANGE_SITE)
    if declared is None:
        if default < 0:
            fail(
                f"no flange: add a site named {FLANGE_SITE!r} where the tool mounts (its +z along "
                f"the tool), or declare flange: {{site: NAME}} or {{body: NAME, position: [x, y, "
                f"z]}} in {fail.metadata}"
            )
        return _site_pose(mj, default)
    if declared.site is not None:
        site = element_id(mj, "site", declared.site)
        if site < 0:
            fail(f"flange.site: the model has no site named {declared.site!r} ({fail.metadata})")
        if default >= 0 and default != site:
            fail(
                f"flange.site is {declared.site!r}, but a site named {FLANGE_SITE!r} exists too: "
                "the loader names the flange so (rename one)"
            )
        body, _, position, quat = _site_pose(mj, site)
        return body, (site if site == default else None), position, quat
    body = element_id(mj, "body", declared.body or "")
    if body < 0:
        fail(f"flange.body: the model has no body named {declared.body!r} ({fail.metadata})")
    if default >= 0:
        fail(
            f"flange.body is given, but a site named {FLANGE_SITE!r} exists: the loader names "
            "the flange so (remove flange.body, or rename the site)"
        )
    quat = np.zeros(4)
    r, p, y = np.deg2rad(declared.rpy_deg)
    rotation = _rz(y) @ _ry(p) @ _rx(r)
    mujoco.mju_mat2Quat(quat, rotation.ravel())
    return body, None, np.array(declared.position, dtype=float), quat


def _site_pose(mj, site: int) -> tuple[int, int | None, np.ndarray, np.ndarray]:
    return int(mj.site_bodyid[site]), site, mj.site_pos[site].copy(), mj.site_quat[site].copy()


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _chain(mj, body: int) -> list[int]:
    """The bodies from the top-level ancestor of ``body`` down to ``body``."""
    chain = [body]
    while mj.body_parentid[chain[-1]] != 0:
        chain.append(int(mj.body_parentid[chain[-1]]))
    return chain[::-1]


def _arm_joints(mj, meta, chain: list[int], fail) -> tuple[int, ...]:
    """The arm's joint ids, base first: the declared ones, else the hinges along the chain."""
    on_chain = [
        j for b in chain for j in range(mj.body_jntadr[b], mj.body_jntadr[b] + mj.body_jntnum[b])
    ]
    if meta.arm_joints is None:
        for j in on_chain:
            if mj.jnt_type[j] != _HINGE:
                fail(
                    f"joint {element_name(mj, 'joint', j)!r} between the base and the flange is a "
                    f"{_JOINT_TYPES[int(mj.jnt_type[j])]} joint: the arm's joints must be hinges "
                    f"(list the arm's joints as arm_joints in {fail.metadata} to lock it)"
                )
            if not element_name(mj, "joint", j):
                fail("a joint between the base and the flange has no name: name the arm's joints")
        joints = tuple(on_chain)
    else:
        joints = tuple(element_id(mj, "joint", name) for name in meta.arm_joints)
        for name, j in zip(meta.arm_joints, joints, strict=True):
            if j < 0:
                fail(f"arm_joints: the model has no joint named {name!r} ({fail.metadata})")
            if j not in on_chain:
                fail(f"arm_joints: joint {name!r} is not between the base and the flange")
            if mj.jnt_type[j] != _HINGE:
                fail(
                    f"arm_joints: joint {name!r} is a {_JOINT_TYPES[int(mj.jnt_type[j])]} joint, "
                    "not a hinge"
                )
        if list(joints) != sorted(joints):
            fail("arm_joints: list the joints in their order from the base to the flange")
    if not joints:
        fail("no hinge joint between the base and the flange")
    return joints


def _velocity_limits(mj, n: int, meta, fail) -> np.ndarray:
    """[rad/s] from the metadata, else the model's ``<custom><numeric name="velocity_limits">``."""
    if meta.velocity_limits is not None:
        if len(meta.velocity_limits) != n:
            fail(
                f"velocity_limits in {fail.metadata}: expected {n} values [rad/s], got "
                f"{len(meta.velocity_limits)}"
            )
        return np.array(meta.velocity_limits)
    numeric = element_id(mj, "numeric", "velocity_limits")
    if numeric < 0:
        fail(
            f"no velocity limits: give velocity_limits [rad/s], one per arm joint, in "
            f"{fail.metadata} (MJCF has no attribute for them)"
        )
    values = mj.numeric(numeric).data.copy()
    if values.shape != (n,) or not np.all(values > 0):
        fail(
            f'<numeric name="velocity_limits">: expected {n} positive values [rad/s], got '
            f"{values.tolist()}"
        )
    return values


def _home(mj, joints, names, meta, fail) -> np.ndarray:
    """[rad] from the metadata's ``home_deg``, else the keyframe ``home_keyframe``."""
    n = len(joints)
    if meta.home_deg is not None:
        if len(meta.home_deg) != n:
            fail(
                f"home_deg in {fail.metadata}: expected {n} angles [deg], got {len(meta.home_deg)}"
            )
        home = np.deg2rad(meta.home_deg)
    else:
        key = element_id(mj, "key", meta.home_keyframe)
        if key < 0:
            fail(
                f"no home posture: add a keyframe named {meta.home_keyframe!r}, or home_deg in "
                f"{fail.metadata}"
            )
        home = mj.key_qpos[key][mj.jnt_qposadr[list(joints)]].copy()
    for i, name in enumerate(names):
        lo, hi = mj.jnt_range[joints[i]]
        if not lo <= home[i] <= hi:
            fail(
                f"the home posture puts joint {name!r} at {np.rad2deg(home[i]):g} deg, outside "
                f"its range [{np.rad2deg(lo):g}, {np.rad2deg(hi):g}] deg"
            )
    return home


def _collision_geoms(mj, meta, fail) -> dict[str, str]:
    """Per link, the geom a collision event presses on: the declared one, else the geom named
    ``<link>_collision``, else the link's only named capsule, cylinder or sphere that collides
    with the scene (contype bit 1)."""
    geoms: dict[str, str] = {}
    for link, geom in meta.collision_geoms.items():
        body, g = element_id(mj, "body", link), element_id(mj, "geom", geom)
        if body < 0:
            fail(f"collision_geoms: the model has no link (body) named {link!r} ({fail.metadata})")
        if g < 0 or mj.geom_bodyid[g] != body:
            fail(f"collision_geoms: link {link!r} has no geom named {geom!r} ({fail.metadata})")
        if int(mj.geom_type[g]) not in EVENT_GEOMS:
            fail(
                f"collision_geoms: geom {geom!r} must be a capsule, cylinder or sphere (a "
                "collision event is placed on its axis)"
            )
        if not mj.geom_contype[g] & 1:
            fail(
                f"collision_geoms: geom {geom!r} does not collide with the scene (its contype "
                "needs bit 1)"
            )
        geoms[link] = geom
    for b in range(1, mj.nbody):
        link = element_name(mj, "body", b)
        if not link or link in geoms:
            continue
        candidates = [
            g
            for g in range(mj.body_geomadr[b], mj.body_geomadr[b] + mj.body_geomnum[b])
            if int(mj.geom_type[g]) in EVENT_GEOMS
            and mj.geom_contype[g] & 1
            and element_name(mj, "geom", g)
        ]
        named = [g for g in candidates if element_name(mj, "geom", g) == f"{link}_collision"]
        chosen = named or (candidates if len(candidates) == 1 else [])
        if chosen:
            geoms[link] = element_name(mj, "geom", chosen[0])
    return geoms
