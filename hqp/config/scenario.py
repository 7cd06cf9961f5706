"""Scenario files: a YAML file describes a whole scenario, loaded strictly into typed objects.

Loading has two steps, both reporting every problem with the file, the key path and what was
expected (``ConfigError``): the schema (pydantic: unknown keys, wrong types and shapes,
negative gains, unknown task types), then the checks that need the robot (frames, joint
limits, reach, sizes of per-joint lists). Nothing is coerced silently: ``"700"`` is not a number.
"""

from __future__ import annotations

import functools
import operator
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import Field, ValidationError, field_validator, model_validator

from hqp.config.checks import (
    build_robot,
    check_against_robot,
    resolve_initial_tool,
    resolve_model_path,
)
from hqp.core.errors import ConfigError
from hqp.core.schema import Finite, NonNegative, Positive, Strict, Vec3
from hqp.robots import PAYLOAD_RADIUS, Payload
from hqp.solvers.registry import SOLVERS
from hqp.tasks import TASK_TYPES
from hqp.tasks.references import REFERENCE_TYPES

__all__ = [
    "ControllerConfig",
    "LinkConfig",
    "PayloadConfig",
    "PayloadErrorConfig",
    "PlantConfig",
    "RobotConfig",
    "Scenario",
    "build_robot",
    "check_against_robot",
    "load_scenario",
    "parse_scenario",
    "real_arm_settings",
]


# -- robot ------------------------------------------------------------------------------------


def mean_burst(max_burst: int) -> float:
    """E[L] [packets] of a burst length uniform in 1 … ``max_burst``."""
    return 0.5 * (1.0 + max_burst)


def max_packet_loss(max_burst: int) -> float:
    """The largest long-run lost fraction bursts of 1 … ``max_burst`` packets can give with a
    delivered packet between two bursts (a burst after every delivered packet): E[L]/(1 + E[L])."""
    mean = mean_burst(max_burst)
    return mean / (1.0 + mean)


class BasePlacement(Strict):
    position: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])  # [m] in W
    # roll, pitch, yaw [deg]: R = Rz Ry Rx
    rpy_deg: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])


class Tool(Strict):
    length: Positive = 0.1742  # [m], flange to tool tip along flange z
    radius: Positive = 0.004  # [m]


class TorqueLimitsConfig(Strict):
    """Override of the limits: ``per_joint`` [N m] replaces them; ``scale`` multiplies."""

    scale: Positive = 1.0
    per_joint: list[Positive] | None = None


class InitialTool(Strict):
    """q0 given as a tool pose, solved by inverse kinematics when the scenario loads
    (``hqp.config.ik``): the tool tip at ``tip`` [m], the shaft (flange → tip) along ``axis``
    (default: from the trocar to the tip, so that the shaft passes through it; required when the tip
    is at the trocar), the roll about the shaft and the rest of the posture near ``seed_deg``."""

    tip: Vec3
    axis: Vec3 | None = None
    seed_deg: list[Finite]


class PayloadConfig(Strict):
    """The tool's mass on the flange, as both the controller and the plant know it
    (``robots.Payload``): a solid sphere of ``mass`` [kg] and ``radius`` [m] centred at ``com``
    [m] in the flange frame (+z along the tool). The plant's may differ by
    ``simulation.plant.payload_error``."""

    mass: NonNegative  # [kg]
    com: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])  # [m] in the flange frame
    radius: NonNegative = PAYLOAD_RADIUS  # [m]: its inertia is 2/5 m r² about each axis

    def payload(self) -> Payload:
        """The loader's ``robots.Payload`` of this entry."""
        return Payload(self.mass, (self.com[0], self.com[1], self.com[2]), self.radius)


