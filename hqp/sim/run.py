"""Run a scenario in closed loop: the plant (``hqp.sim.mujoco_plant``), the controller, the log
(``hqp.sim.runlog``) and the summary (``hqp.sim.summary``), and the files a run writes.

The run stops early, keeping the log up to the last completed tick, when the plant diverges,
the controller refuses a tick (``HqpError``, e.g. a measurement out of range) or on
KeyboardInterrupt; ``stop_reason`` (also in the summary) says which, and when.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import mujoco
import numpy as np
from tqdm import tqdm

from hqp.config.build import build_controller, build_robot, initial_state
from hqp.config.checks import Problem, event_window_problems
from hqp.config.scenario import Scenario
from hqp.core.errors import ConfigError, HqpError, RenderError
from hqp.runtime.controller import Controller
from hqp.sim.link import Fieldbus
from hqp.sim.mujoco_plant import Plant
from hqp.sim.runlog import RunLog, segment_distance
from hqp.sim.summary import (
    cpu_model,
    format_summary,
    joint_limit_numbers,
    machine_description,
    summarize,
    torque_limit_numbers,
)

if TYPE_CHECKING:
    from hqp.runtime.controller import ControlOutput

__all__ = [
    "FrameSink",
    "RunResult",
    "check_log_memory",
    "cpu_model",
    "cut_event_notes",
    "duration_problems",
    "format_summary",
    "machine_description",
    "segment_distance",
    "simulate",
    "with_duration",
]

#: |q̇| above this many times the data sheet's velocity limit is taken as divergence
DIVERGENCE_VELOCITY_FACTOR = 10.0
#: the progress bar moves by this many ticks at a time (a call per tick costs ~1 % of a tick)
BAR_TICKS = 100
#: the share of the memory available when a run starts that its log may take: a run that
#: would need more is refused before it starts (``check_log_memory``)
LOG_MEMORY_SHARE = 0.5
#: MuJoCo's warnings after which it has reset the simulation to its initial state (a NaN or a
#: huge value in qpos, qvel or qacc): the run has diverged, whatever the state looks like now
_RESET_WARNINGS = {
    "qpos": mujoco.mjtWarning.mjWARN_BADQPOS,
    "qvel": mujoco.mjtWarning.mjWARN_BADQVEL,
    "qacc": mujoco.mjtWarning.mjWARN_BADQACC,
}


@dataclass
class RunResult:
    """A run's log (arrays over control ticks), summary and why it stopped."""

    scenario: str
    solver: str
    log: dict[str, np.ndarray]
    summary: dict
    stop_reason: str
    task_names: list[str] = field(default_factory=list)
    fixtures: list[str] = field(default_factory=list)  # the inequality tasks among them
    joint_names: list[str] = field(default_factory=list)  # the robot's, in the order of q
    #: the controller's torque box on τ_c [N m], (lower, upper), or None
    torque_limits: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def stable(self) -> bool:
        """Whether the run completed (False if it diverged, stopped or was interrupted)."""
        return bool(self.summary["stable"])

    @property
    def interrupted(self) -> bool:
        """Whether a KeyboardInterrupt cut the run short (then ``stable`` is undecided)."""
        return bool(self.summary.get("interrupted"))


class FrameSink(Protocol):
    """What watches a run at chosen ticks (``hqp.viz.render``'s video recorder and live viewer).

    ``start`` is called once the plant is at its initial state, before the first tick, and
    returns the first tick to be called at; the sink is then called at that tick (after the
    controller's output is logged, before the plant steps with it: the plant is at time t) and
    returns the next one (a tick beyond the run: no more calls). ``close`` ends it, also when
    the run stopped early. The loop costs one integer comparison a tick more with a sink."""

    def start(self, plant: Plant, controller: Controller, scenario: Scenario, ticks: int) -> int:
        """Set up on the plant at t = 0; the first tick to be called at."""
        ...

    def __call__(self, k: int, t: float, out: ControlOutput) -> int:
        """Tick k at time t [s] with the controller's output; the next tick to be called at."""
        ...

    def close(self) -> None:
        """The run is over (completed or not)."""
        ...


