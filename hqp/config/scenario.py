"""Scenario files: a YAML file describes a whole scenario, loaded strictly into typed objects.

Loading has two steps, both reporting every problem with the file, the key path and what was
expected (``ConfigError``): the schema (pydantic: unknown keys, wrong types and shapes,
negative gains, unknown task types), then the checks that need the robot (frames, joint
limits, reach, sizes of per-joint lists). Nothing is coerced silently: ``"700"`` is not a number.

The sections' schemas are ``hqp.config.schema_robot`` (robot, scene, events),
``hqp.config.schema_controller`` and ``hqp.config.schema_simulation``; every name of theirs is
importable from here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from pydantic import Field, ValidationError

from hqp.config.checks import (
    build_robot,
    check_against_robot,
    resolve_initial_tool,
    resolve_model_path,
)
from hqp.config.schema_controller import (
    CompensationConfig,
    ControllerConfig,
    ExternalTorqueConfig,
    JointLimitsConfig,
    ModelErrorConfig,
    QPConfig,
)
from hqp.config.schema_robot import (
    BasePlacement,
    CollisionEvent,
    InitialTool,
    PayloadConfig,
    RobotConfig,
    SceneConfig,
    Tool,
    TorqueLimitsConfig,
)
from hqp.config.schema_simulation import (
    LinkConfig,
    NoiseConfig,
    PayloadErrorConfig,
    PlantConfig,
    SimulationConfig,
    max_packet_loss,
    mean_burst,
)
from hqp.core.errors import ConfigError
from hqp.core.schema import Strict
from hqp.tasks import TASK_TYPES
from hqp.tasks.references import REFERENCE_TYPES

__all__ = [
    "MAX_CONFIG_BYTES",
    "BasePlacement",
    "CollisionEvent",
    "CompensationConfig",
    "ControllerConfig",
    "ExternalTorqueConfig",
    "InitialTool",
    "JointLimitsConfig",
    "LinkConfig",
    "ModelErrorConfig",
    "NoiseConfig",
    "PayloadConfig",
    "PayloadErrorConfig",
    "PlantConfig",
    "QPConfig",
    "RobotConfig",
    "Scenario",
    "SceneConfig",
    "SimulationConfig",
    "Tool",
    "TorqueLimitsConfig",
    "build_robot",
    "check_against_robot",
    "load_scenario",
    "max_packet_loss",
    "mean_burst",
    "parse_scenario",
    "real_arm_settings",
]


class Scenario(Strict):
    """A whole scenario: robot, scene, controller, simulation, events."""

    # the scenario's name: the output folder's default (runs/<name>/) and the plots' titles
    name: str = "scenario"
    # one or two sentences on what the scenario shows (hqp check prints the name)
    description: str = ""
    robot: RobotConfig  # the arm, its base, tool, payload and starting posture
    scene: SceneConfig = SceneConfig()  # the trocar
    controller: ControllerConfig  # the solver and the task stack
    # the run: duration, physics step, control period, the link and the plant
    simulation: SimulationConfig = SimulationConfig()
    # collisions with the arm's links during the run
    events: list[CollisionEvent] = Field(default_factory=list)


def _numbers(value: float | list[float]) -> str:
    """A scalar or a per-joint list, compactly (one number where the list repeats it)."""
    if isinstance(value, list):
        return (
            f"{value[0]:g}"
            if len(set(value)) == 1
            else "[" + ", ".join(f"{v:g}" for v in value) + "]"
        )
    return f"{value:g}"


def real_arm_settings(scenario: Scenario) -> list[str]:
    """The scenario's real-arm conditions that are not their defaults, in words (``hqp check``
    lists them): the payload, the fieldbus's latencies and losses, the plant's dry friction
    and payload error."""
    period_ms = 1e3 * scenario.simulation.control_period
    link, plant, payload = (
        scenario.simulation.link,
        scenario.simulation.plant,
        scenario.robot.payload,
    )
    words = []
    if payload is not None:
        words.append(f"payload {payload.mass:g} kg at {_numbers(list(payload.com))} m")
    for what, periods in (
        ("command", link.command_latency),
        ("measurement", link.measurement_latency),
    ):
        if periods:
            unit = "period" if periods == 1 else "periods"
            words.append(f"{what} latency {periods * period_ms:g} ms ({periods} {unit})")
    if link.packet_loss > 0.0:
        words.append(
            f"packet loss {100 * link.packet_loss:g} % in bursts of up to {link.max_burst} "
            f"(seed {link.seed})"
        )
    if plant.coulomb_friction is not None:
        words.append(f"plant Coulomb friction {_numbers(plant.coulomb_friction)} N m")
    if not plant.payload_error.zero:
        error = plant.payload_error
        moved = f", centre {_numbers(list(error.com))} m" if any(error.com) else ""
        words.append(f"plant payload error {error.mass:+g} kg{moved}")
    return words


# -- loading ----------------------------------------------------------------------------------
#: tags of the discriminated unions; pydantic puts them in an error's location, the file does not
_UNION_TAGS = {*TASK_TYPES, *REFERENCE_TYPES, "fixed", "initial", "latch", "collision"}


def _key_path(loc: tuple) -> str:
    path = ""
    for part in loc:
        if isinstance(part, int):
            path += f"[{part}]"
        elif part in _UNION_TAGS or any(c in str(part) for c in "[-'"):
            continue  # a union branch or a type label, not a key of the file
        else:
            path += f".{part}" if path else str(part)
    return path


def _looks_like_a_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _schema_problems(error: ValidationError) -> list[tuple[str, str]]:
    problems: dict[str, str] = {}
    for e in error.errors(include_url=False):
        path = _key_path(e["loc"])
        message = e["msg"].removeprefix("Value error, ")
        if isinstance(e.get("input"), str) and _looks_like_a_number(e["input"]):
            message += (
                f" (YAML reads {e['input']!r} as text: write exponents with a dot and a sign, "
                "e.g. 7.0e+2, or the plain number)"
            )
        if e["type"] == "extra_forbidden":
            message = "unknown key (check the spelling; every key: docs/reference/yaml.md)"
        elif e["type"] == "missing":
            message = "required key is missing"
        elif e["type"] == "union_tag_invalid":
            ctx = e.get("ctx", {})
            path = f"{path}.{ctx.get('discriminator', 'type').strip(chr(39))}"
            message = f"unknown type {ctx.get('tag')!r}; expected one of {ctx.get('expected_tags')}"
        problems.setdefault(path, message)  # unions report every branch: keep the first
    return list(problems.items())


def parse_scenario(
    data: Any, source: str = "<string>", base_dir: str | Path | None = None
) -> Scenario:
    """Validate already-parsed YAML data; see ``load_scenario``. A robot given by a relative
    path is relative to ``base_dir`` (the scenario file's folder; None: the current one)."""
    if not isinstance(data, dict):
        raise ConfigError(
            source, [("", "expected a mapping with robot, controller, ... at the top")]
        )
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as error:
        raise ConfigError(source, _schema_problems(error)) from None
    scenario = resolve_model_path(scenario, base_dir)
    scenario = resolve_initial_tool(scenario, source)
    check_against_robot(scenario, source)
    return scenario


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that rejects a key given twice in one mapping (PyYAML keeps the last)."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"the key {key!r} is given twice", key_node.start_mark
                )
            seen.add(key)
        return super().construct_mapping(node, deep)


