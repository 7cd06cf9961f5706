"""The ranges of a sweep's random variations (``Perturbations``; ``REAL_ARM``, the real-arm
conditions of ``hqp sweep --real-arm``) and their checks."""

from __future__ import annotations

import math
from dataclasses import dataclass

from hqp.core.errors import HqpError
from hqp.sim.link import max_packet_loss


class SweepError(HqpError):
    """A sweep that cannot run: bad arguments, no reachable trocar, no Dask cluster."""


@dataclass(frozen=True)
class Perturbations:
    """The ranges of a sweep's random variations (see the ``hqp.apps.sweep`` docstring).

    Attributes:
        timing_s: [s] each event's start moves by U(−timing_s, +timing_s) (not below 0).
        length_scale: each event's window length (t_end − t_start) is scaled by U(lo, hi);
            the ramp shrinks to half the window if it has to.
        stiffness_scale: each event's stiffness k_e is scaled log-uniformly in [lo, hi].
        depth_scale: each event's depth is scaled by U(lo, hi).
        links: the links a collision may hit (uniformly); empty: keep each event's link;
            None (the default): the robot's ``collision_links``, its moving links with collision
            geometry but the one that carries the tool (link_1 ... link_6 of the iiwa).
        mass_error, inertia_error: the controller's mass_scale and inertia_scale are
            1 + U(−error, +error).
        q_std_deg [deg], qdot_std_deg_s [deg/s]: the measurement noise of every run (each run
            with its own seed); 0 and 0: no noise.
        trocar_offset_m: [m] the trocar moves uniformly within a ball of this radius
            (0: it stays); the Cartesian references and the fixtures move with it.
        circle_radius_scale: each circle of a Cartesian reference gets its radius scaled by
            U(lo, hi) and a phase U(0, 360°) about the same start point: a random centre and
            radius through the point where the circle starts (drawn last, and only where the
            stack has a circle, so a sweep without one draws what it drew before).
        latency_ms: [ms] the command latency (``simulation.link.command_latency``) is a whole
            number of control periods drawn uniformly in [lo, hi] (whole periods each).
        packet_loss: the packet loss is U(0, packet_loss), in bursts of up to ``max_burst``,
            with a seed of its own per run.
        coulomb_friction: [N m] each joint's dry friction is U(0, coulomb_friction).
        payload_error: the plant's payload mass differs from ``robot.payload.mass`` by that mass
            times U(−payload_error, +payload_error) (nothing without a robot.payload).
        elbow: the starting posture moves along the self-motion at the (moved) tool pose, its
            elbow angle uniform over the range the joint limits leave
            (``hqp.apps.sweep.self_motion``; drawn last, so a sweep without it draws what it
            drew before).

    The last five are the real-arm conditions (``REAL_ARM`` is a real link's and drives' set:
    0–3 ms, 0–1 %, 0–1 N m, ±20 %); at zero, the default, nothing of them is drawn.
    """

    timing_s: float = 0.5
    length_scale: tuple[float, float] = (0.5, 1.5)
    stiffness_scale: tuple[float, float] = (0.5, 2.0)
    depth_scale: tuple[float, float] = (0.5, 1.5)
    links: tuple[str, ...] | None = None
    mass_error: float = 0.10
    inertia_error: float = 0.10
    q_std_deg: float = 0.01
    qdot_std_deg_s: float = 0.5
    trocar_offset_m: float = 0.03
    circle_radius_scale: tuple[float, float] = (0.5, 1.5)
    latency_ms: tuple[float, float] = (0.0, 0.0)
    packet_loss: float = 0.0
    max_burst: int = 3
    coulomb_friction: float = 0.0
    payload_error: float = 0.0
    elbow: bool = False

    def __post_init__(self) -> None:
        for name in ("length_scale", "stiffness_scale", "depth_scale", "circle_radius_scale"):
            lo, hi = getattr(self, name)
            if not 0.0 < lo <= hi or not math.isfinite(hi):
                raise SweepError(f"{name} must be (lo, hi) with 0 < lo <= hi, got {(lo, hi)}")
        for name in ("timing_s", "q_std_deg", "qdot_std_deg_s", "trocar_offset_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise SweepError(f"{name} must be a finite number >= 0, got {value}")
        for name in ("mass_error", "inertia_error", "payload_error"):
            value = getattr(self, name)
            if not 0.0 <= value < 1.0:
                raise SweepError(f"{name} must be in [0, 1), got {value}")
        lo, hi = self.latency_ms
        if not (math.isfinite(hi) and 0.0 <= lo <= hi):
            raise SweepError(f"latency_ms must be (lo, hi) with 0 <= lo <= hi, got {(lo, hi)}")
        if not math.isfinite(self.coulomb_friction) or self.coulomb_friction < 0.0:
            raise SweepError(
                f"coulomb_friction must be a finite number >= 0, got {self.coulomb_friction}"
            )
        if (
            isinstance(self.max_burst, bool)
            or not isinstance(self.max_burst, int)
            or (self.max_burst < 1)
        ):
            raise SweepError(f"max_burst must be a whole number >= 1, got {self.max_burst}")
        most = max_packet_loss(self.max_burst)
        if not 0.0 <= self.packet_loss <= most:
            raise SweepError(
                f"packet_loss must be in [0, {most:.4g}] (bursts of up to {self.max_burst} "
                f"packets, a delivered one between two), got {self.packet_loss}"
            )

    @property
    def real_arm(self) -> bool:
        """Whether any real-arm condition varies (else none is drawn)."""
        return bool(self.latency_ms[1] > 0.0 or self.packet_loss > 0.0
                    or self.coulomb_friction > 0.0 or self.payload_error > 0.0)  # fmt: skip


#: the real-arm conditions of a fieldbus-commanded arm (``hqp sweep --real-arm``): latency
#: 0–3 ms, packet loss 0–1 % in bursts of up to 3, Coulomb friction 0–1 N m per joint, payload ±20 %
REAL_ARM = {"latency_ms": (0.0, 3.0), "packet_loss": 0.01, "max_burst": 3,
            "coulomb_friction": 1.0, "payload_error": 0.2}  # fmt: skip


def latency_periods(latency_ms: tuple[float, float], period: float) -> tuple[int, int]:
    """The latency range [ms] in whole control periods of ``period`` [s]; SweepError unless
    both ends are whole periods."""
    ends = [1e-3 * x / period for x in latency_ms]
    if any(abs(x - round(x)) > 1e-9 for x in ends):
        raise SweepError(
            f"latency_ms {latency_ms} must be whole control periods ({1e3 * period:g} ms)"
        )
    return round(ends[0]), round(ends[1])
