"""The plant protocol: what the run loop (``hqp.sim.loop``) needs of whatever it drives.

One control period, as the loop sees it::

    plant.fault()          # None, or why the plant cannot go on (the run's stop reason)
    plant.read(reading)    # the state measured at the start of the period, and its time
    tau_c = controller.compute(reading.t, reading.q, reading.qdot, ...)
    plant.apply(tau_c)     # the torque to hold over the period
    plant.advance()        # the period passes: a simulator steps, a real arm returns at once

The plant keeps the clock: ``read`` gives the time of its reading (the simulator's
``k · control_period``; a real arm's own time since its first reading), and the loop never
assumes that it can step the world itself: ``advance`` is where a simulator integrates, while a
real arm's ``advance`` does nothing and its next ``read`` waits for the robot's next cycle.
``apply`` is the torque the drives hold, as the controller computed it (τ_c = τ + ĥ, gravity
included): a robot that adds gravity itself gets it subtracted by its own plant, which also
limits the torque rate where the robot asks for that. ``facts`` are what the plant knows of
itself for the run's summary (a simulator's friction and payload; a robot's serial number).

The MuJoCo plant (``hqp.sim.mujoco_plant.MujocoPlant``) is one implementation; the fieldbus
model (``hqp.sim.link``: latency, loss, noise) sits in the loop between the plant and the
controller, since the log keeps the plant's own readings beside what the controller saw.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

__all__ = ["Measurement", "Plant"]


@dataclass
class Measurement:
    """One reading of a plant, written in place by ``Plant.read`` (the loop points the arrays
    at its log's rows before each reading, so that a tick allocates nothing).

    Attributes:
        t: the plant's time of the reading [s], 0 at the first.
        q: (n,) joint positions [rad].
        qdot: (n,) joint velocities [rad/s].
        tau_ext: (n,) the external joint torque the plant measures [N m] (zeros: no contact).
        points: (2, 3) the flange's and the tool tip's positions [m] (W), as the plant has them
            (NaN where it cannot tell): the RCM distance and the tip error of the log.
    """

    t: float
    q: np.ndarray
    qdot: np.ndarray
    tau_ext: np.ndarray
    points: np.ndarray


class Plant(Protocol):
    """What the run loop drives: a simulator or a real arm (see the module's docstring)."""

    @property
    def held(self) -> np.ndarray | None:
        """Where the torque the drives hold over a period differs from the ``tau_c`` given to
        ``apply`` (a real arm's torque-rate limit), the (n,) torque held after the last
        ``apply`` [N m], in τ_c's convention (gravity included); the loop logs it as
        ``tau_applied`` and reports it to an observer that integrates the applied torque.
        None: the drives hold τ_c as given (a simulator)."""
        ...

    def fault(self) -> str | None:
        """Why the plant cannot go on, as the run's stop reason with its time (e.g. "diverged
        at t = 0.021 s: ..."), or None. Asked before each reading and after the last period."""
        ...

    def read(self, into: Measurement) -> None:
        """Write the state at the start of the current period, and its time, into ``into``
        (a real arm waits here for its next cycle)."""
        ...

    def apply(self, tau_c: np.ndarray) -> None:
        """Hold the joint torque ``tau_c`` (n,) [N m] over the current period."""
        ...

    def advance(self) -> None:
        """Let the current period pass (a simulator steps; a real arm returns at once)."""
        ...

    def facts(self) -> dict:
        """What the plant adds to the run's summary (JSON values), e.g. its friction."""
        ...

    def close(self) -> None:
        """The run is over, however it ended (a real arm stops cleanly here)."""
        ...
