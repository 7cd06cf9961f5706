"""Reference trajectories for Cartesian tasks: a constant point, a minimum-jerk line or path
through waypoints, a circle, and a sequence of these.

A reference is called with the time t [s] and returns a ``Target`` (x_d, ẋ_d, ẍ_d) [m, m/s, m/s²]
in W; ``PointReference`` builds it from its validated configuration.
"""

from __future__ import annotations

import itertools
import math
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, PlainValidator, WithJsonSchema, model_validator

from hqp.core.schema import Strict

from .base import Target

Point = Annotated[
    list[Annotated[float, Field(allow_inf_nan=False)]], Field(min_length=3, max_length=3)
]


def _parse_point(value: Any) -> list[float] | str:
    if value == "initial":
        return value
    if (
        isinstance(value, list)
        and len(value) == 3
        and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
            for x in value
        )
    ):
        return [float(x) for x in value]
    raise ValueError(
        f"expected a point [x, y, z] in m or 'initial' (where the frame is at q0); got {value!r}"
    )


#: a point or ``initial``, for the scenario file's JSON Schema (``hqp schema``)
_POINT_OR_INITIAL_JSON_SCHEMA = {
    "description": "a point [x, y, z] in m, or 'initial' (where the frame is at q0)",
    "anyOf": [
        {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3},
        {"const": "initial"},
    ],
}
PointOrInitial = Annotated[
    Any, PlainValidator(_parse_point), WithJsonSchema(_POINT_OR_INITIAL_JSON_SCHEMA)
]


class ConstantPoint(Strict):
    """Hold a point [m] in W. ``point: initial`` holds where the frame is at q0."""

    type: Literal["constant"]
    point: PointOrInitial  # [m] in W, or ``initial``: where the frame is at q0


class MinimumJerkLine(Strict):
    """A straight line from ``start`` to ``goal`` [m] with the minimum-jerk time law
    s(τ) = 10τ³ − 15τ⁴ + 6τ⁵, τ = (t − t_start)/(t_end − t_start), held at ``start`` before
    ``t_start`` and at ``goal`` after ``t_end``. ``start: initial`` starts where the frame is at q0.
    """

    type: Literal["min_jerk_line"]
    start: PointOrInitial  # [m] in W, or ``initial``
    goal: Point  # [m] in W
    # [s] when the motion starts
    t_start: Annotated[float, Field(ge=0.0, allow_inf_nan=False)] = 0.0
    t_end: Annotated[float, Field(gt=0.0, allow_inf_nan=False)]  # [s] when it ends

    @model_validator(mode="after")
    def _ordered(self):
        if self.t_end <= self.t_start:
            raise ValueError(f"t_end ({self.t_end}) must be after t_start ({self.t_start})")
        return self


def _after(times: list[float], what: str) -> None:
    if any(b <= a for a, b in itertools.pairwise(times)):
        raise ValueError(f"{what} must increase, got {times}")


class MinimumJerkWaypoints(Strict):
    """A path through ``points`` [m], reached at ``times`` [s], with the minimum-jerk time law
    on each leg (at rest at every waypoint); held at the first point before the first time and
    at the last after the last. The first point may be ``initial``."""

    type: Literal["min_jerk_waypoints"]
    # [m] in W; the first may be ``initial``
    points: Annotated[list[PointOrInitial], Field(min_length=2)]
    # [s] when each point is reached, increasing
    times: Annotated[
        list[Annotated[float, Field(ge=0.0, allow_inf_nan=False)]], Field(min_length=2)
    ]

    @model_validator(mode="after")
    def _consistent(self):
        if len(self.points) != len(self.times):
            raise ValueError(f"{len(self.points)} points but {len(self.times)} times")
        if any(p == "initial" for p in self.points[1:]):
            raise ValueError("only the first point may be 'initial'")
        _after(self.times, "times")
        return self


class Circle(Strict):
    """A circle of ``radius`` [m] about ``centre`` [m] in the plane normal to ``normal``, one turn
    per ``period`` [s] from ``t_start`` to ``t_end`` [s], starting at the angle ``phase_deg``
    from e₁ (the projection of W's x axis on the plane, or of y where x is normal to it),
    counter-clockwise about the normal. The angular speed rises from 0 over ``ramp`` [s] and
    falls back to 0 before ``t_end`` (minimum-jerk profile), so the reference starts and stops
    at rest; it holds its start and end points outside the window."""

    type: Literal["circle"]
    centre: Point  # [m] in W
    radius: Annotated[float, Field(gt=0.0, allow_inf_nan=False)]  # [m]
    normal: Point  # the circle's plane's normal (need not be unit length)
    period: Annotated[float, Field(gt=0.0, allow_inf_nan=False)]  # [s] one turn
    # [s] when the motion starts
    t_start: Annotated[float, Field(ge=0.0, allow_inf_nan=False)] = 0.0
    t_end: Annotated[float, Field(gt=0.0, allow_inf_nan=False)]  # [s] when it ends
    # [deg] the starting angle from e₁
    phase_deg: Annotated[float, Field(allow_inf_nan=False)] = 0.0
    # [s] the angular speed rises from 0 over this, and falls back to 0 before t_end
    ramp: Annotated[float, Field(ge=0.0, allow_inf_nan=False)] = 0.5

    @model_validator(mode="after")
    def _valid(self):
        if self.t_end <= self.t_start:
            raise ValueError(f"t_end ({self.t_end}) must be after t_start ({self.t_start})")
        if float(np.linalg.norm(self.normal)) < 1e-9:
            raise ValueError("normal must be a non-zero vector")
        return self


