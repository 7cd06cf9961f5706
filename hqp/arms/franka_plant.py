"""A Franka arm as a plant of the run loop (``hqp.sim.plant.Plant``), through libfranka's own
Python client (pylibfranka) in torque control at the robot's 1 kHz.

One cycle, as the loop drives it::

    read(into)    # ActiveControl.readOnce(): waits for the robot's next state; q, q̇, the
                  # external torque, the robot's time since the hand-over, the flange and the
                  # tip through the controller's model
    apply(tau_c)  # τ_c minus the gravity torque the robot adds itself, within the torque
                  # limits, its change rate-limited (RATE_LIMIT per cycle), ActiveControl.writeOnce
    advance()     # nothing: the robot's next cycle is the next read's wait

The command answered to a state acts from the robot's next cycle on: over the period that
starts at a reading the joints hold the command sent one cycle before, plus the robot's gravity
(``held``: the torque the run logs as applied and the momentum observer integrates). Taking
the command just sent instead made the observer see each change of command as an external
torque one cycle early, and on franka-sim the compensation of that estimate chattered against
the rate limit on most cycles.

The gravity the robot adds is taken as the controller's own gravity torque at the measured q
(its model, its payload: the model check of ``hqp.arms.preflight`` holds it to libfranka's).
A libfranka error (a reflex, a lost connection) or a non-finite state ends the run with one
line (``PlantFault``); ``close`` brings a moving arm to rest (a joint damping, its torque
ramped down) and ends the motion, however the run ended.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hqp.core.errors import ArmError, PlantFault
from hqp.sim.plant import Measurement

__all__ = ["RATE_LIMIT", "FrankaPlant", "StopSettings"]

#: [N m] the largest change of the commanded torque from one cycle to the next: 990 N m/s at
#: 1 kHz, 1 % inside the 1,000 N m/s the robot allows (franka_ros saturates at that rate too;
#: a faster change is refused with
#: ``controller_torque_discontinuity``, and the robot counts the limit itself as beyond it))
RATE_LIMIT = 0.99


@dataclass(frozen=True)
class StopSettings:
    """How ``FrankaPlant.close`` stops a moving arm: τ = −``damping`` q̇ (rate-limited from the
    last command) until every |q̇| is below ``rest_speed`` or ``timeout`` passes."""

    damping: tuple[float, ...] = (20.0, 20.0, 20.0, 20.0, 5.0, 5.0, 2.0)  # [N m s/rad]
    rest_speed: float = math.radians(0.5)  # [rad/s]
    timeout: float = 1.0  # [s]


class FrankaPlant:
    """The plant protocol over a started torque-control session.

    Args:
        control: pylibfranka's ``ActiveControlBase`` (``Robot.start_torque_control()``), or an
            object with the same ``readOnce()``/``writeOnce(torques)``.
        torques: pylibfranka's ``Torques`` class (what ``writeOnce`` takes).
        model: the controller's Pinocchio model of the arm (its gravity, its frames).
        tip_frames: the frame ids of the flange and the tool tip in ``model``.
        torque_limits: (n,) the arm's |τ| limits [N m].
        ticks: the most cycles the run can log (the compute times' buffer).
    """

    def __init__(self, control, torques, model: pin.Model, tip_frames: tuple[int, int],
                 torque_limits: np.ndarray, ticks: int,
                 stop: StopSettings = StopSettings()) -> None:  # fmt: skip
        self.control, self._torques = control, torques
        self.model, self.data = model, model.createData()
        self.frames = tip_frames
        self.limits = np.asarray(torque_limits, float)
        self._lower, self._upper = -self.limits, self.limits.copy()
        self._wanted, self._sent = np.zeros(model.nv), np.zeros(model.nv)
        self.stop_settings = stop
        self.t0: float | None = None  # the robot's time at the hand-over [s]
        self.last = np.zeros(model.nv)  # the torque sent last [N m] (the robot adds gravity)
        self.held = np.zeros(model.nv)  # [N m] what the joints hold this period (gravity too)
        self.q, self.v = np.zeros(model.nv), np.zeros(model.nv)
        self.compute = np.zeros(max(ticks, 1))  # [s] from each state received to its command
        self.cycles = 0  # commands sent since the hand-over
        self.limited = 0  # of them, how many the rate limit changed
        self.success_rate_min = 1.0
        self.error: str | None = None  # why the run cannot go on (libfranka's words)
        self.finished = False
        self._received = 0.0
        self.state = None
        #: called with the plant before the first reading (the motion to the start posture);
        #: what it returns is kept as ``handover``
        self.before_first: Callable[[FrankaPlant], object] | None = None
        self.handover: object | None = None
        self._warm_up()

    def _warm_up(self) -> None:
        """The cycle's computations once, before a cycle waits on them (a binding's first call
        costs more than its later ones)."""
        q = pin.neutral(self.model)
        pin.framesForwardKinematics(self.model, self.data, q)
        _ = [self.data.oMf[f].translation for f in self.frames]
        pin.computeGeneralizedGravity(self.model, self.data, q)
        self._torques(self.last.tolist()).motion_finished = False

    # -- the plant protocol --------------------------------------------------------------
    def fault(self) -> str | None:
        return self.error

    def read(self, into: Measurement) -> None:
        if self.t0 is None and self.before_first is not None:
            self._hand_over()
        state = self.receive()
        t = state.time.to_sec()
        if self.t0 is None:
            self.t0 = t
        into.t = t - self.t0
        into.q[:], into.qdot[:] = self.q, self.v
        into.tau_ext[:] = state.tau_ext_hat_filtered
        if not math.isfinite(self.q.dot(self.q) + self.v.dot(self.v)):  # (NaN, ±inf)
            self.error = "the arm sent a non-finite joint state"
            raise PlantFault(self.error)
        pin.framesForwardKinematics(self.model, self.data, self.q)
        into.points[0] = self.data.oMf[self.frames[0]].translation
        into.points[1] = self.data.oMf[self.frames[1]].translation
        self.success_rate_min = min(self.success_rate_min, state.control_command_success_rate)

    def apply(self, tau_c: np.ndarray) -> None:
        gravity = pin.computeGeneralizedGravity(self.model, self.data, self.q)
        np.add(self.last, gravity, out=self.held)  # (this period's: the command sent before)
        self.limited += self.send(tau_c - gravity)
        if self.cycles < self.compute.size:
            self.compute[self.cycles] = time.perf_counter() - self._received
        self.cycles += 1

    def advance(self) -> None:
        return None

    def facts(self) -> dict:
        done = self.compute[: min(self.cycles, self.compute.size)] * 1e6
        stats = [*np.percentile(done, [50, 99]).tolist(), float(done.max())] if done.size else None
        return {
            "plant": "franka",
            "franka_cycles": self.cycles,
            "franka_rate_limited_cycles": self.limited,
            "franka_control_command_success_rate_min": self.success_rate_min,
            "franka_compute_us": None  # (no command was sent)
            if stats is None
            else dict(zip(("p50", "p99", "max"), stats, strict=True)),
            "franka_error": self.error,
        }

    def close(self) -> None:
        """Bring the arm to rest and end the motion (nothing to do after libfranka's error)."""
        if self.finished or self.control is None:
            return
        try:
            if self.error is None:
                self._come_to_rest()
            self.send(self.last.copy(), finished=True)  # (no step in the torque)
        except Exception as error:  # (libfranka's, while stopping: the motion is over)
            self.error = self.error or _one_line(error)
        self.finished = True

    def _hand_over(self) -> None:
        """Run ``before_first`` (the motion to the start posture) right before the first
        reading, so that no cycle is missed between it and the run's first; its refusal
        (``ArmError``) or libfranka's error ends the run there, as a ``PlantFault``."""
        before, self.before_first = self.before_first, None
        try:
            self.handover = before(self)  # type: ignore[misc]
        except ArmError as refused:
            self.error = str(refused)
            raise PlantFault(self.error) from None

    # -- the session's cycles, also for the motion before the hand-over --------------------
    def receive(self):
        """The robot's next state (q, q̇ kept in ``q``, ``v``); raises ``PlantFault`` with
        libfranka's words where it reports an error."""
        try:
            state, _ = self.control.readOnce()
        except Exception as error:  # (pylibfranka's ControlException, NetworkException, ...)
            self.error = _one_line(error)
            self.finished = True  # (libfranka has ended the motion itself)
            raise PlantFault(self.error) from None
        self._received = time.perf_counter()
        self.q[:], self.v[:] = state.q, state.dq
        self.state = state
        return state

    def send(self, tau: np.ndarray, finished: bool = False) -> bool:
        """Command ``tau`` [N m] (the robot adds gravity), within the torque limits and the
        rate limit from the last command; whether the rate limit changed it. Raises
        ``PlantFault`` on libfranka's error."""
        if not math.isfinite(tau.dot(tau)):  # (never sent: the last command is held)
            tau = self.last
        wanted = np.clip(tau, self._lower, self._upper, out=self._wanted)
        sent = np.clip(wanted, self.last - RATE_LIMIT, self.last + RATE_LIMIT, out=self._sent)
        command = self._torques(sent.tolist())
        command.motion_finished = finished
        try:
            self.control.writeOnce(command)
        except Exception as error:
            self.error = _one_line(error)
            self.finished = True
            raise PlantFault(self.error) from None
        limited = not np.array_equal(sent, wanted)
        self.last[:] = sent
        return limited

    def _come_to_rest(self) -> None:
        """Joint damping until the arm rests, then the torque ramped to zero (rate-limited)."""
        damping = np.asarray(self.stop_settings.damping, float)
        start = None
        while True:
            state = self.receive()
            t = state.time.to_sec()
            start = t if start is None else start
            resting = bool(np.all(np.abs(self.v) < self.stop_settings.rest_speed))
            if (resting and not self.last.any()) or t - start > self.stop_settings.timeout:
                return
            self.send(np.zeros(self.model.nv) if resting else -damping * self.v)


def _one_line(error: Exception) -> str:
    """libfranka's message on one line."""
    return " ".join(str(error).split()) or type(error).__name__
