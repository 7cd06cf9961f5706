"""Joint position and velocity limits as bounds on the joint acceleration of the next step.

The controller commands a torque held over one control period δt (zero-order hold), so over
that step the joint acceleration a = q̈ is (nearly) constant and

    q⁺ = q + δt q̇ + ½ δt² a,      q̇⁺ = q̇ + δt a.

Three upper bounds on a, per joint (Del Prete, "Joint position and velocity bounds in
discrete-time acceleration/torque control of robot manipulators", IEEE RA-L 3(1), 2018):

- position: q⁺ ≤ q_max                      a ≤ 2 (q_max − q − δt q̇) / δt²
- velocity: q̇⁺ ≤ v_max                      a ≤ (v_max − q̇) / δt
- viability: from (q⁺, q̇⁺) the joint can still stop before q_max when it decelerates at A
  (the deceleration it is assumed to have), q̇⁺² ≤ 2 A (q_max − q⁺). In a this is
  δt² a² + (2 δt q̇ + A δt²) a + q̇² − 2 A (q_max − q − δt q̇) ≤ 0, whose larger root is

      a ≤ (−(2 δt q̇ + A δt²) + √Δ) / (2 δt²),   Δ = A² δt⁴ − 4 A δt³ q̇ + 8 A δt² (q_max − q)

  (Δ < 0: the joint can no longer stop in time; the bound is then −A, full braking).

The position bound alone is not enough at 1 kHz: it lets a joint arrive at its limit with a
speed it cannot shed in one step, after which no acceleration keeps it in range. The viability
bound looks ahead over the whole stop, so a state that satisfies it can always be kept in range
with decelerations up to A. The lower bounds are the same with the signs mirrored.

Where a state is already out of range (a soft stop in the simulator, a collision that pushed
the joint) the bounds ask for at most A of braking: each bound is clipped into [−A, A] on the
side that brakes, and a pair that still crosses is replaced by its midpoint, so the interval
is never empty. Margins (``position_margin``, ``velocity_margin``) shrink the ranges first.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hqp.core.errors import SolverError


@dataclass(frozen=True)
class JointLimits:
    """The ranges the hierarchy keeps, and the step they are kept over.

    Attributes:
        q_lower, q_upper: (n,) joint range [rad], margins already applied.
        velocity: (n,) |q̇| limit [rad/s], margin already applied.
        deceleration: (n,) A, the deceleration [rad/s²] the viability bound assumes a joint
            can always make.
        period: δt, the control period [s].
    """

    q_lower: np.ndarray
    q_upper: np.ndarray
    velocity: np.ndarray
    deceleration: np.ndarray
    period: float

    def __post_init__(self) -> None:
        n = self.q_lower.shape
        shapes = {a.shape for a in (self.q_upper, self.velocity, self.deceleration)}
        if shapes != {n} or len(n) != 1:
            raise SolverError(
                "joint limits need q_lower, q_upper, velocity, deceleration of one size"
            )
        if np.any(self.q_lower >= self.q_upper):
            raise SolverError("joint limits need q_lower < q_upper (are the margins too wide?)")
        if np.any(self.velocity <= 0.0) or np.any(self.deceleration <= 0.0):
            raise SolverError("joint limits need velocity and deceleration limits > 0")
        if not self.period > 0.0:
            raise SolverError(f"joint limits need a control period > 0 s, got {self.period}")

    def acceleration_bounds(self, q: np.ndarray, qdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) [rad/s²] on q̈ over the next step from q [rad], qdot [rad/s]; see the
        module docstring. lower ≤ upper always."""
        upper = _upper_bound(q, qdot, self.q_upper, self.velocity, self.deceleration, self.period)
        lower = -_upper_bound(
            -q, -qdot, -self.q_lower, self.velocity, self.deceleration, self.period
        )
        A = self.deceleration
        upper = np.maximum(upper, -A)  # beyond a limit: ask for full braking, not more
        lower = np.minimum(lower, A)
        crossed = lower > upper
        if np.any(crossed):
            middle = 0.5 * (lower + upper)
            lower, upper = np.where(crossed, middle, lower), np.where(crossed, middle, upper)
        return lower, upper


def _upper_bound(q, qdot, q_max, v_max, A, dt):
    """The smallest of the position, velocity and viability upper bounds [rad/s²]."""
    position = 2.0 * (q_max - q - dt * qdot) / dt**2
    velocity = (v_max - qdot) / dt
    discriminant = A**2 * dt**4 - 4.0 * A * dt**3 * qdot + 8.0 * A * dt**2 * (q_max - q)
    root = np.sqrt(np.maximum(discriminant, 0.0))
    viability = np.where(
        discriminant >= 0.0, (-(2.0 * dt * qdot + A * dt**2) + root) / (2.0 * dt**2), -A
    )
    return np.minimum(np.minimum(position, velocity), viability)