class _Noise:
    """Seeded Gaussian noise on the (q, q̇) the controller receives (``simulation.noise``)."""

    def __init__(self, scenario: Scenario) -> None:
        noise = scenario.simulation.noise
        self.rng = None if noise is None else np.random.default_rng(noise.seed)
        self.q_std = 0.0 if noise is None else math.radians(noise.q_std_deg)  # [rad]
        self.v_std = 0.0 if noise is None else math.radians(noise.qdot_std_deg_s)  # [rad/s]

    def __call__(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.rng is None:
            return q, v
        return q + self.rng.normal(0.0, self.q_std, q.size), v + self.rng.normal(
            0.0, self.v_std, v.size
        )


def _state_divergence(plant: Plant, t: float, velocity_bound: np.ndarray) -> str | None:
    """Why the plant's joint state at time t [s] counts as diverged, or None."""
    q, v = plant.q, plant.qdot
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
        return f"diverged at t = {t:.3f} s: non-finite joint state"
    fast = np.abs(v) > velocity_bound
    if np.any(fast):
        j = int(np.argmax(fast))
        return (
            f"diverged at t = {t:.3f} s: joint {plant.robot.joint_names[j]} at "
            f"{math.degrees(v[j]):.0f} deg/s, over {DIVERGENCE_VELOCITY_FACTOR:g}x its limit"
        )
    return None


def _reset_divergence(plant: Plant, t: float) -> str | None:
    """Whether MuJoCo has reset the simulation by time t [s] (then the run has diverged)."""
    reset = [key for key, w in _RESET_WARNINGS.items() if plant.data.warning[w].number]
    if reset:  # MuJoCo has already reset the state: the next tick would be from q0
        return f"diverged at t = {t:.3f} s: MuJoCo found a bad {reset[0]} and reset the simulation"
    return None


def _loop(
    plant: Plant,
    controller: Controller,
    log: RunLog,
    scenario: Scenario,
    ticks: int,
    bar,
    sink: FrameSink | None = None,
    link: Fieldbus | None = None,
) -> str:
    """Run ``ticks`` control ticks, recording each in ``log``; the stop reason.

    Per tick, in order: the divergence checks on the plant's state, the controller's tick on
    it, the log, the sink (at the ticks it asks for), the physics steps. The plant's state is
    read straight into the log's rows, which are the arrays the controller receives; the
    divergence checks run as a cheap test that is sufficient for "not diverged"
    (``_quick_state_check``), the exact ones (and their messages) only where it fails.

    With a ``link`` that delays or loses something (``Fieldbus.active``, decided once for the
    run; ``log`` then made with ``applied``), the controller receives the rows of tick
    ``link.seen[k]`` and the plant holds the command of tick ``link.source[k]``, written into
    ``tau_applied``; otherwise the loop is what it was without the link. A controller whose
    observer integrates the reported torque gets, with the measurement of tick j, the torque
    the plant held over the period before it (``tau_applied`` of tick j − 1, or ``tau_c``
    without a link).
    """
    period, substeps = scenario.simulation.control_period, scenario.simulation.substeps
    velocity_bound = DIVERGENCE_VELOCITY_FACTOR * plant.robot.velocity_limits
    quick_check = _quick_state_check(velocity_bound)
    noise = _Noise(scenario)
    noisy = noise.rng is not None
    external = bool(controller.external)
    warnings = plant.data.warning.number  # (a view: MuJoCo's counters as it updates them)
    w_qpos, w_qvel, w_qacc = (int(w) for w in _RESET_WARNINGS.values())
    data, sites = plant.data, plant.data.site_xpos
    flange, tip = plant.model.site("flange").id, plant.tool_tip_site
    pair = sites[flange : tip + 1] if tip == flange + 1 else None  # (both in one view)
    compute, step, record = controller.compute, plant.step, log.record_output
    Q, V, TAU_EXT, POINTS = log.q, log.qdot, log.tau_ext, log.points
    linked = link is not None and link.active
    if linked and not log.applied:
        raise ValueError("a run with an active link needs a RunLog that records tau_applied")
    seen, source = (link.seen, link.source) if link is not None and linked else ([], [])
    TAU_C, APPLIED = log.tau_c, log.tau_applied
    # the torque the drives report having applied over the period before a measurement, for an
    # observer that integrates it (``observer_torque: reported``): the held command, which the
    # link delays or holds (``tau_applied``), else the command itself; at tick 0 zeros (unused)
    reported = external and controller.external.needs_reported_torque  # type: ignore[union-attr]
    REPORTED, NONE_YET = (APPLIED if linked else TAU_C), np.zeros(plant.nq)
    next_frame = -1 if sink is None else sink.start(plant, controller, scenario, ticks)
    try:
        for k in range(ticks):
            t = k * period
            if warnings[w_qpos] or warnings[w_qvel] or warnings[w_qacc]:
                diverged = _reset_divergence(plant, t)
                if diverged:
                    return diverged
            q, v = Q[k], V[k]
            plant.read_state(q, v)
            if not quick_check(q, v):
                diverged = _state_divergence(plant, t, velocity_bound)
                if diverged:
                    return diverged
            tau_ext = TAU_EXT[k]  # what the joint-torque sensors see (zeros: no contact)
            if data.ncon:
                tau_ext[:] = plant.external_torque()
            if linked:  # the measurements of tick seen[k] (itself without measurement latency)
                j = seen[k]
                q, v, tau_ext = Q[j], V[j], TAU_EXT[j]
            q_seen, v_seen = noise(q, v) if noisy else (q, v)
            if reported:
                j = seen[k] if linked else k  # (the tick whose measurement the controller sees)
                echo = REPORTED[j - 1] if j else NONE_YET
                out = compute(t, q_seen, v_seen, tau_ext, echo)
            else:
                out = compute(t, q_seen, v_seen, tau_ext if external else None)
            if pair is not None:
                POINTS[k] = pair
            else:
                POINTS[k] = sites[flange], sites[tip]
            record(k, t, out)
            if k == next_frame and sink is not None:
                next_frame = sink(k, t, out)
            if linked:  # the drives hold tick source[k]'s command: delayed, or the last received
                applied = APPLIED[k]
                applied[:] = TAU_C[source[k]]
                step(applied, substeps, t)
            else:
                step(out.tau_c, substeps, t)
            log.done = k + 1
            if not log.done % BAR_TICKS:
                bar.update(BAR_TICKS)
        return _reset_divergence(plant, ticks * period) or "completed"
    except RenderError:
        raise  # (the sink's, not the controller's: the run cannot go on as asked)
    except HqpError as error:
        return f"controller stopped at t = {log.done * period:.3f} s: {error}"
    except KeyboardInterrupt:
        return f"interrupted at t = {log.done * period:.3f} s"
    finally:
        bar.update(log.done % BAR_TICKS)


def _quick_state_check(velocity_bound: np.ndarray):
    """A test of (q, q̇) that passes only where ``_state_divergence`` finds nothing: q finite
    (|q|² is finite) and |q̇| within half the smallest bound (|q̇|² ≤ (b_min/2)², which NaN
    fails), one dot product each (no floating-point warning: ∞·∞ and NaN·NaN raise none).
    It may fail where the state has not diverged (a fast joint): the exact check decides."""
    speed2 = (0.5 * float(np.min(velocity_bound))) ** 2

    def check(q: np.ndarray, v: np.ndarray) -> bool:
        return math.isfinite(q.dot(q)) and bool(v.dot(v) <= speed2)

    return check


def duration_problems(
    scenario: Scenario, duration: float, key: str = "--duration"
) -> list[Problem]:
    """What is wrong with running ``scenario`` for ``duration`` [s], given as ``key``: not a
    finite number > 0, shorter than one control period, or ending before a collision starts
    (the rule the file's ``simulation.duration`` follows: ``event_window_problems``)."""
    period = scenario.simulation.control_period
    if not (math.isfinite(duration) and duration > 0.0):
        return [(key, f"must be a finite number of seconds > 0, got {duration:g}")]
    if not math.isfinite(duration / period):
        return [(key, f"{duration:g} s is more control periods ({period:g} s) than can be counted")]
    if duration / period < 0.5:  # (rounds to no tick)
        return [(key, f"{duration:g} s is shorter than one control period ({period:g} s)")]
    return event_window_problems(scenario, duration, key)


def with_duration(
    scenario: Scenario, duration: float | None, source: str, key: str = "--duration"
) -> Scenario:
    """``scenario`` with ``simulation.duration`` set to ``duration`` [s] (None: unchanged),
    checked by ``duration_problems``; raises ``ConfigError`` naming ``source`` and ``key``."""
    if duration is None:
        return scenario
    problems = duration_problems(scenario, duration, key)
    if problems:
        raise ConfigError(source, problems)
    simulation = scenario.simulation.model_copy(update={"duration": float(duration)})
    return scenario.model_copy(update={"simulation": simulation})


def cut_event_notes(scenario: Scenario) -> list[str]:
    """A note for each collision that starts within ``simulation.duration`` but ends after it
    (allowed, as in a file: the run ends during the contact)."""
    duration = scenario.simulation.duration
    return [
        f"events[{i}] ({event.name} on {event.link}, {event.t_start:g}-{event.t_end:g} s) is cut "
        f"short: the run ends at {duration:g} s, during the contact"
        for i, event in enumerate(scenario.events)
        if event.t_start < duration < event.t_end
    ]


def available_memory() -> int | None:
    """The memory available for new allocations [bytes] (Linux's MemAvailable), or None."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, AttributeError):
        return None


def log_memory_problem(ticks: float, tick_bytes: int, period: float, copies: int = 1) -> str | None:
    """Why ``copies`` logs (runs at once) of ``ticks`` ticks, ``tick_bytes`` each, do not fit in
    ``LOG_MEMORY_SHARE`` of the available memory, saying how long a run may be; or None.
    ``ticks`` is the duration over the control period, not yet rounded (it may not fit an int)."""
    available = available_memory()
    need = ticks * tick_bytes * copies
    if available is None or need <= LOG_MEMORY_SHARE * available:
        return None
    longest = LOG_MEMORY_SHARE * available / (tick_bytes * copies) * period
    runs = f" ({copies} runs at once)" if copies > 1 else ""
    most = f"{longest:,.0f}" if longest >= 100 else f"{longest:.3g}"
    return (
        f"the log of {_count(ticks)} ticks would take {_gib(need)}{runs}, more than "
        f"{LOG_MEMORY_SHARE:.0%} of the memory available ({_gib(available)}): at most "
        f"{most} s on this machine"
    )


def _gib(size: float) -> str:
    return f"{size / 2**30:,.1f} GiB" if size < 2**70 else f"{size / 2**30:.3g} GiB"


def _count(ticks: float) -> str:
    return f"{round(ticks):,}" if ticks < 1e15 else f"{ticks:.3g}"


def check_log_memory(
    scenario: Scenario, source: str, key: str = "simulation.duration", copies: int = 1
) -> None:
    """Refuse (``ConfigError`` at ``key`` of ``source``) a run of ``scenario`` whose log would
    not fit in memory (``log_memory_problem``), before anything runs: the log is allocated
    whole when a run starts. Builds the stack's tasks (for their sizes), not the plant."""
    sim = scenario.simulation
    controller = build_controller(scenario, backend="python")
    tick_bytes = RunLog.tick_bytes(controller.state.n, controller.tasks)
    problem = log_memory_problem(sim.duration / sim.control_period, tick_bytes,
                                 sim.control_period, copies)  # fmt: skip
    if problem:
        raise ConfigError(source, [(key, problem)])


def simulate(
    scenario: Scenario,
    solver: str | None = None,
    duration: float | None = None,
    progress: bool = False,
    sink: FrameSink | None = None,
) -> RunResult:
    """Simulate ``scenario`` in MuJoCo with its controller (``solver`` overrides the config's);
    ``duration`` [s] overrides ``simulation.duration``. ``sink`` watches the run (a video, a
    live view: ``hqp.viz.render``); it is closed when the run ends, however it ends, and its time
    is part of ``wall_time_s``."""
    sim = scenario.simulation
    duration = sim.duration if duration is None else duration
    robot = build_robot(scenario.robot)
    plant = Plant(scenario, robot)
    controller = build_controller(scenario, solver, robot)
    plant.reset(*initial_state(scenario))
    problem = log_memory_problem(
        duration / sim.control_period, RunLog.tick_bytes(robot.nq, controller.tasks),
        sim.control_period,
    )  # fmt: skip
    if problem:  # (before anything runs; the CLI says so with the file's name first)
        key = "simulation.duration" if duration == sim.duration else "duration"
        raise ConfigError(scenario.name, [(key, problem)])
    ticks = round(duration / sim.control_period)
    trocar = None if scenario.scene.trocar is None else np.array(scenario.scene.trocar)
    link = Fieldbus(sim.link, ticks)
    log = RunLog(ticks, robot.nq, controller.tasks, trocar, applied=link.active)
    name = controller.solver.name
    desc = f"{scenario.name} [{name}]"
    start = time.perf_counter()
    try:
        with tqdm(total=ticks, desc=desc, unit="tick", disable=not progress, mininterval=0.5,
                  leave=False) as bar:  # fmt: skip
            stop_reason = _loop(plant, controller, log, scenario, ticks, bar, sink, link)
    finally:
        if sink is not None:
            sink.close()
    wall = time.perf_counter() - start
    arrays = log.arrays()
    steps = log.done * sim.substeps
    summary = summarize(scenario, name, arrays, duration, wall, steps, stop_reason)
    summary["backend"] = controller.backend  # where the tick ran: "python" or "compiled"
    summary["solver_first_failure"] = log.first_failure
    summary.update(torque_limit_numbers(arrays, controller.limits))
    summary.update(joint_limit_numbers(arrays, robot))
    summary["fixture_penetration_max_m"] = fixture_penetration(arrays, controller.tasks)
    summary["collisions"] = plant.collision_record()
    # the plant's viscous joint friction and where it comes from: the scenario
    # (robot.joint_damping) or the robot's model
    summary["plant_joint_damping"] = [float(b) for b in plant.joint_damping]
    summary["plant_joint_damping_from"] = (
        "scenario" if scenario.robot.joint_damping is not None else "robot model"
    )
    summary.update(real_arm_numbers(scenario, plant, link, log.done))
    fixtures = [task.name for task in controller.tasks if task.is_inequality]
    limits = (controller.limits.lower.copy(), controller.limits.upper.copy())
    return RunResult(
        scenario.name, name, arrays, summary, stop_reason, controller.task_names, fixtures,
        list(robot.joint_names), limits,
    )  # fmt: skip


def real_arm_numbers(scenario: Scenario, plant: Plant, link: Fieldbus, done: int) -> dict:
    """What the plant had beyond the controller's model and what the fieldbus did over the
    ``done`` ticks run: the dry joint friction [N m] and where it comes from, the payload
    (mass [kg], centre [m] in the flange frame, as the controller knows it and as the plant
    has it), the latencies [s] and the command packets lost (``packets_lost``)."""
    period = scenario.simulation.control_period
    link_config = scenario.simulation.link

    def payload(p) -> dict | None:
        return None if p is None else {"mass_kg": float(p.mass), "com_m": [float(x) for x in p.com]}

    return {
        "plant_coulomb_friction_nm": [float(f) for f in plant.coulomb_friction],
        "plant_coulomb_friction_from": (
            "scenario" if scenario.simulation.plant.coulomb_friction is not None else "robot model"
        ),
        "payload": payload(plant.robot.payload),
        "plant_payload": payload(plant.payload),
        "command_latency_s": link_config.command_latency * period,
        "measurement_latency_s": link_config.measurement_latency * period,
        "packet_loss": link_config.packet_loss,
        "packets_lost": link.packets_lost(done),
    }


def fixture_penetration(log: dict[str, np.ndarray], tasks) -> float | None:
    """The largest violation [m] of any inequality task's rows h ≥ 0 over the run (in the
    controller's model: its ``value_<task>``), 0 if none was violated; None without one."""
    fixtures = [task.name for task in tasks if task.is_inequality]
    if not fixtures:
        return None
    worst = [max(0.0, -float(log[f"value_{name}"].min(initial=0.0))) for name in fixtures]
    return max(worst)
