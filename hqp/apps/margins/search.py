"""What ``hqp margins`` searches: its options and criteria (``MarginOptions``, ``passes``) and
the bisection of one quantity (``Search``)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from hqp.core.errors import HqpError
from hqp.sim.link import max_packet_loss

#: the searches, in the order they are reported: (key, quantity, unit)
SEARCHES = (
    ("command_latency", "command latency", "periods"),
    ("packet_loss", "packet loss", "fraction"),
    ("payload_error_positive", "payload mass error, heavier", "kg"),
    ("payload_error_negative", "payload mass error, lighter", "kg"),
)


class MarginError(HqpError):
    """Margins that cannot be measured as asked: a bad criterion, range or tolerance."""


@dataclass(frozen=True)
class MarginOptions:
    """What ``measure_margins`` measures and how (the options of ``hqp margins``).

    Attributes:
        d_max_m: [m] the bound on D max of a run that passes.
        tip_error_m: [m] the bound on the tool tip's error max of a run that passes.
        latency_max: [control periods] the end of the latency's range.
        loss_max: the end of the packet loss's range, at most ``max_packet_loss(burst)``; None
            (the default): that (a burst after every delivered packet).
        loss_tolerance: the packet loss's bisection stops within this (absolute).
        payload_max_kg: [kg] the end of the payload error's range, either sign (a lighter plant
            payload stops at none).
        payload_tolerance_kg: [kg] the payload error's bisection stops within this.
        burst: the longest burst of lost packets (``simulation.link.max_burst``).
        seed: the losses' seed (``simulation.link.seed``).
        points: values each search evaluates a round (1: plain bisection).
    """

    d_max_m: float = 1e-3
    tip_error_m: float = 2e-3
    latency_max: int = 20
    loss_max: float | None = None
    loss_tolerance: float = 1e-3
    payload_max_kg: float = 5.0
    payload_tolerance_kg: float = 0.01
    burst: int = 3
    seed: int = 0
    points: int = 1

    def __post_init__(self) -> None:
        for name in ("d_max_m", "tip_error_m", "loss_max", "loss_tolerance", "payload_max_kg",
                     "payload_tolerance_kg"):  # fmt: skip
            value = getattr(self, name)
            if value is None and name == "loss_max":
                continue
            if not (math.isfinite(value) and value > 0.0):
                raise MarginError(f"{_option(name)} must be a finite number > 0, got {value:g}")
        for name, least in (("latency_max", 1), ("burst", 1), ("points", 1), ("seed", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise MarginError(f"{_option(name)} must be a whole number >= {least}, got {value}")
        most = max_packet_loss(self.burst)
        if self.loss_max is not None and self.loss_max > most:
            raise MarginError(
                f"--loss-max {self.loss_max:g} is beyond what bursts of up to {self.burst} lost "
                f"packets can give (a delivered packet between two bursts): at most {most:.4g}"
            )

    @property
    def loss_range_end(self) -> float:
        """The end of the packet loss's range (``loss_max``, else the most the bursts give)."""
        return max_packet_loss(self.burst) if self.loss_max is None else self.loss_max


def _option(name: str) -> str:
    """The command-line option of a ``MarginOptions`` field."""
    return {
        "d_max_m": "--d-max-mm", "tip_error_m": "--tip-error-mm",
        "payload_max_kg": "--payload-max", "payload_tolerance_kg": "--payload-tol",
        "loss_tolerance": "--loss-tol",
    }.get(name, "--" + name.replace("_", "-"))  # fmt: skip


# -- one evaluated point ----------------------------------------------------------------------
def passes(row: dict, options: MarginOptions) -> bool:
    """Whether a run's row (``hqp.apps.sweep.run_variant``'s) meets the criteria: completed, D max
    within ``d_max_m`` (where the scenario has a trocar) and the tip error within
    ``tip_error_m`` (where it has a tool-tip reference)."""
    if not row.get("stable") or row.get("error"):
        return False
    D, tip = row.get("rcm_distance_max_m"), row.get("tooltip_error_max_m")
    return (D is None or D <= options.d_max_m) and (tip is None or tip <= options.tip_error_m)


