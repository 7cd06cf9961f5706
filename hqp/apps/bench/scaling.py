"""Scaling: tick time against the number of levels and the number of joints.

Levels: 1–6 tasks on the scenario's robot, replaying the recorded states. Joints: synthetic
serial arms built with Pinocchio, same three-level stack as the paper (tool tip, RCM, joint
compliance) with the paper's gains (``SYNTHETIC_GAINS``) whatever the scenario's, so that the
row times the tick and not a scenario's gains against the synthetic trajectory: stiff gains
(the real-arm retuning's 5,000 N/m at the tip, 2,200 N/m at the RCM) on a tip carried
centimetres from its held reference ask for more than the synthetic box, and the cascade then
times saturated solves. Each with the exponent of a log-log fit.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import Literal

import numpy as np
import pinocchio as pin

from hqp.apps.bench.settings import (
    EXTRA_FRAMES,
    SYNTHETIC_TORQUE_LIMIT,
    TIMED_SOLVERS,
    BenchOptions,
    progress,
)
from hqp.apps.bench.ticks import Recording, Timing, interleave, time_stats
from hqp.config.build import build_controller, build_robot, solver_from_config
from hqp.config.scenario import ControllerConfig, Scenario, parse_scenario
from hqp.core.contract import TorqueLimits
from hqp.core.errors import ConfigError
from hqp.model.state import FLANGE, TOOL_TIP, RobotState
from hqp.runtime.controller import Controller
from hqp.tasks import CartesianImpedance, JointCompliance, Rcm, Task
from hqp.tasks.joint_compliance import InitialPosture
from hqp.tasks.rcm import RcmConfig
from hqp.tasks.references import ConstantPoint

#: the synthetic arms' gains, the paper's (configs/paper.yaml): the tip's stiffness [N/m] and
#: damping [N s/m], the RCM's, the posture's stiffness [N m/rad] and damping ratio [1/s]
SYNTHETIC_GAINS = {"tip": (700.0, 70.0), "rcm": (500.0, 50.0), "posture": (100.0, 30.0)}


def level_stacks(scenario: Scenario, levels: Sequence[int]) -> dict[int, Scenario]:
    """Scenarios with 1…6 levels: the scenario's own non-joint tasks, then Cartesian tasks on
    the frames of ``EXTRA_FRAMES`` holding their initial position; the joint compliance last
    from 3 levels on (so 3 levels is the paper's stack). External-torque compensation is
    dropped (it needs more levels than some stacks have)."""
    data = scenario.model_dump(mode="python")
    links = build_robot(scenario.robot).link_names
    stack = data["controller"]["stack"]
    joint = next((t for t in stack if t["type"] == "joint_compliance"), None)
    if joint is None:
        joint = {
            "name": "posture",
            "type": "joint_compliance",
            "stiffness": 100.0,
            "damping_ratio": 30.0,
            "reference": {"type": "initial"},
        }
    others = [t for t in stack if t["type"] != "joint_compliance"]
    others += [
        {
            "name": name,
            "type": "cartesian_impedance",
            "frame": links[index],
            "stiffness": 300.0,
            "damping": 30.0,
            "reference": {"type": "constant", "point": "initial"},
        }
        for index, name in EXTRA_FRAMES
        if index < len(links)
    ]
    data["controller"]["external_torque"] = None
    scenarios = {}
    for k in levels:
        data["controller"]["stack"] = others[:k] if k < 3 else [*others[: k - 1], joint]
        data["name"] = f"{scenario.name}_{k}_levels"
        try:
            scenarios[k] = parse_scenario(data, f"<{scenario.name}, {k} levels>")
        except ConfigError as error:
            progress(f"skipping {k} levels: {error}")
    return scenarios


def serial_arm(n: int, seed: int = 0, tool_length: float = 0.15) -> pin.Model:
    """A serial arm of n revolute joints with alternating axes (z, y, z, …), ~1.1 m long,
    random but plausible link inertias (rods of radius 6 cm, ~20 kg in all, heavier at the
    base, each ±20 %), armature 0.01 kg m², frames ``link_i``, ``flange`` and ``tool_tip``
    (``tool_length`` beyond the flange along its z axis)."""
    rng = np.random.default_rng(seed * 1000 + n)
    model = pin.Model()
    length, radius = 1.1 / n, 0.06
    parent, placement = 0, pin.SE3.Identity()
    for i in range(n):
        joint = pin.JointModelRZ() if i % 2 == 0 else pin.JointModelRY()
        jid = model.addJoint(parent, joint, placement, f"J{i + 1}")
        mass = 20.0 / n * 1.5 * (1.0 - 0.6 * i / n) * rng.uniform(0.8, 1.2)
        com = np.array([rng.normal(0, 0.005), rng.normal(0, 0.005), 0.5 * length])
        I_xx = mass * (3 * radius**2 + length**2) / 12.0
        inertia = np.diag([I_xx, I_xx, 0.5 * mass * radius**2]) * rng.uniform(0.8, 1.2, 3)
        model.appendBodyToJoint(jid, pin.Inertia(mass, com, inertia), pin.SE3.Identity())
        model.addFrame(pin.Frame(f"link_{i + 1}", jid, pin.SE3.Identity(), pin.FrameType.BODY))
        parent, placement = jid, pin.SE3(np.eye(3), np.array([0.0, 0.0, length]))
    for name, offset in ((FLANGE, length), (TOOL_TIP, length + tool_length)):
        frame = pin.Frame(
            name, parent, pin.SE3(np.eye(3), np.array([0.0, 0.0, offset])), pin.FrameType.OP_FRAME
        )
        model.addFrame(frame)
    model.armature = np.full(n, 0.01)
    return model


def synthetic_run(
    n: int, ticks: int, seed: int, scenario: Scenario
) -> tuple[Recording, Callable[[str], Controller]]:
    """A smooth random joint trajectory for the n-joint arm (q0 bent ±0.6 rad, each joint
    oscillating by ±0.1 rad at 0.2–0.5 Hz), and a factory of its controllers for a solver:
    tool tip 5 mm from its initial position, RCM with the trocar on the shaft 1 mm off its axis
    (in the scenario's formulation, if it has an RCM), joint compliance about q0, the gains
    ``SYNTHETIC_GAINS``."""
    tool_length = 0.15
    model = serial_arm(n, seed, tool_length)
    rec = _synthetic_trajectory(n, ticks, seed, scenario.simulation.control_period)
    q, qdot = rec.q, rec.qdot

    probe = RobotState(model, (TOOL_TIP, FLANGE)).update(q[0], np.zeros(n))
    tip, R = probe.frame_position(TOOL_TIP).copy(), probe.frame_rotation(TOOL_TIP).copy()
    trocar = tip - 0.4 * tool_length * R[:, 2] + 0.001 * R[:, 0]
    rcm = next((task for task in scenario.controller.stack if isinstance(task, RcmConfig)), None)
    formulation = rcm.formulation if rcm is not None else "distance"
    cc = scenario.controller

    def make(solver: str) -> Controller:
        state = RobotState(model, (TOOL_TIP, FLANGE), tool_length=tool_length, trocar=trocar)
        state.update(q[0], qdot[0])
        tasks = _synthetic_tasks(state, tip, formulation)
        return _synthetic_controller(solver, state, tasks, cc)

    return rec, make


def _synthetic_trajectory(n: int, ticks: int, seed: int, period: float) -> Recording:
    """The random joint trajectory of :func:`synthetic_run`, ``ticks`` ticks of ``period`` s
    (no external torque)."""
    rng = np.random.default_rng(seed * 1000 + n + 1)
    q0 = rng.uniform(-0.6, 0.6, n)
    amplitude, freq, phase = (
        rng.uniform(0.05, 0.1, n),
        rng.uniform(0.2, 0.5, n),
        rng.uniform(0, 6, n),
    )
    t = np.arange(ticks) * period
    arg = 2 * np.pi * freq[None, :] * t[:, None] + phase[None, :]
    q = q0 + amplitude * (np.sin(arg) - np.sin(phase))
    qdot = amplitude * 2 * np.pi * freq * np.cos(arg)
    return Recording(t, q, qdot, np.zeros_like(q), "synthetic", np.zeros_like(q))


def _synthetic_tasks(
    state: RobotState, tip: np.ndarray, formulation: Literal["distance", "vector"]
) -> list[Task]:
    """The synthetic arm's stack: tool tip held 5 mm from ``tip``, RCM in ``formulation``,
    posture at q0, with the gains ``SYNTHETIC_GAINS``."""
    (K_tip, D_tip), (K_rcm, D_rcm) = SYNTHETIC_GAINS["tip"], SYNTHETIC_GAINS["rcm"]
    K_posture, d_posture = SYNTHETIC_GAINS["posture"]
    return [
        CartesianImpedance(
            CartesianImpedance.Config(
                name="tool_tip",
                type="cartesian_impedance",
                stiffness=K_tip,
                damping=D_tip,
                reference=ConstantPoint(type="constant", point=(tip + 0.005).tolist()),
            ),
            state,
        ),
        Rcm(
            Rcm.Config(
                name="rcm",
                type="rcm",
                formulation=formulation,
                stiffness=K_rcm,
                damping=D_rcm,
            ),
            state,
        ),
        JointCompliance(
            JointCompliance.Config(
                name="posture",
                type="joint_compliance",
                stiffness=K_posture,
                damping_ratio=d_posture,
                reference=InitialPosture(type="initial"),
            ),
            state,
        ),
    ]


def _synthetic_controller(
    solver: str, state: RobotState, tasks: list[Task], cc: ControllerConfig
) -> Controller:
    """A controller of ``tasks`` with ``solver``, symmetric torque limits of
    ``SYNTHETIC_TORQUE_LIMIT`` and the scenario's rank tolerance (and QP settings)."""
    limit = np.full(state.n, SYNTHETIC_TORQUE_LIMIT)
    limits = TorqueLimits(-limit, limit)
    solver_obj = solver_from_config(solver, [task.dim for task in tasks], cc)
    return Controller(state, tasks, solver_obj, limits)


def _exponent(x: Sequence[float], y: Sequence[float]) -> float | None:
    """Slope of log y against log x (least squares): y ∝ x^slope."""
    if len(x) < 2:
        return None
    return float(np.polyfit(np.log(np.asarray(x, float)), np.log(np.asarray(y, float)), 1)[0])


def scaling(scenario: Scenario, rec: Recording, options: BenchOptions) -> dict:
    """Tick medians against levels and joints (all points interleaved), with the fitted
    exponents and the marginal costs (linear fits)."""
    warmup = min(options.warmup, max(rec.t.size - options.scaling_ticks, 0))
    ticks = min(options.scaling_ticks, rec.t.size - warmup)
    out: dict = {"levels": {}, "joints": {}, "ticks": ticks}
    points: dict[tuple[str, int, str], Timing] = {}
    for k, sc in level_stacks(scenario, options.levels).items():
        out["levels"][k] = {"stack": [f"{t.name} ({t.type})" for t in sc.controller.stack]}
        for solver in TIMED_SOLVERS:
            make = functools.partial(build_controller, sc, solver, backend="python")
            points["levels", k, solver] = Timing(make, rec, warmup, ticks)
    synthetic_warmup = 100
    for n in options.joints:
        rec_n, factory = synthetic_run(n, synthetic_warmup + ticks, options.seed, scenario)
        out["joints"][n] = {
            "stack": ["tool_tip (cartesian_impedance)", "rcm (rcm)", "posture (joint_compliance)"]
        }
        for solver in TIMED_SOLVERS:
            make = functools.partial(factory, solver)
            points["joints", n, solver] = Timing(make, rec_n, synthetic_warmup, ticks)
    progress(f"scaling: {len(points)} points, interleaved")
    interleave([job for timing in points.values() for job in timing.jobs])
    for (axis, x, solver), timing in points.items():
        stages, _, failures = timing.result()
        out[axis][x][solver] = {name: time_stats(v)["median"] for name, v in stages.items()}
        out[axis][x][solver]["solver_failures"] = failures
    fits: dict = {}
    slopes: dict = {}
    for axis in ("levels", "joints"):
        xs = sorted(out[axis])
        for solver in TIMED_SOLVERS:
            for stage in ("total", "solve"):
                ys = [out[axis][x][solver][stage] for x in xs]
                fits[f"{solver}_{stage}_vs_{axis}"] = _exponent(xs, ys)
                if len(xs) > 1:  # and the marginal cost: us per level, us per joint
                    slopes[f"{solver}_{stage}_us_per_{axis[:-1]}"] = float(np.polyfit(xs, ys, 1)[0])
    out["exponents"], out["linear_slopes"] = fits, slopes
    return out
