"""The scenario file's ``simulation`` section: the periods, the measurement noise, the fieldbus
(latencies, bursts of lost packets) and the plant's departures from the controller's model
(dry friction, a payload error)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator

from hqp.core.schema import Finite, NonNegative, Positive, Strict, Vec3


def mean_burst(max_burst: int) -> float:
    """E[L] [packets] of a burst length uniform in 1 … ``max_burst``."""
    return 0.5 * (1.0 + max_burst)


def max_packet_loss(max_burst: int) -> float:
    """The largest long-run lost fraction bursts of 1 … ``max_burst`` packets can give with a
    delivered packet between two bursts (a burst after every delivered packet): E[L]/(1 + E[L])."""
    mean = mean_burst(max_burst)
    return mean / (1.0 + mean)


# -- simulation -------------------------------------------------------------------------------
class NoiseConfig(Strict):
    """Measurement noise: zero-mean Gaussian noise added to the q [deg] and q̇ [deg/s] the
    controller receives (the plant and the log keep the true state), drawn from a generator
    seeded with ``seed``, so a run is reproducible."""

    q_std_deg: NonNegative = 0.0  # [deg], standard deviation per joint
    qdot_std_deg_s: NonNegative = 0.0  # [deg/s]
    seed: Annotated[int, Field(ge=0)] = 0  # the generator's seed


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
    seed: Annotated[int, Field(ge=0)] = 0  # the generator's seed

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
    # the plant's payload beyond what the controller knows
    payload_error: PayloadErrorConfig = PayloadErrorConfig()


class SimulationConfig(Strict):
    duration: Positive = 6.0  # [s]
    timestep: Annotated[float, Field(gt=0.0, le=0.001)] = 0.001  # physics step [s]
    control_period: Positive = 0.001  # [s], a multiple of the timestep (zero-order hold)
    # MuJoCo's integrator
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
