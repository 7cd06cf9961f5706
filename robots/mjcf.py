"""A robot's MJCF as an element tree: read from its file, edited by the loader, written as text.

Both MuJoCo and Pinocchio get the same text. MuJoCo would resolve ``<include>`` and asset files
against the current directory when compiling from a string, and Pinocchio's MJCF parser does not
follow ``<include>`` at all, so :func:`read_tree` expands every include in place and makes the
asset directories absolute (both relative to the model file, as MuJoCo resolves them when it
loads the file itself). The tree's elements come in MuJoCo's compiled order (bodies depth-first,
each body's joints in order, actuators in order), which is how the loader matches them to the
compiled model's indices.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from pathlib import Path

import mujoco
import numpy as np

from .errors import RobotError

#: assets whose ``file`` is resolved against the compiler's directories
_FILE_ASSETS = ("mesh", "texture", "hfield", "skin")
#: attributes that name a joint, a tendon or an actuator in the sections that refer to them
_JOINT_REFS = ("joint", "joint1", "joint2", "jointinparent")
_TENDON_REFS = ("tendon", "tendon1", "tendon2")
_REFERRING = ("actuator", "tendon", "equality", "sensor", "contact")
_ORIENTATION = ("quat", "axisangle", "euler", "xyaxes", "zaxis")


def read_tree(path: Path) -> ET.Element:
    """The model's root element, includes expanded and asset directories absolute."""
    root = _parse(path)
    if root.tag != "mujoco":
        raise RobotError(f"{path}: not an MJCF file (the root element is <{root.tag}>)")
    _expand_includes(root, path.parent, path, {path.resolve()})
    _absolute_asset_dirs(root, path.parent)
    return root


def _parse(path: Path) -> ET.Element:
    try:
        return ET.parse(path).getroot()
    except OSError as error:
        raise RobotError(f"{path}: cannot read the file: {error.strerror}") from None
    except ET.ParseError as error:
        raise RobotError(f"{path}: malformed XML: {error}") from None


def _expand_includes(element: ET.Element, directory: Path, main: Path, seen: set[Path]) -> None:
    """Replace each ``<include file>`` below ``element`` by the children of the included file's
    root (paths relative to the main file's directory, as MuJoCo has them)."""
    for child in list(element):
        if child.tag != "include":
            _expand_includes(child, directory, main, seen)
            continue
        name = child.get("file")
        if not name:
            raise RobotError(f"{main}: an <include> without a file")
        target = (directory / name).resolve()
        if target in seen:
            raise RobotError(f"{main}: {name} includes itself")
        if not target.is_file():
            raise RobotError(
                f"{main}: the included file {name} does not exist (looked for {target})"
            )
        included = _parse(target)
        _expand_includes(included, directory, main, seen | {target})
        position = list(element).index(child)
        element.remove(child)
        for offset, grandchild in enumerate(list(included)):
            element.insert(position + offset, grandchild)


def _absolute_asset_dirs(root: ET.Element, directory: Path) -> None:
    """Set the compiler's meshdir, texturedir and assetdir to absolute paths (relative ones are
    relative to the model file), where the model has assets read from files."""
    if not any(a.get("file") for tag in _FILE_ASSETS for a in root.iter(tag)):
        return  # nothing to resolve: leave the text as it is
    compilers = root.findall("compiler")
    settings: dict[str, str] = {}
    for compiler in compilers:
        settings.update({k: v for k, v in compiler.attrib.items() if k.endswith("dir")})
    asset = directory / settings.get("assetdir", "")
    resolved = {
        "assetdir": asset,
        "meshdir": directory / settings["meshdir"] if "meshdir" in settings else asset,
        "texturedir": directory / settings["texturedir"] if "texturedir" in settings else asset,
    }
    if not compilers:
        compilers = [ET.Element("compiler")]
        root.insert(0, compilers[0])
    for compiler in compilers:
        for key, value in resolved.items():
            compiler.set(key, str(value.resolve()))


def compile_text(xml: str, path: Path, what: str = "MuJoCo cannot compile it") -> mujoco.MjModel:
    """``xml`` compiled by MuJoCo; RobotError naming ``path`` and MuJoCo's message."""
    try:
        return mujoco.MjModel.from_xml_string(xml)
    except ValueError as error:
        message = " ".join(str(error).split())
        raise RobotError(f"{path}: {what}: {message}") from None


# -- the tree in MuJoCo's compiled order ------------------------------------------------------
def bodies(root: ET.Element) -> list[ET.Element]:
    """The ``<body>`` elements in the order of MuJoCo's body ids (1, 2, ...)."""
    return [b for world in root.findall("worldbody") for b in world.iter("body")]


