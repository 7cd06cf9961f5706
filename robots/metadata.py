"""A robot's metadata file, ``robot.yaml`` beside its MJCF: what the model cannot say itself.

Every key is optional; a key given here wins over what the loader would read from the model
(docs/howto/add-a-robot.md). Units are SI (m, rad, rad/s, N m) except where the key says
``_deg``. The keys::

    name: panda                      # default: the folder's name, else the MJCF file's stem
    description: free text           # ignored by the loader
    model: panda.xml                 # the MJCF, relative to this file (default: <folder>.xml)
    arm_joints: [joint1, ...]        # the arm's hinge joints, base first (default: the hinges
                                     # from the base to the flange); every other joint is locked
    flange: {site: attachment}       # or {body: link7, position: [x, y, z], rpy_deg: [r, p, y]}
                                     # (default: the site named "flange")
    velocity_limits: [...]           # [rad/s], one per arm joint
    torque_limits: [...]             # [N m], one per arm joint (default: the model's actuators)
    home_deg: [...]                  # [deg] (default: the keyframe ``home_keyframe``)
    home_keyframe: home
    collision_geoms: {link3: link3_capsule, ...}   # the geom a collision event presses on
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .errors import RobotError

__all__ = ["METADATA_FILE", "Flange", "RobotMetadata", "read_metadata"]

#: the metadata file's name, beside the robot's MJCF
METADATA_FILE = "robot.yaml"


@dataclass(frozen=True)
class Flange:
    """Where the tool mounts: a site of the model, or a pose in a body's frame."""

    site: str | None = None
    body: str | None = None
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [m] in the body's frame
    rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [deg], R = Rz Ry Rx


@dataclass(frozen=True)
class RobotMetadata:
    """The contents of a ``robot.yaml`` (all None / empty when there is none)."""

    path: Path | None = None
    name: str | None = None
    model: str | None = None
    arm_joints: tuple[str, ...] | None = None
    flange: Flange | None = None
    velocity_limits: tuple[float, ...] | None = None  # [rad/s]
    torque_limits: tuple[float, ...] | None = None  # [N m]
    home_deg: tuple[float, ...] | None = None
    home_keyframe: str = "home"
    collision_geoms: dict[str, str] = field(default_factory=dict)


_KEYS = {
    "name", "description", "model", "arm_joints", "flange", "velocity_limits",
    "torque_limits", "home_deg", "home_keyframe", "collision_geoms",
}  # fmt: skip
_FLANGE_KEYS = {"site", "body", "position", "rpy_deg"}


def read_metadata(path: Path | None) -> RobotMetadata:
    """The metadata in ``path`` (nothing if None); RobotError naming the file and the key."""
    if path is None:
        return RobotMetadata()
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as error:
        raise RobotError(f"{path}: cannot read the file: {error.strerror}") from None
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        raise RobotError(f"{path}: malformed YAML{where}") from None
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise RobotError(f"{path}: expected a mapping of keys ({', '.join(sorted(_KEYS))})")
    reader = _Reader(path)
    unknown = sorted(set(map(str, data)) - _KEYS)
    if unknown:
        reader.fail(unknown[0], f"unknown key; the keys are {', '.join(sorted(_KEYS))}")
    return RobotMetadata(
        path=path,
        name=reader.text(data, "name"),
        model=reader.text(data, "model"),
        arm_joints=reader.names(data, "arm_joints"),
        flange=reader.flange(data.get("flange")),
        velocity_limits=reader.positives(data, "velocity_limits"),
        torque_limits=reader.positives(data, "torque_limits"),
        home_deg=reader.numbers(data, "home_deg"),
        home_keyframe=reader.text(data, "home_keyframe") or "home",
        collision_geoms=reader.mapping(data, "collision_geoms"),
    )


class _Reader:
    """Typed reads of a metadata file's keys; each failure names the file and the key."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def fail(self, key: str, message: str) -> None:
        raise RobotError(f"{self.path}: {key}: {message}")

    def text(self, data: dict, key: str) -> str | None:
        value = data.get(key)
        if value is not None and not (isinstance(value, str) and value):
            self.fail(key, f"expected a non-empty string, got {value!r}")
        return value

    def names(self, data: dict, key: str) -> tuple[str, ...] | None:
        value = data.get(key)
        if value is None:
            return None
        if not (isinstance(value, list) and value and all(isinstance(v, str) for v in value)):
            self.fail(key, f"expected a list of names, got {value!r}")
        if len(set(value)) != len(value):
            self.fail(key, "a name is given twice")
        return tuple(value)

    def numbers(self, data: dict, key: str, size: int | None = None) -> tuple[float, ...] | None:
        value = data.get(key)
        if value is None:
            return None
        ok = isinstance(value, list) and value and (size is None or len(value) == size)
        ok = ok and all(_is_number(v) and math.isfinite(v) for v in value)
        if not ok:
            what = f"{size} finite numbers" if size else "a list of finite numbers"
            self.fail(key, f"expected {what}, got {value!r}")
        return tuple(float(v) for v in value)

    def positives(self, data: dict, key: str) -> tuple[float, ...] | None:
        values = self.numbers(data, key)
        if values is not None and min(values) <= 0.0:
            self.fail(key, f"every value must be > 0, got {list(values)}")
        return values

    def mapping(self, data: dict, key: str) -> dict[str, str]:
        value = data.get(key)
        if value is None:
            return {}
        if not (isinstance(value, dict) and all(
            isinstance(k, str) and isinstance(v, str) for k, v in value.items()
        )):  # fmt: skip
            self.fail(key, f"expected a mapping from link names to geom names, got {value!r}")
        return dict(value)

    def flange(self, value: Any) -> Flange | None:
        if value is None:
            return None
        if not isinstance(value, dict):
            self.fail("flange", "expected {site: NAME} or {body: NAME, position: [x, y, z]}")
        unknown = sorted(set(map(str, value)) - _FLANGE_KEYS)
        if unknown:
            self.fail(
                f"flange.{unknown[0]}", "unknown key; the keys are body, position, rpy_deg, site"
            )
        site, body = self.text(value, "site"), self.text(value, "body")
        if (site is None) == (body is None):
            self.fail("flange", "give either a site or a body (with position and rpy_deg)")
        if site is not None and ("position" in value or "rpy_deg" in value):
            self.fail("flange", "a site has its own pose: position and rpy_deg go with a body")
        position = self.numbers(value, "position", 3) or (0.0, 0.0, 0.0)
        rpy = self.numbers(value, "rpy_deg", 3) or (0.0, 0.0, 0.0)
        return Flange(site=site, body=body, position=position, rpy_deg=rpy)  # type: ignore[arg-type]


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)
