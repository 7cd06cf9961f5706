"""What a measurement may be before the controller acts on it: the joints' ranges.

A measured q within [q_lower − q_tolerance, q_upper + q_tolerance] [rad], |q̇| within
velocity_factor × the velocity limit [rad/s] and a measured torque within torque_factor × the
joint's rated torque [N m]; anything else is refused (``MeasurementError``) with the first bad
joint's name. Both backends test the same bounds (``hqp.runtime.compiled``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hqp.core.errors import MeasurementError, StateError
from hqp.model.inputs import angle, as_measurement, number

#: [rad] a measured q may lie this far outside the joint's range before the controller refuses
#: it: the plant's joint limits are soft (a joint pressed into its stop passes it; 0.8 deg was
#: measured on A5 in paper.yaml's collision), a real arm's hard stops are a few degrees out.
Q_RANGE_TOLERANCE = float(np.deg2rad(2.0))
#: a measured |q̇| above this many times the data sheet's velocity limit is refused: the drives
#: cannot reach it, so it is a sensor fault or a runaway (``hqp.sim.run`` stops a run at 10x)
VELOCITY_RANGE_FACTOR = 2.0
#: a measured |τ_ext| above this many times the joint's rated torque is refused: a joint-torque
#: sensor is built for about its joint's rating and saturates not far beyond, so a reading ten
#: times over it is a fault, not a contact (and ~1e308 N m would overflow the tick's arithmetic,
#: where each backend may overflow at a different step)
TORQUE_RANGE_FACTOR = 10.0


@dataclass(frozen=True)
class JointRanges:
    """What a measurement may be: q within [q_lower − q_tolerance, q_upper + q_tolerance] [rad]
    and |q̇| ≤ velocity_factor · velocity [rad/s], per joint; a measured external torque
    |τ_ext| ≤ torque_factor · torque [N m] where ``torque`` (the joints' rated torques) is
    given; ``names`` for the messages."""

    names: tuple[str, ...]
    q_lower: np.ndarray
    q_upper: np.ndarray
    velocity: np.ndarray
    q_tolerance: float = Q_RANGE_TOLERANCE
    velocity_factor: float = VELOCITY_RANGE_FACTOR
    torque: np.ndarray | None = None
    torque_factor: float = TORQUE_RANGE_FACTOR
    # the bounds of the fast path, (n,) each, set by __post_init__
    _lo: np.ndarray = field(init=False, repr=False)
    _hi: np.ndarray = field(init=False, repr=False)
    _vmax: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_lo", self.q_lower - self.q_tolerance)
        object.__setattr__(self, "_hi", self.q_upper + self.q_tolerance)
        object.__setattr__(self, "_vmax", self.velocity_factor * self.velocity)

    def check(self, q, qdot) -> tuple[np.ndarray, np.ndarray]:
        """q and qdot as float64 arrays, when they are measurements the controller may act on;
        else ``StateError`` (not real numbers, wrong shape: ``hqp.model.inputs``) or
        ``MeasurementError`` naming the first bad joint."""
        n = len(self.names)
        q, qdot = as_measurement(q, n, "q"), as_measurement(qdot, n, "qdot")
        if (self._lo <= q).all() and (q <= self._hi).all() and (np.abs(qdot) <= self._vmax).all():
            return q, qdot  # the usual tick: everything in range (NaN fails every comparison)
        raise self._refusal(q, qdot)

    @property
    def tau_ext_max(self) -> np.ndarray | None:
        """[N m] (n,) the largest |τ_ext| a measurement may have, or None (no bound)."""
        return None if self.torque is None else self.torque_factor * self.torque

    def check_torque(self, torque: np.ndarray, what: str = "tau_ext") -> None:
        """``MeasurementError`` naming the first joint whose measured torque ``what`` (float64,
        shape (n,), finite: ``tau_ext``, ``tau_applied``) is beyond ``tau_ext_max``."""
        bound = self.tau_ext_max
        if bound is None or (np.abs(torque) <= bound).all():
            return
        j = int(np.argmax(np.abs(torque) > bound))
        raise MeasurementError(
            f"measured {what} of joint {self.names[j]} = {number(torque[j])} N m is over "
            f"{self.torque_factor:g}x its rated torque ({self.torque[j]:g} N m)",  # type: ignore[index]
            what,
            self.names[j],
            float(torque[j]),
        )

    def _refusal(self, q: np.ndarray, qdot: np.ndarray) -> StateError:
        """The error for a measurement (float64, shape (n,)) that failed the fast check of
        ``check``; its message formats any value (``hqp.model.inputs.angle``)."""
        for quantity, x in (("q", q), ("qdot", qdot)):
            bad = ~np.isfinite(x)
            if np.any(bad):
                j = int(np.argmax(bad))
                return MeasurementError(
                    f"non-finite measurement: {quantity} of joint {self.names[j]} = {x[j]}",
                    quantity,
                    self.names[j],
                    float(x[j]),
                )
        tol = self.q_tolerance
        outside = (q < self.q_lower - tol) | (q > self.q_upper + tol)
        if np.any(outside):
            j = int(np.argmax(outside))
            return MeasurementError(
                f"measured q of joint {self.names[j]} = {angle(q[j])} is outside "
                f"its range [{np.rad2deg(self.q_lower[j]):g}, {np.rad2deg(self.q_upper[j]):g}] "
                f"deg by more than {np.rad2deg(tol):g} deg",
                "q",
                self.names[j],
                float(q[j]),
            )
        j = int(np.argmax(np.abs(qdot) > self._vmax))
        return MeasurementError(
            f"measured qdot of joint {self.names[j]} = {angle(qdot[j], 1, 'deg/s')} is "
            f"over {self.velocity_factor:g}x its velocity limit "
            f"({np.rad2deg(self.velocity[j]):.0f} deg/s)",
            "qdot",
            self.names[j],
            float(qdot[j]),
        )