class RobotConfig(Strict):
    # a folder of robots/ ("iiwa7", "panda") or a path: an MJCF file (with the robot.yaml beside
    # it), a folder holding one, or a robot.yaml; relative to the scenario file (resolved to an
    # absolute path when the file loads)
    model: str = "iiwa7"
    base: BasePlacement = BasePlacement()
    tool: Tool = Tool()
    # [kg m²] reflected rotor inertia, in both models; None: the model's own
    armature: NonNegative | list[NonNegative] | None = None
    # [N m s/rad] viscous friction of the joints, in the plant only (the controller does not
    # know it, as on a real robot); None: the model's own (summary.json says which)
    joint_damping: NonNegative | list[NonNegative] | None = None
    torque_limits: TorqueLimitsConfig = TorqueLimitsConfig()
    # the tool's mass on the flange, in both models; None: none (the shaft is massless)
    payload: PayloadConfig | None = None
    q0_deg: list[Finite] | None = None  # [deg]; or ``initial_tool``
    initial_tool: InitialTool | None = None
    qdot0_deg_s: list[Finite] | None = None

    @model_validator(mode="after")
    def _one_initial_posture(self):
        if self.q0_deg is not None and self.initial_tool is not None:
            raise ValueError("give the initial posture as q0_deg or as initial_tool, not both")
        return self  # (neither: hqp.config.checks says q0_deg is missing)


# -- scene and events -------------------------------------------------------------------------
class SceneConfig(Strict):
    trocar: Vec3 | None = None  # [m] in W
    # a shaft that starts more than INITIAL_OFFSET_LIMIT_M from the trocar is refused unless
    # this says the offset is intended
    initial_offset_ok: bool = False


class CollisionEvent(Strict):
    """A body of the operating room that moves into a link and retreats (soft contact).

    The obstacle is a sphere that approaches the link along ``direction`` (W), presses into its
    undeflected surface by ``depth`` between ``t_start`` and ``t_end`` (with ``ramp`` seconds
    in and out), and then retreats. ``stiffness`` is the environment's stiffness about the
    link's joints [N m/rad] as the paper gives it; ``hqp.sim.mujoco_plant`` maps it to the contact's
    translational stiffness k = k_e / r², r being the contact's lever arm.
    """

    type: Literal["collision"]
    name: str = "collision"
    link: str
    t_start: NonNegative
    t_end: Positive
    stiffness: Positive  # k_e [N m/rad]
    depth: Positive = 0.02  # [m]
    direction: Vec3 | None = None  # approach direction in W; default: toward the link's axis
    ramp: NonNegative = 0.1  # [s]
    radius: Positive = 0.04  # [m], obstacle sphere
    at: Annotated[float, Field(ge=0.0, le=1.0)] = (
        0.5  # where along the link's capsule (0: proximal end)
    )
    damping_ratio: NonNegative = 1.0

    @model_validator(mode="after")
    def _window(self):
        if self.t_end <= self.t_start:
            raise ValueError(f"t_end ({self.t_end}) must be after t_start ({self.t_start})")
        if 2 * self.ramp > self.t_end - self.t_start:
            raise ValueError("2 * ramp must fit in the window t_end - t_start")
        if self.direction is not None and np.linalg.norm(self.direction) < 1e-9:
            raise ValueError("direction must be a non-zero vector")
        return self


# -- controller -------------------------------------------------------------------------------
def _stack_entry() -> Any:
    union = functools.reduce(operator.or_, (cls.Config for cls in TASK_TYPES.values()))
    return Annotated[union, Field(discriminator="type")]


class CompensationConfig(Strict):
    """Which model terms τ_c = τ + Ĉq̇ + ĝ adds (eq. 2)."""

    gravity: bool = True
    coriolis: bool = True
    # [N m s/rad] viscous joint friction the controller knows and compensates (ĥ += b q̇)
    joint_damping: NonNegative | list[NonNegative] = 0.0


class ModelErrorConfig(Strict):
    """Perturbation of the controller's model (not the plant): scales of link masses and
    inertias, to study model error."""

    mass_scale: Positive = 1.0
    inertia_scale: Positive = 1.0