def joints(root: ET.Element) -> list[ET.Element]:
    """The joint elements (``<joint>``, ``<freejoint>``) in the order of MuJoCo's joint ids."""
    return [j for b in bodies(root) for j in b if j.tag in ("joint", "freejoint")]


def actuators(root: ET.Element) -> list[ET.Element]:
    """The actuator elements in the order of MuJoCo's actuator ids."""
    return [a for section in root.findall("actuator") for a in section]


def frames(root: ET.Element) -> list[ET.Element]:
    """The ``<frame>`` elements of the kinematic tree (Pinocchio's parser does not read them)."""
    return [f for world in root.findall("worldbody") for f in world.iter("frame")]


# -- edits ------------------------------------------------------------------------------------
def lock_joints(root: ET.Element, remove: Sequence[ET.Element]) -> None:
    """Remove the joint elements ``remove`` (their bodies become fixed to their parents, at the
    pose the file gives them), and whatever refers to them: actuators, fixed tendons (and what
    refers to those), equality constraints, sensors."""
    names = {j.get("name") for j in remove} - {None}
    remove_elements(root, remove)
    tendons = set()
    for section in root.findall("tendon"):
        for tendon in list(section):
            if any(j.get("joint") in names for j in tendon.iter("joint")):
                tendons.add(tendon.get("name"))
                section.remove(tendon)
    tendons.discard(None)
    doomed = [
        element
        for tag in _REFERRING
        for section in root.findall(tag)
        for element in section
        if any(element.get(k) in names for k in _JOINT_REFS)
        or any(element.get(k) in tendons for k in _TENDON_REFS)
    ]
    remove_actuators(root, [e for e in doomed if e in actuators(root)])
    remove_elements(root, [e for e in doomed if e not in actuators(root)])


def remove_actuators(root: ET.Element, remove: Sequence[ET.Element]) -> None:
    """Remove the actuator elements ``remove`` and the sensors that read them."""
    names = {a.get("name") for a in remove} - {None}
    remove_elements(root, remove)
    sensors = [s for section in root.findall("sensor") for s in section]
    remove_elements(root, [s for s in sensors if s.get("actuator") in names])


def remove_elements(root: ET.Element, elements: Iterable[ET.Element]) -> None:
    """Remove ``elements`` from the tree, wherever they are."""
    elements = list(elements)
    if not elements:
        return
    parents = {child: parent for parent in root.iter() for child in parent}
    for element in elements:
        if element in parents:
            parents[element].remove(element)


def add_motor(root: ET.Element, name: str, joint: str, limit: float) -> None:
    """A torque actuator on ``joint``: τ = ctrl [N m], ctrl within ±``limit``, every attribute
    that a default class could change given explicitly."""
    sections = root.findall("actuator")
    section = sections[-1] if sections else ET.SubElement(root, "actuator")
    attributes = {
        "name": name, "joint": joint, "gear": "1", "ctrllimited": "true",
        "ctrlrange": fmt([-limit, limit]), "forcelimited": "false",
    }  # fmt: skip
    ET.SubElement(section, "motor", attributes)


def set_pose(element: ET.Element, position: np.ndarray, rotation: np.ndarray) -> None:
    """Set an element's ``pos`` and ``quat`` (dropping any other orientation it had)."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rotation).ravel())
    for key in _ORIENTATION:
        element.attrib.pop(key, None)
    element.set("pos", fmt(position))
    element.set("quat", fmt(quat))


def replace_keyframes(root: ET.Element, name: str, qpos: np.ndarray) -> None:
    """Drop every keyframe (their sizes no longer fit once joints or actuators change) and keep
    one, ``name``, with ``qpos``."""
    for section in root.findall("keyframe"):
        root.remove(section)
    ET.SubElement(ET.SubElement(root, "keyframe"), "key", name=name, qpos=fmt(qpos))


def to_text(root: ET.Element) -> str:
    """The tree as MJCF text."""
    return ET.tostring(root, encoding="unicode")


def fmt(values: Sequence[float] | np.ndarray) -> str:
    """Space-separated full-precision numbers for an MJCF attribute."""
    return " ".join(repr(float(v)) for v in values)


def element_name(mj: mujoco.MjModel, kind: str, index: int) -> str:
    """The name of the compiled model's element ``kind`` ("joint", "body", ...) ``index``, or ""."""
    return mujoco.mj_id2name(mj, getattr(mujoco.mjtObj, f"mjOBJ_{kind.upper()}"), index) or ""


def element_id(mj: mujoco.MjModel, kind: str, name: str) -> int:
    """The index of the compiled model's element ``kind`` named ``name``, or -1."""
    return mujoco.mj_name2id(mj, getattr(mujoco.mjtObj, f"mjOBJ_{kind.upper()}"), name)