#: the largest scenario file read [bytes], 1 MiB: the shipped ones are 3-7 KB, and the longest
#: stack with every option written out stays far below; a larger file is not a scenario (a log,
#: a binary given by mistake) and would only take long to parse. Refused before it is read.
MAX_CONFIG_BYTES = 2**20


def _read_config(path: Path, source: str) -> str:
    """The text of the scenario file ``path``: at most ``MAX_CONFIG_BYTES`` read (also from a
    file that does not tell its size, a pipe, a device), UTF-8; ``ConfigError`` otherwise."""
    limit = f"more than the {MAX_CONFIG_BYTES // 2**20} MiB a scenario file may be (the shipped "
    limit += "ones are a few KB); not read"
    try:
        size = path.stat().st_size
        if size > MAX_CONFIG_BYTES:
            raise ConfigError(source, [("", f"the file is {size / 2**20:,.1f} MiB, {limit}")])
        with path.open("rb") as f:
            data = f.read(MAX_CONFIG_BYTES + 1)
    except OSError as error:
        raise ConfigError(source, [("", f"cannot read the file: {error.strerror}")]) from None
    if len(data) > MAX_CONFIG_BYTES:  # (a pipe, a device: no size until read)
        raise ConfigError(source, [("", f"the file holds {limit.replace('; not read', '')}")])
    return data.decode("utf-8")


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario file (at most ``MAX_CONFIG_BYTES``); raises ``ConfigError``
    naming every problem."""
    path = Path(path)
    source = str(path)
    try:
        text = _read_config(path, source)
    except UnicodeDecodeError as error:
        message = (
            f"not a YAML text file: byte 0x{error.object[error.start]:02x} at offset "
            f"{error.start} is not UTF-8 (a binary file, or text in another encoding)"
        )
        raise ConfigError(source, [("", message)]) from None
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # a SafeLoader subclass
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(error, "problem", None) or str(error)
        raise ConfigError(source, [("", f"malformed YAML{where}: {problem}")]) from None
    return parse_scenario(data, source, path.parent)
