"""The fieldbus between the controller and the drives (``simulation.link``): latencies and lost
command packets, in whole control periods; and the noise on the measurements the controller
receives (``simulation.noise``).

A torque-controlled arm is commanded over a fieldbus at the control rate (1 kHz): the torque
arrives a cycle or two late, the measurements are a cycle or two old, and packets get lost,
the drive then holding the last torque it received. The run loop (``hqp.sim.run``) asks this
module, once per run, which tick's command acts at each tick (``Fieldbus.source``) and which
tick's measurement the controller sees (``Fieldbus.seen``):

- **Command latency** d: the torque computed at tick k acts over the hold of tick k + d; over
  ticks 0 … d − 1 the drives hold the tick-0 command (as if the loop had run at the initial state
  before t = 0): the arriving command at tick k is that of tick max(k − d, 0).
- **Measurement latency** m: the controller at tick k sees the plant's (q, q̇, τ_ext) of tick
  max(k − m, 0) (measurement noise, ``simulation.noise``, is added to what it sees).
- **Packet loss**: lost packets come in bursts of L ~ U{1, …, B} packets (B = ``max_burst``),
  with at least one delivered packet between two bursts: after each delivered packet a burst
  starts with probability s, so that the delivered runs G are geometric (P(G = g) =
  (1 − s)^(g−1) s, g ≥ 1) and the long-run lost fraction is f = E[L] / (E[L] + 1/s),
  E[L] = (1 + B)/2; hence s = f / ((1 − f) E[L]), which a probability can be only for
  f ≤ E[L] / (1 + E[L]) (``max_packet_loss``: 1/2 for B = 1, 2/3 for B = 3). Tick 0's packet is
  always delivered. The draws come from ``numpy.random.default_rng(seed)``, ``LOSS_CHUNK``
  bursts at a time, so that a shorter run's losses are the first ticks of a longer one's.
- **Both**: the packet lost at tick k is the one that would have arrived then (the command of
  tick k − d); the drive holds the command of the last packet it received.

Units: ticks (control periods) throughout; the loop turns them into seconds.

The model sits in the loop, between the plant (``hqp.sim.plant``) and the controller, not inside
a plant: the log keeps what the plant measured and what the drives held at each tick, which is
what the delayed and lost packets are taken from, beside what the controller saw. A real arm's
fieldbus is real: its run has neither model (``Fieldbus.active`` False, no noise).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from hqp.config.scenario import max_packet_loss, mean_burst

if TYPE_CHECKING:
    from hqp.config.scenario import LinkConfig, NoiseConfig

__all__ = [
    "LOSS_CHUNK",
    "Fieldbus",
    "MeasurementNoise",
    "burst_start_probability",
    "command_sources",
    "lost_packets",
    "max_packet_loss",
    "mean_burst",
]

#: bursts drawn at a time (the gaps before them, then their lengths): a fixed number, so that the
#: loss pattern of a seed does not depend on the run's length
LOSS_CHUNK = 4096


def burst_start_probability(loss: float, max_burst: int) -> float:
    """s, the probability that a burst starts after a delivered packet, for the long-run lost
    fraction ``loss`` (at most ``max_packet_loss(max_burst)``)."""
    return loss / ((1.0 - loss) * mean_burst(max_burst))


def lost_packets(loss: float, max_burst: int, seed: int, ticks: int) -> np.ndarray:
    """(ticks,) bool: which ticks' command packets are lost (see the module's docstring)."""
    lost = np.zeros(ticks, dtype=bool)
    if not loss > 0.0 or ticks == 0:
        return lost
    s = min(burst_start_probability(loss, max_burst), 1.0)
    rng = np.random.default_rng(seed)
    k = 0  # the first tick of the next delivered run
    while k < ticks:
        gaps = rng.geometric(s, LOSS_CHUNK)  # delivered packets before each burst, >= 1
        bursts = rng.integers(1, max_burst + 1, LOSS_CHUNK)
        ends = k + np.cumsum(gaps + bursts)  # (each cycle's end: its burst's last tick + 1)
        starts = ends - bursts
        first = np.repeat(starts, bursts)  # every lost tick: its burst's start + 0 … L − 1
        offset = np.arange(first.size) - np.repeat(np.cumsum(bursts) - bursts, bursts)
        ticks_lost = first + offset
        lost[ticks_lost[ticks_lost < ticks]] = True
        k = int(ends[-1])
    return lost


def command_sources(latency: int, lost: np.ndarray) -> np.ndarray:
    """(ticks,) int: the tick whose command the drives apply at each tick: the one arriving,
    max(k − ``latency``, 0), where the packet is delivered, else the last one received."""
    ticks = lost.size
    arriving = np.maximum(np.arange(ticks) - latency, 0)
    if not lost.any():
        return arriving
    delivered = np.where(lost, -1, np.arange(ticks))
    np.maximum.accumulate(delivered, out=delivered)  # the last delivered tick, -1: none yet
    return np.where(delivered >= 0, arriving[np.maximum(delivered, 0)], 0)


class Fieldbus:
    """The link of one run of ``ticks`` ticks (``LinkConfig``): per tick, the tick whose
    command the drives apply (``source``) and the tick whose measurement the controller sees
    (``seen``), as lists of ints (cheap to index in the loop); ``lost`` per tick.

    ``active`` is False where the link delays and loses nothing: the loop then runs as without
    it (the commands applied as computed, the measurements as measured)."""

    def __init__(self, config: LinkConfig, ticks: int) -> None:
        self.config = config
        self.active = config.active
        self.lost = lost_packets(config.packet_loss, config.max_burst, config.seed, ticks)
        self.source: list[int] = command_sources(config.command_latency, self.lost).tolist()
        m = config.measurement_latency
        self.seen: list[int] = np.maximum(np.arange(ticks) - m, 0).tolist()

    def packets_lost(self, done: int) -> int:
        """How many of the first ``done`` ticks' packets were lost."""
        return int(np.count_nonzero(self.lost[:done]))


class MeasurementNoise:
    """Seeded Gaussian noise on the (q, q̇) the controller receives (``NoiseConfig``; None: no
    noise, ``rng`` None): one draw of n for q [rad], then one of n for q̇ [rad/s], per tick."""

    def __init__(self, noise: NoiseConfig | None) -> None:
        self.rng = None if noise is None else np.random.default_rng(noise.seed)
        self.q_std = 0.0 if noise is None else math.radians(noise.q_std_deg)  # [rad]
        self.v_std = 0.0 if noise is None else math.radians(noise.qdot_std_deg_s)  # [rad/s]

    def __call__(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.rng is None:
            return q, v
        return q + self.rng.normal(0.0, self.q_std, q.size), v + self.rng.normal(
            0.0, self.v_std, v.size
        )
