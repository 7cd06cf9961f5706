"""The scenario file's ``robot``, ``scene`` and ``events`` sections (``hqp.config.scenario``
loads the whole file): the arm, its tool and payload, the initial posture, the trocar, the
collisions. Positions in metres in the world frame W, angles in degrees."""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field, model_validator

from hqp.core.schema import Finite, NonNegative, Positive, Strict, Vec3
from hqp.robots import PAYLOAD_RADIUS, Payload


class BasePlacement(Strict):
    position: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])  # [m] in W
    # roll, pitch, yaw [deg]: R = Rz Ry Rx
    rpy_deg: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])


class Tool(Strict):
    length: Positive = 0.1742  # [m], flange to tool tip along flange z
    radius: Positive = 0.004  # [m]


class TorqueLimitsConfig(Strict):
    """Override of the limits: ``per_joint`` [N m] replaces them; ``scale`` multiplies."""

    scale: Positive = 1.0  # multiplies the model's torque limits (0.3: 30 % of them)
    per_joint: list[Positive] | None = None  # [N m] one limit per joint, in place of the model's
    # a limit below the gravity torque at q0 is intended (a study of saturation): the scenario
    # loads, and ``hqp check`` warns of it instead of refusing it
    below_gravity_ok: bool = False


class InitialTool(Strict):
    """q0 given as a tool pose, solved by inverse kinematics when the scenario loads
    (``hqp.config.ik``): the tool tip at ``tip`` [m], the shaft (flange → tip) along ``axis``
    (default: from the trocar to the tip, so that the shaft passes through it; required when the tip
    is at the trocar), the roll about the shaft and the rest of the posture near ``seed_deg``."""

    tip: Vec3  # [m] the tool tip's position in W
    # the shaft's direction (flange to tip) in W; default: from the trocar to the tip
    axis: Vec3 | None = None
    # [deg] the posture the inverse kinematics starts from (its elbow and roll stay near)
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
    base: BasePlacement = BasePlacement()  # where the robot stands in W
    tool: Tool = Tool()  # the straight tool on the flange
    # [kg m²] reflected rotor inertia, in both models; None: the model's own
    armature: NonNegative | list[NonNegative] | None = None
    # [N m s/rad] viscous friction of the joints, in the plant only (the controller does not
    # know it, as on a real robot); None: the model's own (summary.json says which)
    joint_damping: NonNegative | list[NonNegative] | None = None
    # the joint-torque limits the controller and the plant's actuators keep
    torque_limits: TorqueLimitsConfig = TorqueLimitsConfig()
    # the tool's mass on the flange, in both models; None: none (the shaft is massless)
    payload: PayloadConfig | None = None
    q0_deg: list[Finite] | None = None  # [deg]; or ``initial_tool``
    # q0 from a tool pose (inverse kinematics), in place of ``q0_deg``
    initial_tool: InitialTool | None = None
    # [deg/s] the starting joint velocities; default: at rest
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
    name: str = "collision"  # the event's name in the log and the summary
    link: str  # the link the obstacle presses on (a name of the robot's links, e.g. link_3)
    t_start: NonNegative  # [s] when it starts to press (reached over ``ramp``)
    t_end: Positive  # [s] when it stops pressing (and retreats over ``ramp``)
    stiffness: Positive  # k_e [N m/rad]
    depth: Positive = 0.02  # [m]
    direction: Vec3 | None = None  # approach direction in W; default: toward the link's axis
    ramp: NonNegative = 0.1  # [s]
    radius: Positive = 0.04  # [m], obstacle sphere
    # where along the link's capsule the obstacle presses (0: its proximal end)
    at: Annotated[float, Field(ge=0.0, le=1.0)] = 0.5
    damping_ratio: NonNegative = 1.0  # the contact's damping ratio (MuJoCo's solref)

    @model_validator(mode="after")
    def _window(self):
        if self.t_end <= self.t_start:
            raise ValueError(f"t_end ({self.t_end}) must be after t_start ({self.t_start})")
        if 2 * self.ramp > self.t_end - self.t_start:
            raise ValueError("2 * ramp must fit in the window t_end - t_start")
        if self.direction is not None and np.linalg.norm(self.direction) < 1e-9:
            raise ValueError("direction must be a non-zero vector")
        return self