Segment = Annotated[
    ConstantPoint | MinimumJerkLine | MinimumJerkWaypoints | Circle, Field(discriminator="type")
]


class Sequence(Strict):
    """Segments one after the other: at time t the reference is that of the last segment that
    has started (``t_start``, or the first of ``times``; a constant point starts at 0), before
    any the first one's. Each segment should start where the one before ends."""

    type: Literal["sequence"]
    segments: Annotated[list[Segment], Field(min_length=1)]  # the references one after the other


ReferenceConfig = Annotated[
    ConstantPoint | MinimumJerkLine | MinimumJerkWaypoints | Circle | Sequence,
    Field(discriminator="type"),
]

#: the ``type`` tags of the reference configurations (for error messages' key paths)
REFERENCE_TYPES = ("constant", "min_jerk_line", "min_jerk_waypoints", "circle", "sequence")


#: one leg of a point reference as the compiled tick builds it: its kind ("line", "circle")
#: and the arguments of ``hqp._core``'s function of that name
Leg = tuple[str, tuple[Any, ...]]


def _min_jerk(tau: float, T: float) -> tuple[float, float, float]:
    """s(τ), ds/dt, d²s/dt² of the minimum-jerk law s = 10τ³ − 15τ⁴ + 6τ⁵ over a duration T."""
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    ds = 30.0 * tau**2 * (1.0 - tau) ** 2 / T
    dds = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * tau**2) / T**2
    return s, ds, dds


class _Line:
    """start → goal over [t_start, t_end] with the minimum-jerk law; held outside."""

    def __init__(self, start: np.ndarray, goal: np.ndarray, t_start: float, t_end: float) -> None:
        self.start, self.goal, self.t_start, self.t_end = start, goal, t_start, t_end
        self._delta = goal - start
        self._held = {tau: _read_only(self._at(tau)) for tau in (0.0, 1.0)}

    def __call__(self, t: float) -> Target:
        tau = min(max((t - self.t_start) / (self.t_end - self.t_start), 0.0), 1.0)
        held = self._held.get(tau)
        return held if held is not None else self._at(tau)

    def compiled_legs(self) -> list[Leg]:
        return [("line", (self.start, self.goal, self.t_start, self.t_end))]

    def _at(self, tau: float) -> Target:
        s, ds, dds = _min_jerk(tau, self.t_end - self.t_start)
        delta = self._delta
        return Target(self.start + s * delta, ds * delta, dds * delta)


class _Waypoints:
    def __init__(self, points: list[np.ndarray], times: list[float]) -> None:
        self.t_start = times[0]
        self.legs = [
            _Line(a, b, t0, t1)
            for a, b, t0, t1 in zip(points, points[1:], times, times[1:], strict=False)
        ]

    def __call__(self, t: float) -> Target:
        leg = next((leg for leg in self.legs if t < leg.t_end), self.legs[-1])
        return leg(t)

    def compiled_legs(self) -> list[Leg]:
        return [leg for line in self.legs for leg in line.compiled_legs()]


def _ramp_integral(tau: float) -> float:
    """∫₀^τ s(x) dx for the minimum-jerk step s clamped to [0, 1] outside [0, 1]."""
    if tau <= 0.0:
        return 0.0
    if tau >= 1.0:
        return tau - 0.5
    return tau**4 * (2.5 - 3.0 * tau + tau**2)


def _ramp(tau: float) -> tuple[float, float]:
    """s(τ) and ds/dτ of the minimum-jerk step, clamped to 0 before and 1 after [0, 1]."""
    if tau <= 0.0:
        return 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2), 30.0 * tau**2 * (1.0 - tau) ** 2


def circle_basis(normal: Any) -> tuple[np.ndarray, np.ndarray]:
    """(e₁, e₂) of a circle's plane: e₁ the projection of W's x axis on it (y where x is normal
    to it), e₂ = n × e₁."""
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    axis = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = axis - (axis @ n) * n
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(n, e1)


def circle_start(config: Circle) -> np.ndarray:
    """The circle's point at its start (angle ``phase_deg``) [m]."""
    e1, e2 = circle_basis(config.normal)
    phase = np.deg2rad(config.phase_deg)
    return np.asarray(config.centre, dtype=float) + config.radius * (
        np.cos(phase) * e1 + np.sin(phase) * e2
    )


