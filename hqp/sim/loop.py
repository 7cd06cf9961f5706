"""The closed loop over any plant (``hqp.sim.plant.Plant``): read, compute, log, apply, advance.

Nothing here knows the simulator: the plant says why it cannot go on (``Plant.fault``), the loop
checks the measured state itself (finite, every |q̇| within ``DIVERGENCE_VELOCITY_FACTOR`` times
the data sheet's limit), and the fieldbus model (``hqp.sim.link``) stands between the plant's
readings and the controller where a run has one.

Per tick k, in order: the plant's fault; its reading, straight into the log's rows (which are
the arrays the controller receives); the divergence checks on it (a cheap test sufficient for
"not diverged", ``quick_state_check``, the exact one only where it fails); the controller's
tick at the reading's time; the log; the sink, at the ticks it asks for; the torque applied and
the period advanced. After the last tick, the plant's fault once more.

With a link that delays or loses something (``Fieldbus.active``; the log then made with
``applied``), the controller receives the rows of tick ``link.seen[k]`` and the plant holds the
command of tick ``link.source[k]``, written into ``tau_applied``; otherwise the loop is what it
is without the link. The measurement noise is added to the (q, q̇) the controller receives. A
controller whose observer integrates the reported torque gets, with the measurement of tick j,
the torque the plant held over the period before it (``tau_applied`` of tick j − 1, or
``tau_c`` without a link; zeros at tick 0). A plant whose drives hold another torque than τ_c
(``Plant.held``: a real arm's rate limit) has it logged as ``tau_applied`` and reported.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from hqp.core.errors import HqpError, PlantFault, RenderError
from hqp.sim.plant import Measurement

if TYPE_CHECKING:
    from hqp.robots import RobotDescription
    from hqp.runtime.controller import Controller, ControlOutput
    from hqp.sim.link import Fieldbus, MeasurementNoise
    from hqp.sim.plant import Plant
    from hqp.sim.runlog import RunLog

__all__ = [
    "BAR_TICKS",
    "DIVERGENCE_VELOCITY_FACTOR",
    "TickSink",
    "quick_state_check",
    "run_loop",
    "state_divergence",
]

#: |q̇| above this many times the data sheet's velocity limit is taken as divergence
DIVERGENCE_VELOCITY_FACTOR = 10.0
#: the progress bar moves by this many ticks at a time (a call per tick costs ~1 % of a tick)
BAR_TICKS = 100
#: what watches the loop at chosen ticks: called at tick k, time t [s], with the controller's
#: output (logged, not yet applied), it returns the next tick to be called at
TickSink = Callable[[int, float, "ControlOutput"], int]


def state_divergence(
    q: np.ndarray, v: np.ndarray, t: float, velocity_bound: np.ndarray, joint_names
) -> str | None:
    """Why the joint state (q [rad], q̇ [rad/s]) at time t [s] counts as diverged, or None:
    not finite, or some |q̇_j| over ``velocity_bound`` [rad/s] (joint ``joint_names[j]``)."""
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
        return f"diverged at t = {t:.3f} s: non-finite joint state"
    fast = np.abs(v) > velocity_bound
    if np.any(fast):
        j = int(np.argmax(fast))
        return (
            f"diverged at t = {t:.3f} s: joint {joint_names[j]} at "
            f"{math.degrees(v[j]):.0f} deg/s, over {DIVERGENCE_VELOCITY_FACTOR:g}x its limit"
        )
    return None


def quick_state_check(velocity_bound: np.ndarray) -> Callable[[np.ndarray, np.ndarray], bool]:
    """A test of (q, q̇) that passes only where ``state_divergence`` finds nothing: q finite
    (|q|² is finite) and |q̇| within half the smallest bound (|q̇|² ≤ (b_min/2)², which NaN
    fails), one dot product each (no floating-point warning: ∞·∞ and NaN·NaN raise none).
    It may fail where the state has not diverged (a fast joint): the exact check decides."""
    speed2 = (0.5 * float(np.min(velocity_bound))) ** 2

    def check(q: np.ndarray, v: np.ndarray) -> bool:
        return math.isfinite(q.dot(q)) and bool(v.dot(v) <= speed2)

    return check


def run_loop(
    plant: Plant,
    controller: Controller,
    log: RunLog,
    robot: RobotDescription,
    period: float,
    bar,
    link: Fieldbus | None = None,
    noise: MeasurementNoise | None = None,
    sink: tuple[TickSink, int] | None = None,
) -> str:
    """Run the log's ticks of ``period`` [s] on ``plant``, recording each in ``log``; the stop
    reason ("completed", or why and when it stopped: the plant's fault, a diverged state, the
    controller's refusal, an interrupt). ``robot``: the controller's model of the plant (joint
    names, velocity limits); ``bar``: a progress bar (tqdm's ``update``); ``link``, ``noise``:
    the fieldbus model; ``sink``: what watches the loop, with the first tick it asks for."""
    if ((link is not None and link.active) or plant.held is not None) and not log.applied:
        raise ValueError(
            "a run with an active link or a plant's held torque needs a RunLog "
            "that records tau_applied"
        )
    try:
        return _run(plant, controller, log, robot, bar, link, noise, sink) or "completed"
    except RenderError:
        raise  # (the sink's, not the controller's: the run cannot go on as asked)
    except PlantFault as fault:  # (a real arm's reflex, its link: the plant's own words)
        return f"stopped at t = {log.done * period:.3f} s: {fault}"
    except HqpError as error:
        return f"controller stopped at t = {log.done * period:.3f} s: {error}"
    except KeyboardInterrupt:
        return f"interrupted at t = {log.done * period:.3f} s"
    finally:
        bar.update(log.done % BAR_TICKS)


def _divergence_check(robot: RobotDescription):
    """(q, v, t) → why the state diverged, or None: the quick test, then the exact one."""
    bound = DIVERGENCE_VELOCITY_FACTOR * robot.velocity_limits
    quick_check, names = quick_state_check(bound), robot.joint_names

    def diverged(q: np.ndarray, v: np.ndarray, t: float) -> str | None:
        return None if quick_check(q, v) else state_divergence(q, v, t, bound, names)

    return diverged


def _run(
    plant: Plant,
    controller: Controller,
    log: RunLog,
    robot: RobotDescription,
    bar,
    link: Fieldbus | None,
    noise: MeasurementNoise | None,
    sink: tuple[TickSink, int] | None,
) -> str | None:
    """The ticks of ``run_loop`` (the module's docstring's order); why they stopped, or None."""
    linked = link is not None and link.active
    diverged = _divergence_check(robot)
    add_noise = noise if noise is not None and noise.rng is not None else None
    external = bool(controller.external)
    seen, source = (link.seen, link.source) if link is not None and linked else ([], [])
    reported = external and controller.external.needs_reported_torque  # type: ignore[union-attr]
    Q, V, TAU_EXT, POINTS = log.q, log.qdot, log.tau_ext, log.points
    TAU_C, APPLIED = log.tau_c, log.tau_applied
    held = plant.held  # (a real arm's rate-limited torque, else None)
    REPORTED, NONE_YET = (APPLIED if linked or held is not None else TAU_C), np.zeros(Q.shape[1])
    fault, read, apply, advance = plant.fault, plant.read, plant.apply, plant.advance
    compute, record = controller.compute, log.record_output
    watch, next_frame = sink if sink is not None else (None, -1)
    reading = Measurement(0.0, Q[0], V[0], TAU_EXT[0], POINTS[0])
    for k in range(Q.shape[0]):
        stopped = fault()
        if stopped:
            return stopped
        reading.q, reading.qdot, reading.tau_ext = q, v, tau_ext = Q[k], V[k], TAU_EXT[k]
        reading.points = POINTS[k]
        read(reading)
        t = reading.t
        stopped = diverged(q, v, t)
        if stopped:
            return stopped
        if linked:  # the measurements of tick seen[k] (itself without measurement latency)
            j = seen[k]
            q, v, tau_ext = Q[j], V[j], TAU_EXT[j]
        q_seen, v_seen = add_noise(q, v) if add_noise is not None else (q, v)
        if reported:
            j = seen[k] if linked else k  # (the tick whose measurement the controller sees)
            out = compute(t, q_seen, v_seen, tau_ext, REPORTED[j - 1] if j else NONE_YET)
        else:
            out = compute(t, q_seen, v_seen, tau_ext if external else None)
        record(k, t, out)
        if k == next_frame and watch is not None:
            next_frame = watch(k, t, out)
        if linked:  # the drives hold tick source[k]'s command: delayed, or the last received
            APPLIED[k] = TAU_C[source[k]]
            apply(APPLIED[k])
        else:
            apply(out.tau_c)
        if held is not None:  # (what the drives hold: the plant's own torque limits applied)
            APPLIED[k] = held
        advance()
        log.done = k + 1
        if not log.done % BAR_TICKS:
            bar.update(BAR_TICKS)
    return fault()
