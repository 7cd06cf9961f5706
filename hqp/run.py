"""Run a scenario in closed loop: log every control tick, summarise, write the outputs.

Everything measured here is measured on the plant (MuJoCo): the tool-tip position, the RCM
distance D (from the plant's flange and tool tip) and the contact's external torque. The
controller only supplies what it commanded and what it believed (task errors, q_d).
"""

from __future__ import annotations

import json
import math
import os
import platform
import time
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
from tqdm import tqdm

from tasks import CartesianImpedance, JointCompliance

from .build import build_controller, build_robot, initial_state
from .config import Scenario
from .errors import HqpError
from .sim import Plant

#: |q̇| above this many times the data sheet's velocity limit is taken as divergence
DIVERGENCE_VELOCITY_FACTOR = 10.0
#: a joint torque within this of its limit [N m] counts as at the limit
LIMIT_TOL = 1e-6
#: the collision window of the summary extends this long past the contact's end [s]
COLLISION_TAIL = 0.5
#: the posture must be back this long after the contact ends [s]
RECOVERY_DELAY = 2.0
#: MuJoCo's warnings after which it has reset the simulation to its initial state (a NaN or a
#: huge value in qpos, qvel or qacc): the run has diverged, whatever the state looks like now
_RESET_WARNINGS = {
    "qpos": mujoco.mjtWarning.mjWARN_BADQPOS,
    "qvel": mujoco.mjtWarning.mjWARN_BADQVEL,
    "qacc": mujoco.mjtWarning.mjWARN_BADQACC,
}


def segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance [m] from point p to the segment [a, b]."""
    ab = b - a
    s = min(max(float((p - a) @ ab / (ab @ ab)), 0.0), 1.0)
    return float(np.linalg.norm(p - (a + s * ab)))


@dataclass
class RunResult:
    """A run's log (arrays over control ticks), summary and why it stopped."""

    scenario: str
    solver: str
    log: dict[str, np.ndarray]
    summary: dict
    stop_reason: str
    task_names: list[str] = field(default_factory=list)

    @property
    def stable(self) -> bool:
        return bool(self.summary["stable"])