# -- the bisection ----------------------------------------------------------------------------
@dataclass
class Search:
    """The bisection of one quantity over [``start``, ``end``] (``sign`` −1: the values are
    −x for x in that range, a lighter payload), ``start`` known to pass (the nominal run).

    ``propose`` gives the next round's values (none once ``done``), ``record`` takes what they
    gave. ``integer``: whole values (the latency), done when the bracket is one apart."""

    key: str
    start: float
    end: float
    tolerance: float
    integer: bool = False
    sign: float = 1.0
    points: list[tuple[float, bool]] = field(default_factory=list)  # (magnitude, passed)
    passing: float = 0.0  # the largest magnitude known to pass (below ``failing``)
    failing: float | None = None  # the smallest known to fail; None: not yet found
    done: bool = False
    beyond_range: bool = False
    reason: str | None = None  # why there is no margin (None: there is one)

    def __post_init__(self) -> None:
        self.passing = self.start

    def propose(self, k: int) -> list[float]:
        """The values (signed) the next round evaluates: the range's end first, then ``k``
        values evenly inside the bracket (distinct integers for an integer search)."""
        if self.done:
            return []
        if self.failing is None:
            return [self.sign * self.end]
        lo, hi = self.passing, self.failing
        inside = [lo + (hi - lo) * (i + 1) / (k + 1) for i in range(k)]
        if self.integer:
            inside = sorted({round(x) for x in inside} - {int(lo), int(hi)})
            inside = [x for x in inside if lo < x < hi] or [int((lo + hi) // 2)]
        return [self.sign * x for x in inside]

    def record(self, results: Sequence[tuple[float, bool]]) -> None:
        """Take a round's (signed value, passed); narrow the bracket, decide whether done."""
        for value, ok in results:
            self.points.append((abs(value), ok))
        if self.failing is None:  # (the range's end was evaluated)
            end_ok = next(ok for value, ok in results if abs(value) == self.end)
            if end_ok:
                self.passing, self.beyond_range, self.done = self.end, True, True
                return
            self.failing = self.end
        for value, ok in sorted((abs(v), ok) for v, ok in results):
            if not ok and value < self.failing:
                self.failing = value
        below = [value for value, ok in self.points if ok and value < self.failing]
        self.passing = max([self.start, *below])
        width = self.failing - self.passing
        self.done = width <= (1 if self.integer else self.tolerance)

    def finish(self, reason: str) -> None:
        """End the search without a margin (``reason``: why)."""
        self.done, self.reason = True, reason

    @property
    def margin(self) -> float | None:
        """The largest magnitude seen to pass below the smallest seen to fail (None: no
        margin, ``reason`` says why)."""
        return None if self.reason is not None else self.passing

    def contradictions(self) -> list[dict]:
        """The evaluated pairs that contradict monotonic failure: a pass above a failure."""
        fails = [value for value, ok in self.points if not ok]
        return [
            {"failed": f, "passed": value}
            for value, ok in sorted(set(self.points))
            if ok
            for f in sorted(set(fails))
            if f < value
        ]

    def record_json(self, unit: str) -> dict:
        """What ``margins.json`` holds of the search (its points in evaluation order)."""
        contradictions = self.contradictions()
        return {
            "range": [self.sign * self.start + 0.0, self.sign * self.end + 0.0],
            "unit": unit,
            "tolerance": 1 if self.integer else self.tolerance,
            "margin": None if self.margin is None else self.sign * self.margin,
            "beyond_range": self.beyond_range,
            "smallest_failing": None if self.failing is None else self.sign * self.failing,
            "reason": self.reason,
            "monotonic": not contradictions,
            "contradictions": contradictions,
        }
