"""``drive``: the scenario's controller on a Franka arm through libfranka, as ``hqp run`` runs
it on the MuJoCo plant: the same stack, the compiled tick, the same log and summary.

The checks before any motion are ``hqp.arms.preflight``'s, the motion to the start posture
``hqp.arms.approach``'s, the cycle ``hqp.arms.franka_plant``'s; the loop is the simulator's
(``hqp.sim.run.run_plant``), with the robot's own time as the references' clock. What only a
simulator has is left out on the arm: the fieldbus model and the measurement noise
(``simulation.link``, ``simulation.noise``: the arm's link is real) and the collision events
(``events``: nothing pushes a real arm on cue); the summary says so.
"""

from __future__ import annotations

import gc
import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from hqp.arms.approach import Approach, HandOver, approach
from hqp.arms.franka_plant import FrankaPlant, StopSettings
from hqp.arms.preflight import (
    check_model,
    check_robot,
    connect,
    franka_module,
    realtime_kernel,
    refuse_start,
)
from hqp.config.build import build_controller, build_robot, initial_state
from hqp.config.scenario import Scenario
from hqp.config.schema_simulation import LinkConfig
from hqp.core.errors import ArmError, ConfigError
from hqp.model.state import FLANGE, TOOL_TIP
from hqp.sim.run import RunResult, run_plant
from hqp.sim.runlog import segment_distance

__all__ = ["FRANKA_PERIOD", "Collision", "DriveOptions", "arm_scenario", "drive"]

#: [s] the Franka's control cycle (1 kHz)
FRANKA_PERIOD = 0.001


@dataclass(frozen=True)
class Collision:
    """libfranka's collision thresholds (``Robot.set_collision_behavior``): a joint torque
    [N m] or a Cartesian force [N] / torque [N m] beyond ``upper`` stops the robot (a reflex),
    one beyond ``lower`` is reported as a contact. The defaults are franka_ros's."""

    lower_torque: tuple[float, ...] = (20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0)
    upper_torque: tuple[float, ...] = (20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0)
    lower_force: tuple[float, ...] = (20.0, 20.0, 20.0, 25.0, 25.0, 25.0)
    upper_force: tuple[float, ...] = (20.0, 20.0, 20.0, 25.0, 25.0, 25.0)


@dataclass(frozen=True)
class DriveOptions:
    """What ``drive`` does before and around the run (see the module's docstring).

    Attributes:
        move_to_start: move the arm to the scenario's q0 first (``Approach``); else refuse an
            arm farther than ``start_tolerance`` [rad] from it.
        model_tolerance: the largest relative difference of the controller's model from
            libfranka's (``hqp.arms.preflight.check_model``).
        realtime: libfranka's real-time requirement (None: enforced on a real-time kernel).
    """

    move_to_start: bool = False
    start_tolerance: float = math.radians(2.0)
    approach: Approach = field(default_factory=Approach)
    model_tolerance: float = 0.05
    collision: Collision = field(default_factory=Collision)
    stop: StopSettings = field(default_factory=StopSettings)
    realtime: bool | None = None


def arm_scenario(scenario: Scenario) -> Scenario:
    """``scenario`` as it runs on a real arm: no fieldbus model, no measurement noise, no
    collision events, the compiled tick; ``ConfigError`` where its control period is not the
    Franka's 1 ms."""
    sim = scenario.simulation
    if not math.isclose(sim.control_period, FRANKA_PERIOD, rel_tol=1e-9):
        raise ConfigError(scenario.name, [(
            "simulation.control_period",
            f"{sim.control_period:g} s: a Franka runs its torque control at 1 kHz (0.001 s)",
        )])  # fmt: skip
    sim = sim.model_copy(update={"link": LinkConfig(), "noise": None})
    controller = scenario.controller.model_copy(update={"backend": "compiled"})
    return scenario.model_copy(update={"simulation": sim, "controller": controller, "events": []})


