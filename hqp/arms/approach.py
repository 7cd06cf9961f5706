"""The motion to the scenario's start posture before the hand-over to the controller.

A minimum-jerk joint trajectory from where the arm is to q0 (every joint arrives together; the
fastest at ``speed`` at the midpoint), tracked by a joint PD with an integral term against
the joints' dry friction (the robot adds gravity), then held for ``hold`` seconds; the run's
controller takes over from there, its clock starting at the hand-over.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hqp.core.errors import ArmError

__all__ = ["Approach", "HandOver", "approach"]

#: [s] the shortest motion (a start posture a fraction of a degree away)
SHORTEST = 0.5


@dataclass(frozen=True)
class Approach:
    """How ``approach`` moves the arm: the fastest joint's peak speed [rad/s], the hold at q0
    [s], the PD's stiffness [N m/rad], damping [N m s/rad] and integral gain [N m/(rad s)],
    the integral's bound [N m], and what the hand-over accepts: the largest joint error [rad]
    and RCM distance [m]."""

    speed: float = math.radians(10.0)
    hold: float = 1.0
    stiffness: tuple[float, ...] = (600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0)
    damping: tuple[float, ...] = (50.0, 50.0, 50.0, 50.0, 30.0, 25.0, 15.0)
    integral: tuple[float, ...] = (3000.0, 3000.0, 3000.0, 3000.0, 1250.0, 750.0, 250.0)
    integral_bound: float = 3.0
    joint_tolerance: float = math.radians(0.2)
    rcm_tolerance: float = 0.5e-3


@dataclass(frozen=True)
class HandOver:
    """The state the controller takes over: the motion's duration [s], the largest joint
    error [rad] and the RCM distance D [m] (None: no trocar)."""

    duration: float
    joint_error: float
    rcm_distance: float | None

    def numbers(self) -> dict:
        return {
            "approach_duration_s": self.duration,
            "handover_joint_error_deg": math.degrees(self.joint_error),
            "handover_rcm_distance_mm": None
            if self.rcm_distance is None
            else self.rcm_distance * 1e3,
        }


def approach(plant, q0: np.ndarray, settings: Approach, rcm_distance) -> HandOver:
    """Move the arm of ``plant`` (``hqp.arms.franka_plant.FrankaPlant``, torque control
    started) to ``q0`` and hold it there; the hand-over's numbers, or ``ArmError`` where they
    exceed ``settings``' tolerances. ``rcm_distance(q)`` gives D [m] at q (or None)."""
    state = plant.receive()
    start, t_start = plant.q.copy(), state.time.to_sec()
    delta = q0 - start
    duration = max(SHORTEST, 1.875 * float(np.max(np.abs(delta))) / settings.speed)
    K, D = np.asarray(settings.stiffness), np.asarray(settings.damping)
    Ki, integral, bound = np.asarray(settings.integral), np.zeros_like(q0), settings.integral_bound
    t = previous = 0.0  # [s] since the motion started, by the robot's clock
    while True:
        s, ds = _min_jerk(min(t / duration, 1.0))
        q_d, v_d = start + s * delta, (ds / duration) * delta if t < duration else 0.0 * delta
        error = q_d - plant.q
        if t >= duration:  # (holding: the integral takes out the dry friction)
            integral = np.clip(integral + Ki * error * (t - previous), -bound, bound)
        plant.send(K * error + D * (v_d - plant.v) + integral)
        if t >= duration + settings.hold:
            break
        previous, state = t, plant.receive()
        t = state.time.to_sec() - t_start
    joint_error = float(np.max(np.abs(plant.q - q0)))
    handover = HandOver(t, joint_error, rcm_distance(plant.q))
    _check(handover, settings)
    return handover


def _check(handover: HandOver, settings: Approach) -> None:
    far = handover.joint_error > settings.joint_tolerance
    d = handover.rcm_distance
    if far or (d is not None and d > settings.rcm_tolerance):
        raise ArmError(
            f"the hand-over is refused: after the motion to the start posture the arm is "
            f"{math.degrees(handover.joint_error):.3f} deg from it (tolerance "
            f"{math.degrees(settings.joint_tolerance):g} deg)"
            + ("" if d is None else f" and the shaft {d * 1e3:.3f} mm from the trocar "
               f"(tolerance {settings.rcm_tolerance * 1e3:g} mm)")
        )  # fmt: skip


def _min_jerk(x: float) -> tuple[float, float]:
    """The minimum-jerk profile s(x) = 10x³ − 15x⁴ + 6x⁵ and ds/dx, x in [0, 1]."""
    return x**3 * (10 - 15 * x + 6 * x * x), 30 * x * x * (1 - x) ** 2