def simulate(
    scenario: Scenario,
    solver: str | None = None,
    duration: float | None = None,
    progress: bool = False,
) -> RunResult:
    """Simulate ``scenario`` in MuJoCo with its controller (``solver`` overrides the config's).

    The run stops early, keeping the log up to the last completed tick, when the plant diverges,
    the controller refuses a tick (``HqpError``, e.g. a measurement out of range) or on
    KeyboardInterrupt; ``stop_reason`` (also in the summary) says which, and when.
    ``simulation.noise`` adds seeded Gaussian noise to the (q, q̇) the controller receives.
    """
    sim = scenario.simulation
    duration = sim.duration if duration is None else duration
    robot = build_robot(scenario.robot)
    plant = Plant(scenario, robot)
    controller = build_controller(scenario, solver, robot)
    q0, v0 = initial_state(scenario)
    plant.reset(q0, v0)
    n, period, substeps = robot.nq, sim.control_period, sim.substeps
    ticks = round(duration / period)
    tip_task = next((t for t in controller.tasks if isinstance(t, CartesianImpedance)), None)
    posture = next((t for t in controller.tasks if isinstance(t, JointCompliance)), None)
    trocar = None if scenario.scene.trocar is None else np.array(scenario.scene.trocar)
    flange = plant.model.site("flange").id
    noise = sim.noise
    rng = np.random.default_rng(noise.seed) if noise is not None else None
    q_std = 0.0 if noise is None else math.radians(noise.q_std_deg)  # [rad]
    v_std = 0.0 if noise is None else math.radians(noise.qdot_std_deg_s)  # [rad/s]
    first_failure = None  # (t, message) of the first tick the solver reported not ok

    log = {
        "t": np.zeros(ticks),
        "q": np.zeros((ticks, n)),
        "qdot": np.zeros((ticks, n)),
        "tau_c": np.zeros((ticks, n)),
        "tau": np.zeros((ticks, n)),
        "tau_ext": np.zeros((ticks, n)),
        "tooltip": np.zeros((ticks, 3)),
        "tooltip_ref": np.full((ticks, 3), np.nan),
        "rcm_distance": np.full(ticks, np.nan),
        "q_d": np.full((ticks, n), np.nan),
        "clipped": np.zeros(ticks, dtype=bool),
        "solver_ok": np.ones(ticks, dtype=bool),
        "iterations": np.zeros((ticks, len(controller.tasks)), dtype=np.int32),
    }
    errors = {
        name: np.zeros((ticks, task.dim))
        for name, task in zip(controller.task_names, controller.tasks, strict=True)
    }
    # the RCM task's error has the dimension of its formulation; the joint task's is n
    stop_reason = "completed"
    velocity_bound = DIVERGENCE_VELOCITY_FACTOR * robot.velocity_limits
    done = 0
    start = time.perf_counter()
    bar = tqdm(
        total=ticks,
        desc=f"{scenario.name} [{controller.solver.name}]",
        unit="tick",
        disable=not progress,
        mininterval=0.5,
        leave=False,
    )
    try:
        for k in range(ticks):
            t = k * period
            q, v = plant.q, plant.qdot
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
                stop_reason = f"diverged at t = {t:.3f} s: non-finite joint state"
                break
            fast = np.abs(v) > velocity_bound
            if np.any(fast):
                j = int(np.argmax(fast))
                stop_reason = (
                    f"diverged at t = {t:.3f} s: joint {robot.joint_names[j]} at "
                    f"{math.degrees(v[j]):.0f} deg/s, "
                    f"over {DIVERGENCE_VELOCITY_FACTOR:g}x its limit"
                )
                break
            tau_ext = plant.external_torque()  # what the joint-torque sensors see
            q_meas, v_meas = q, v
            if rng is not None:
                q_meas = q + rng.normal(0.0, q_std, n)
                v_meas = v + rng.normal(0.0, v_std, n)
            out = controller.compute(t, q_meas, v_meas, tau_ext if controller.external else None)
            log["t"][k] = t
            log["q"][k], log["qdot"][k] = q, v
            log["tau_c"][k], log["tau"][k] = out.tau_c, out.tau
            log["tau_ext"][k] = tau_ext
            tip = plant.tool_tip()
            log["tooltip"][k] = tip
            if tip_task is not None:
                log["tooltip_ref"][k] = tip_task.reference(t)[0]
            if trocar is not None:
                log["rcm_distance"][k] = segment_distance(trocar, plant.data.site_xpos[flange], tip)
            if posture is not None:
                log["q_d"][k] = posture.desired(controller.state, t)
            log["clipped"][k] = out.clipped
            log["solver_ok"][k] = out.solution.ok
            if not out.solution.ok and first_failure is None:
                first_failure = f"t = {t:.3f} s: {out.solution.message or 'not ok'}"
            log["iterations"][k] = out.solution.iterations
            for name, term in zip(controller.task_names, out.terms, strict=True):
                errors[name][k] = term.error
            plant.step(out.tau_c, substeps, t)
            done = k + 1
            bar.update(1)
            reset = [key for key, w in _RESET_WARNINGS.items() if plant.data.warning[w].number]
            if reset:  # MuJoCo has already reset the state: the next tick would be from q0
                stop_reason = (
                    f"diverged at t = {done * period:.3f} s: MuJoCo found a bad {reset[0]} "
                    "and reset the simulation"
                )
                break
    except HqpError as error:
        stop_reason = f"controller stopped at t = {done * period:.3f} s: {error}"
    except KeyboardInterrupt:
        stop_reason = f"interrupted at t = {done * period:.3f} s"
    finally:
        bar.close()
    wall = time.perf_counter() - start
    log = {key: value[:done] for key, value in log.items()}
    for name, value in errors.items():
        log[f"error_{name}"] = value[:done]
    summary = summarize(
        scenario, controller.solver.name, log, duration, wall, done * substeps, stop_reason, robot
    )
    summary["solver_first_failure"] = first_failure
    if done:
        lo, hi = controller.limits.lower, controller.limits.upper
        tau_c = log["tau_c"]
        at_limit = np.any((tau_c <= lo + LIMIT_TOL) | (tau_c >= hi - LIMIT_TOL), axis=1)
        summary["torque_saturation_fraction"] = float(np.mean(at_limit))
        summary["torque_limit_violation_max_nm"] = float(
            max(np.max(lo - tau_c), np.max(tau_c - hi), 0.0)
        )
    summary["collisions"] = [  # how each obstacle was placed (see hqp.sim)
        {
            "link": ob.event.link,
            "lever_arm_m": float(ob.lever_arm),
            "stiffness_n_per_m": float(ob.stiffness),
        }
        for ob in plant.obstacles
        if ob.placed
    ]
    return RunResult(
        scenario.name, controller.solver.name, log, summary, stop_reason, controller.task_names
    )