def drive(
    scenario: Scenario,
    host: str,
    options: DriveOptions = DriveOptions(),
    duration: float | None = None,
    progress: bool = False,
) -> RunResult:
    """Run ``scenario``'s controller on the Franka at ``host`` for ``duration`` [s] (None:
    ``simulation.duration``) after the checks of ``hqp.arms.preflight`` (``ArmError``: nothing
    moved) and, with ``options.move_to_start``, the motion to q0. The run's ``RunResult``; its
    summary adds the link's numbers, the model check and the hand-over."""
    franka = franka_module()
    events = len(scenario.events)
    scenario = arm_scenario(scenario)
    robot = build_robot(scenario.robot)
    controller = build_controller(scenario, robot=robot)
    q0, _ = initial_state(scenario)
    _warm_up(controller, q0)
    arm = connect(host, realtime_kernel() if options.realtime is None else options.realtime)
    check_robot(robot.name, host)
    mass = _configure(arm, scenario, options.collision)
    state = _loaded_state(arm, mass)
    model = controller.state.model
    check = check_model(arm.load_model(), state, model, robot.armature, options.model_tolerance)
    if not options.move_to_start:
        refuse_start(np.array(state.q), q0, robot.joint_names, options.start_tolerance)
    ticks = round((duration or scenario.simulation.duration) / FRANKA_PERIOD)
    frames = (model.getFrameId(FLANGE), model.getFrameId(TOOL_TIP))
    plant = FrankaPlant(arm.start_torque_control(), franka.Torques, model, frames,
                        robot.torque_limits, ticks, options.stop)  # fmt: skip
    distance = _rcm_distance(scenario, plant)
    plant.before_first = lambda p: approach(p, q0, options.approach, distance)
    collecting = gc.isenabled()
    gc.disable()  # (a collection mid-run costs a cycle or more: none until the run is over)
    try:
        result = run_plant(plant, controller, scenario, robot, duration, progress)
    finally:
        if collecting:
            gc.enable()
    result.summary.update(check.numbers())
    if isinstance(plant.handover, HandOver):
        result.summary.update(plant.handover.numbers())
    result.summary.update(host=host, events_not_played=events)
    return result


def _warm_up(controller, q0: np.ndarray, ticks: int = 3) -> None:
    """A few ticks at q0, then everything of them forgotten (``Controller.reset``): the first
    tick's one-time work (imports, the first allocations) is done before the arm waits on it."""
    zeros = np.zeros_like(q0)
    for k in range(ticks):
        controller.compute(k * FRANKA_PERIOD, q0, zeros, zeros, zeros)
    controller.reset()


def _loaded_state(arm, mass: float, timeout: float = 2.0):
    """The arm's state once it reports the load ``mass`` [kg] just set (the setting reaches
    the state a few cycles later); ``ArmError`` after ``timeout`` [s] of the robot's time."""
    state = arm.read_once()
    start = state.time.to_sec()
    while not math.isclose(state.m_load, mass, rel_tol=1e-6, abs_tol=1e-6):
        if state.time.to_sec() - start > timeout:
            raise ArmError(
                f"the arm reports a load of {state.m_load:g} kg {timeout:g} s after it was set "
                f"to the scenario's {mass:g} kg (robot.payload)"
            )
        state = arm.read_once()
    return state


def _configure(arm, scenario: Scenario, collision: Collision) -> float:
    """The collision thresholds and the tool's load (the scenario's payload) on the arm; the
    load's mass [kg]."""
    c = collision
    arm.set_collision_behavior(
        list(c.lower_torque), list(c.upper_torque), list(c.lower_force), list(c.upper_force)
    )
    payload = scenario.robot.payload
    if payload is None:
        arm.set_load(0.0, [0.0, 0.0, 0.0], [0.0] * 9)
        return 0.0
    inertia = payload.payload().inertia
    diagonal = [inertia, 0.0, 0.0, 0.0, inertia, 0.0, 0.0, 0.0, inertia]
    arm.set_load(float(payload.mass), [float(c) for c in payload.com], diagonal)
    return float(payload.mass)


def _rcm_distance(scenario: Scenario, plant: FrankaPlant):
    """q → the RCM distance D [m] through the controller's model (None without a trocar)."""
    trocar = scenario.scene.trocar
    if trocar is None:
        return lambda q: None
    point = np.array(trocar, dtype=float)
    data = plant.model.createData()

    def distance(q: np.ndarray) -> float:
        pin.framesForwardKinematics(plant.model, data, q)
        flange, tip = (data.oMf[f].translation for f in plant.frames)
        return segment_distance(point, flange, tip)

    return distance