class ExternalTorqueConfig(Strict):
    """Keep the measured external torque out of the top ``compensate_levels`` levels
    (``hqp.runtime.disturbance``); ``observer_gain`` K_O [1/s] is the estimate's bandwidth."""

    compensate_levels: Annotated[int, Field(ge=1)]
    observer_gain: Positive = 200.0
    # observer: the momentum observer on q̇, the model and the commanded torque (what a robot
    # has); sensor: the simulator's contact torque, low-passed (an ideal sensor)
    estimator: Literal["observer", "sensor"] = "observer"
    # the torque the momentum observer integrates: ``commanded``, the controller's own last
    # command; ``reported``, the torque the drives report having applied over the last period
    # (FRI and libfranka echo it with the measurements), which a command latency or a lost
    # packet makes differ from the command: then the tick needs ``tau_applied``
    observer_torque: Literal["commanded", "reported"] = "commanded"


class JointLimitsConfig(Strict):
    """The joints' position and velocity limits kept by the cascade as bounds on each step's
    acceleration (``hqp.solvers.joint_limits``); the projector needs a ``joint_limit_avoidance``
    task in the stack instead."""

    position_margin_deg: NonNegative = 2.0  # [deg] inside each end of the range
    velocity_margin: Annotated[float, Field(ge=0.0, lt=1.0)] = 0.1  # keep |q̇| ≤ (1 − m) v_max
    # [deg/s²] the deceleration a joint is assumed to have when it must stop before its limit
    deceleration_deg_s2: Positive = 500.0


class QPConfig(Strict):
    max_iter: Annotated[int, Field(gt=0)] = 200
    eps_abs: Positive = 1e-10  # relative to each level's torque scale (see hqp.solvers.cascade)
    # what a level gives up when a limit binds (hqp.solvers.cascade.level_problem): ``torque``, the
    # torque nearest its own in the M⁻¹ metric; ``task``, its task's acceleration last
    objective: Literal["torque", "task"] = "torque"
    task_weight: Positive = 1e-3  # μ of the task objective: the cost of null-space torque


class ControllerConfig(Strict):
    solver: str = "projector"  # a name of hqp.runtime.controller.SOLVERS
    # where the tick runs: "python" (the reference) or "compiled" (hqp._core, hqp/compiled.py;
    # a controller it does not cover yet runs in Python, with a one-line notice)
    backend: Literal["python", "compiled"] = "compiled"
    compensation: CompensationConfig = CompensationConfig()
    rank_tolerance: Annotated[float, Field(gt=0.0, lt=1.0)] = 1e-6
    model_error: ModelErrorConfig = ModelErrorConfig()
    qp: QPConfig = QPConfig()
    external_torque: ExternalTorqueConfig | None = None
    joint_limits: JointLimitsConfig | None = None  # None: the hierarchy knows no joint limits
    stack: Annotated[list[_stack_entry()], Field(min_length=1)]  # type: ignore[valid-type]

    @field_validator("solver")
    @classmethod
    def _known_solver(cls, solver: str) -> str:
        if solver not in SOLVERS:
            raise ValueError(f"unknown solver {solver!r}; available: {', '.join(SOLVERS)}")
        return solver

    @field_validator("stack")
    @classmethod
    def _unique_names(cls, stack: list) -> list:
        names = [task.name for task in stack]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"task names must be unique, repeated: {', '.join(duplicates)}")
        return stack


# -- simulation -------------------------------------------------------------------------------
class NoiseConfig(Strict):
    """Measurement noise: zero-mean Gaussian noise added to the q [deg] and q̇ [deg/s] the
    controller receives (the plant and the log keep the true state), drawn from a generator
    seeded with ``seed``, so a run is reproducible."""

    q_std_deg: NonNegative = 0.0  # [deg], standard deviation per joint
    qdot_std_deg_s: NonNegative = 0.0  # [deg/s]
    seed: Annotated[int, Field(ge=0)] = 0