class _Circle:
    """θ(t) = ω₀ ∫ w, w the angular-speed profile (ramps up over ``ramp``, down before the end);
    x = c + r (cos(φ+θ) e₁ + sin(φ+θ) e₂)."""

    def __init__(self, config: Circle) -> None:
        self.e1, self.e2 = circle_basis(config.normal)
        self.centre = np.asarray(config.centre, dtype=float)
        self.radius, self.phase = config.radius, np.deg2rad(config.phase_deg)
        self.t_start, self.t_end = config.t_start, config.t_end
        self.omega = 2.0 * np.pi / config.period  # [rad/s] at full speed
        self.ramp = min(config.ramp, 0.5 * (config.t_end - config.t_start))

    def __call__(self, t: float) -> Target:
        T, r = self.t_end - self.t_start, self.ramp
        t_rel = min(max(t - self.t_start, 0.0), T)
        if r > 0.0:
            up, down = t_rel / r, (t_rel - T + r) / r
            theta = self.omega * r * (_ramp_integral(up) - _ramp_integral(down))
            (w_up, dw_up), (w_down, dw_down) = _ramp(up), _ramp(down)
            omega = self.omega * (w_up - w_down)
            alpha = self.omega * (dw_up - dw_down) / r
        else:
            theta, omega, alpha = self.omega * t_rel, self.omega, 0.0
        angle = self.phase + theta
        radial = np.cos(angle) * self.e1 + np.sin(angle) * self.e2
        tangent = -np.sin(angle) * self.e1 + np.cos(angle) * self.e2
        R = self.radius
        return Target(
            self.centre + R * radial,
            R * omega * tangent,
            R * alpha * tangent - R * omega**2 * radial,
        )

    def compiled_legs(self) -> list[Leg]:
        arguments = (self.e1, self.e2, self.centre, self.radius, float(self.phase))
        return [("circle", (*arguments, self.t_start, self.t_end, float(self.omega), self.ramp))]


#: a part of a point reference: a segment of a sequence, or a whole reference
_Part = _Line | _Waypoints | _Circle


class _Sequence:
    def __init__(self, parts: list[tuple[float, _Part]]) -> None:
        self.parts = parts

    def __call__(self, t: float) -> Target:
        current = self.parts[0][1]
        for start, part in self.parts:
            if t >= start:
                current = part
        return current(t)


def _build(config: Any, initial: np.ndarray) -> tuple[float, _Part | _Sequence]:
    """(start time, the reference) of a validated reference configuration."""
    if isinstance(config, Sequence):
        return _sequence(config, initial)
    return _build_part(config, initial)


def _sequence(config: Sequence, initial: np.ndarray) -> tuple[float, _Sequence]:
    parts = [_build_part(segment, initial) for segment in config.segments]
    return parts[0][0], _Sequence(parts)


def _build_part(config: Any, initial: np.ndarray) -> tuple[float, _Part]:
    """(start time, the reference) of a reference that is not a sequence."""

    def resolve(p: Any) -> np.ndarray:
        return np.array(initial if p == "initial" else p, dtype=float)

    if isinstance(config, ConstantPoint):
        point = resolve(config.point)
        return 0.0, _Line(point, point, 0.0, 1.0)
    if isinstance(config, MinimumJerkLine):
        line = _Line(
            resolve(config.start), np.array(config.goal, float), config.t_start, config.t_end
        )
        return config.t_start, line
    if isinstance(config, MinimumJerkWaypoints):
        return config.times[0], _Waypoints([resolve(p) for p in config.points], config.times)
    return config.t_start, _Circle(config)


class PointReference:
    """x_d(t), ẋ_d(t), ẍ_d(t) [m, m/s, m/s²] of a validated reference config; ``initial_point``
    is where the frame is at q0 (for ``initial`` points). A held value is computed once and
    returned as read-only arrays (the controller asks every tick, mostly while it holds)."""

    def __init__(self, config: Any, initial_point: np.ndarray) -> None:
        self._reference = _build(config, np.asarray(initial_point, dtype=float))[1]

    def __call__(self, t: float) -> Target:
        return self._reference(t)

    def compiled_parts(self) -> list[tuple[float, list[Leg]]]:
        """The reference as the compiled tick's ``PointReference`` holds it: its parts (a
        sequence's segments, else the one part, which then holds from any time) as (start time
        [s], legs), a leg being ("line", (start, goal, t_start, t_end)) or ("circle", (e₁, e₂,
        centre, radius, phase, t_start, t_end, ω, ramp)) in the units of ``_Line``, ``_Circle``."""
        built = self._reference
        if isinstance(built, _Sequence):
            return [(float(start), part.compiled_legs()) for start, part in built.parts]
        return [(0.0, built.compiled_legs())]


def _read_only(target: Target) -> Target:
    for a in target:
        if a is not None:
            a.flags.writeable = False
    return target
