"""Run a scenario in closed loop: ``simulate`` in MuJoCo (``hqp.sim.mujoco_plant``), or
``run_plant`` on any plant (``hqp.sim.plant.Plant``); the loop (``hqp.sim.loop``), the log
(``hqp.sim.runlog``) and the summary (``hqp.sim.summary``).

The run stops early, keeping the log up to the last completed tick, when the plant diverges or
faults, the controller refuses a tick (``HqpError``, e.g. a measurement out of range) or on
KeyboardInterrupt; ``stop_reason`` (also in the summary) says which, and when.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np
from tqdm import tqdm

from hqp.config.build import build_controller, build_robot, initial_state
from hqp.config.checks import Problem, event_window_problems
from hqp.config.scenario import Scenario
from hqp.core.errors import ConfigError
from hqp.runtime.controller import Controller
from hqp.sim.link import Fieldbus, MeasurementNoise
from hqp.sim.loop import BAR_TICKS, DIVERGENCE_VELOCITY_FACTOR, run_loop
from hqp.sim.mujoco_plant import MujocoPlant
from hqp.sim.runlog import RunLog, segment_distance
from hqp.sim.summary import (
    cpu_model,
    fixture_penetration,
    joint_limit_numbers,
    link_numbers,
    machine_description,
    summarize,
    torque_limit_numbers,
)

if TYPE_CHECKING:
    from hqp.robots import RobotDescription
    from hqp.runtime.controller import ControlOutput
    from hqp.sim.plant import Plant

__all__ = [
    "BAR_TICKS",
    "DIVERGENCE_VELOCITY_FACTOR",
    "FrameSink",
    "RunResult",
    "check_log_memory",
    "cpu_model",
    "cut_event_notes",
    "duration_problems",
    "machine_description",
    "run_plant",
    "segment_distance",
    "simulate",
    "with_duration",
]

#: the share of the memory available when a run starts that its log may take: a run that
#: would need more is refused before it starts (``check_log_memory``)
LOG_MEMORY_SHARE = 0.5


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
    plant = MujocoPlant(scenario, robot)
    controller = build_controller(scenario, solver, robot)
    plant.reset(*initial_state(scenario))
    problem = log_memory_problem(
        duration / sim.control_period, RunLog.tick_bytes(robot.nq, controller.tasks),
        sim.control_period,
    )  # fmt: skip
    if problem:  # (before anything runs; the CLI says so with the file's name first)
        key = "simulation.duration" if duration == sim.duration else "duration"
        raise ConfigError(scenario.name, [(key, problem)])
    return run_plant(plant, controller, scenario, robot, duration, progress, sink)


def run_plant(
    plant: Plant,
    controller: Controller,
    scenario: Scenario,
    robot: RobotDescription,
    duration: float | None = None,
    progress: bool = False,
    sink: FrameSink | None = None,
) -> RunResult:
    """Run ``controller`` on ``plant``, at its initial state, for ``duration`` [s] (None:
    ``simulation.duration``) in control periods of ``simulation.control_period``, with the
    scenario's fieldbus model and measurement noise between them (``hqp.sim.link``); the log
    and the summary, the plant's ``facts`` in it. ``robot`` is the controller's model of the
    plant (its joint names and velocity limits for the divergence checks). ``sink`` and then
    the plant are closed when the run ends, however it ends."""
    sim = scenario.simulation
    duration = sim.duration if duration is None else duration
    ticks = round(duration / sim.control_period)
    trocar = None if scenario.scene.trocar is None else np.array(scenario.scene.trocar)
    link = Fieldbus(sim.link, ticks)
    applied = link.active or plant.held is not None  # (a delayed or a rate-limited torque)
    log = RunLog(ticks, robot.nq, controller.tasks, trocar, applied=applied)
    name = controller.solver.name
    desc = f"{scenario.name} [{name}]"
    start = time.perf_counter()
    try:
        with tqdm(total=ticks, desc=desc, unit="tick", disable=not progress, mininterval=0.5,
                  leave=False) as bar:  # fmt: skip
            watch = None if sink is None else (sink, sink.start(plant, controller, scenario, ticks))
            stop_reason = run_loop(plant, controller, log, robot, sim.control_period, bar, link,
                                   MeasurementNoise(sim.noise), watch)  # fmt: skip
    finally:
        try:
            if sink is not None:
                sink.close()
        finally:
            plant.close()
    wall = time.perf_counter() - start
    arrays = log.arrays()
    summary = summarize(scenario, name, arrays, duration, wall, log.done * sim.substeps,
                        stop_reason)  # fmt: skip
    summary["backend"] = controller.backend  # where the tick ran: "python" or "compiled"
    summary["qp_engine"] = getattr(controller.solver, "qp_engine", None)  # (the cascade's)
    summary["solver_first_failure"] = log.first_failure
    summary.update(torque_limit_numbers(arrays, controller.limits))
    summary.update(joint_limit_numbers(arrays, robot))
    summary["fixture_penetration_max_m"] = fixture_penetration(arrays, controller.tasks)
    summary.update(plant.facts())
    summary.update(link_numbers(sim, link, log.done))
    fixtures = [task.name for task in controller.tasks if task.is_inequality]
    limits = (controller.limits.lower.copy(), controller.limits.upper.copy())
    return RunResult(
        scenario.name, name, arrays, summary, stop_reason, controller.task_names, fixtures,
        list(robot.joint_names), limits,
    )  # fmt: skip