class LinkConfig(Strict):
    """The fieldbus between the controller and the drives (``hqp.sim.link``), in whole control
    periods: the torque computed at tick k acts over the hold of tick k + ``command_latency``
    (over the first ticks the drives hold the tick-0 command, as if the loop had run at the
    initial state before t = 0); the controller at tick k sees the plant's (q, q̇, τ_ext) of
    tick k − ``measurement_latency`` (tick 0 before that). A share ``packet_loss`` of the
    command packets is lost in the long run, in bursts of 1 to ``max_burst`` packets (uniform)
    with at least one delivered packet between two bursts, drawn from a generator seeded with
    ``seed``; the drives keep the last torque they received for a lost packet's hold."""

    command_latency: Annotated[int, Field(ge=0)] = 0  # [control periods]
    measurement_latency: Annotated[int, Field(ge=0)] = 0  # [control periods]
    packet_loss: Finite = 0.0  # the long-run fraction of command packets lost, in [0, 1)
    max_burst: Annotated[int, Field(ge=1)] = 1  # [packets] the longest burst of losses
    seed: Annotated[int, Field(ge=0)] = 0

    @field_validator("packet_loss")
    @classmethod
    def _fraction(cls, loss: float) -> float:
        if not 0.0 <= loss < 1.0:
            raise ValueError(
                f"must be a fraction in [0, 1) (the long-run share of command packets lost, "
                f"0.01 for 1 %), got {loss:g}"
            )
        return loss

    @model_validator(mode="after")
    def _bursts_fit(self):
        most = max_packet_loss(self.max_burst)
        if self.packet_loss > most:
            raise ValueError(
                f"packet_loss {self.packet_loss:g} cannot be reached with bursts of up to "
                f"{self.max_burst} lost packets and a delivered one between two bursts: at most "
                f"{most:.4g} (raise max_burst)"
            )
        return self

    @property
    def active(self) -> bool:
        """Whether the link delays or loses anything (else the run loop ignores it)."""
        return bool(self.command_latency or self.measurement_latency or self.packet_loss > 0.0)


class PayloadErrorConfig(Strict):
    """What the plant's payload has on top of ``robot.payload`` (the controller does not know
    it): the plant's mass is robot.payload.mass + ``mass`` [kg], its centre robot.payload.com +
    ``com`` [m] in the flange frame."""

    mass: Finite = 0.0  # [kg]
    com: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])  # [m]

    @property
    def zero(self) -> bool:
        return self.mass == 0.0 and not any(self.com)


class PlantConfig(Strict):
    """What the plant has and the controller does not know (``hqp.sim.mujoco_plant``)."""

    # [N m] dry (Coulomb) friction of each joint, MuJoCo's frictionloss: one value or one per
    # joint; None: the model's own (0 in both shipped robots)
    coulomb_friction: NonNegative | list[NonNegative] | None = None
    payload_error: PayloadErrorConfig = PayloadErrorConfig()


class SimulationConfig(Strict):
    duration: Positive = 6.0  # [s]
    timestep: Annotated[float, Field(gt=0.0, le=0.001)] = 0.001  # physics step [s]
    control_period: Positive = 0.001  # [s], a multiple of the timestep (zero-order hold)
    integrator: Literal["Euler", "implicitfast", "implicit", "RK4"] = "implicitfast"
    noise: NoiseConfig | None = None  # on the controller's measurements
    link: LinkConfig = LinkConfig()  # the fieldbus: latencies, lost packets
    plant: PlantConfig = PlantConfig()  # the plant's friction and payload beyond the model

    @model_validator(mode="after")
    def _multiple(self):
        ratio = self.control_period / self.timestep
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(
                f"control_period ({self.control_period}) must be a whole multiple of the "
                f"timestep ({self.timestep})"
            )
        return self

    @property
    def substeps(self) -> int:
        return round(self.control_period / self.timestep)


class Scenario(Strict):
    """A whole scenario: robot, scene, controller, simulation, events."""

    name: str = "scenario"
    description: str = ""
    robot: RobotConfig
    scene: SceneConfig = SceneConfig()
    controller: ControllerConfig
    simulation: SimulationConfig = SimulationConfig()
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
            message = "unknown key (check the spelling; see the README for the keys)"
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


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario file; raises ``ConfigError`` naming every problem."""
    path = Path(path)
    source = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise ConfigError(source, [("", f"cannot read the file: {error.strerror}")]) from None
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
