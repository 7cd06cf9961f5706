"""Reference trajectories for Cartesian tasks: a constant point, or a minimum-jerk line.

A reference is called with the time t [s] and returns a ``Target`` (x_d, ẋ_d, ẍ_d) [m, m/s, m/s²].
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, PlainValidator, model_validator

from hqp.schema import Strict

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


PointOrInitial = Annotated[Any, PlainValidator(_parse_point)]


class ConstantPoint(Strict):
    """Hold a point [m] in W. ``point: initial`` holds where the frame is at q0."""

    type: Literal["constant"]
    point: PointOrInitial


class MinimumJerkLine(Strict):
    """A straight line from ``start`` to ``goal`` [m] with the minimum-jerk time law
    s(τ) = 10τ³ − 15τ⁴ + 6τ⁵, τ = (t − t_start)/(t_end − t_start), held at ``start`` before
    ``t_start`` and at ``goal`` after ``t_end``. ``start: initial`` starts where the frame is at q0.
    """

    type: Literal["min_jerk_line"]
    start: PointOrInitial
    goal: Point
    t_start: Annotated[float, Field(ge=0.0, allow_inf_nan=False)] = 0.0
    t_end: Annotated[float, Field(gt=0.0, allow_inf_nan=False)]

    @model_validator(mode="after")
    def _ordered(self):
        if self.t_end <= self.t_start:
            raise ValueError(f"t_end ({self.t_end}) must be after t_start ({self.t_start})")
        return self


ReferenceConfig = Annotated[ConstantPoint | MinimumJerkLine, Field(discriminator="type")]


class PointReference:
    """x_d(t), ẋ_d(t), ẍ_d(t) [m, m/s, m/s²] of a validated reference config.

    Before ``t_start`` and after ``t_end`` the reference is constant: those two values are
    computed once, by the same formula, and returned as read-only arrays (the controller asks
    every tick, mostly while the reference holds).
    """

    def __init__(self, config: ConstantPoint | MinimumJerkLine, initial_point: np.ndarray) -> None:
        def resolve(p):
            return np.array(initial_point if p == "initial" else p, dtype=float)

        if isinstance(config, ConstantPoint):
            self.start = self.goal = resolve(config.point)
            self.t_start, self.t_end = 0.0, 1.0
        else:
            self.start, self.goal = resolve(config.start), np.array(config.goal, dtype=float)
            self.t_start, self.t_end = config.t_start, config.t_end
        self._delta = self.goal - self.start
        self._held = {tau: _read_only(self._at(tau)) for tau in (0.0, 1.0)}

    def __call__(self, t: float) -> Target:
        tau = min(max((t - self.t_start) / (self.t_end - self.t_start), 0.0), 1.0)
        held = self._held.get(tau)
        return held if held is not None else self._at(tau)

    def _at(self, tau: float) -> Target:
        """The reference at normalised time tau ∈ [0, 1]."""
        T = self.t_end - self.t_start
        s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
        ds = 30.0 * tau**2 * (1.0 - tau) ** 2 / T
        dds = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * tau**2) / T**2
        delta = self._delta
        return Target(self.start + s * delta, ds * delta, dds * delta)


def _read_only(target: Target) -> Target:
    for a in target:
        if a is not None:
            a.flags.writeable = False
    return target