def cpu_model() -> str:
    """The CPU's model name (Linux), else what ``platform`` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_description() -> str:
    """CPU, core count and Python of this machine, for the record of a measurement."""
    return f"{cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}"


def _max(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)] if x.size else x
    return float(np.max(x)) if x.size else None


def summarize(scenario, solver, log, duration, wall, steps, stop_reason, robot) -> dict:
    """The numbers of ``summary.json``; None where a quantity is not defined for the run."""
    t = log["t"]
    tip_error = (
        np.linalg.norm(log["tooltip_ref"] - log["tooltip"], axis=1) if t.size else np.zeros(0)
    )
    D = log["rcm_distance"]
    summary = {
        "scenario": scenario.name,
        "solver": solver,
        "duration_s": duration,
        "simulated_s": float(t[-1] + scenario.simulation.control_period) if t.size else 0.0,
        "ticks": int(t.size),
        "steps": int(steps),
        "wall_time_s": wall,
        "real_time_factor": (float(t.size) * scenario.simulation.control_period / wall)
        if wall > 0
        else None,
        "stable": stop_reason == "completed",
        "stop_reason": stop_reason,
        "rcm_distance_max_m": _max(D),
        "rcm_distance_max_before_collision_m": None,
        "rcm_distance_max_collision_m": None,
        "tooltip_error_max_m": _max(tip_error),
        "tooltip_error_rms_m": float(np.sqrt(np.nanmean(tip_error**2)))
        if np.any(np.isfinite(tip_error))
        else None,
        "collision_external_torque_peak_nm": None,
        "posture_deflection_max_deg": None,
        "posture_recovery_error_deg": None,
        # ticks with some joint at its torque limit (set by simulate), and those the controller
        # had to clip (the projector's way of meeting the limits)
        "torque_saturation_fraction": None,
        "clipped_fraction": float(np.mean(log["clipped"])) if t.size else None,
        "solver_failures": int(np.sum(~log["solver_ok"])),
        "tau_c_peak_nm": _max(np.abs(log["tau_c"]).max(axis=1)) if t.size else None,
        "machine": machine_description(),
    }
    summary["collision_windows_s"] = [[e.t_start, e.t_end] for e in scenario.events]
    if scenario.events:
        t0 = min(e.t_start for e in scenario.events)
        t1 = max(e.t_end for e in scenario.events)
        before = t < t0
        during = (t >= t0) & (t <= t1 + COLLISION_TAIL)
        contact = (t >= t0) & (t <= t1)
        summary["rcm_distance_max_before_collision_m"] = _max(D[before])
        summary["rcm_distance_max_collision_m"] = _max(D[during])
        summary["collision_external_torque_peak_nm"] = _max(np.abs(log["tau_ext"][contact]).ravel())
        deviation = np.rad2deg(np.abs(log["q"] - log["q_d"])).max(axis=1) if t.size else np.zeros(0)
        summary["posture_deflection_max_deg"] = _max(deviation[contact])
        # the last tick of a run that ends exactly RECOVERY_DELAY after the contact counts
        after = t >= t1 + RECOVERY_DELAY - 1.5 * scenario.simulation.control_period
        summary["posture_recovery_error_deg"] = _max(deviation[after])
    return summary


def write_outputs(result: RunResult, out: Path, figures: bool = True) -> None:
    """summary.json, log.npz and the paper's figures in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(result.summary, indent=2) + "\n")
    np.savez_compressed(out / "log.npz", **result.log)
    if figures:
        from .plots import paper_figures

        paper_figures(result, out)


def format_summary(summary: dict) -> str:
    """The summary as an aligned two-column table."""
    rows = []
    for key, value in summary.items():
        if isinstance(value, float):
            text = f"{value:.6g}"
        else:
            text = str(value)
        rows.append((key, text))
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)
