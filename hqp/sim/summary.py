"""The numbers of a run's ``summary.json``, from its log (``hqp.sim.runlog``).

Everything is measured on the plant; None where a quantity is not defined for the run (no
collision, no RCM task, no tick).
"""

from __future__ import annotations

import os
import platform
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from hqp.config.scenario import Scenario, SimulationConfig
    from hqp.core.contract import TorqueLimits
    from hqp.robots import RobotDescription
    from hqp.sim.link import Fieldbus

#: a joint torque within this of its limit [N m] counts as at the limit
LIMIT_TOL = 1e-6
#: the collision window of the summary extends this long past the contact's end [s]
COLLISION_TAIL = 0.5
#: the posture must be back this long after the contact ends [s]
RECOVERY_DELAY = 2.0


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


def summarize(
    scenario: Scenario,
    solver: str,
    log: dict[str, np.ndarray],
    duration: float,
    wall: float,
    steps: int,
    stop_reason: str,
) -> dict:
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
        # an interrupted run is neither: null, and ``interrupted`` says why
        "stable": None if _interrupted(stop_reason) else stop_reason == "completed",
        "interrupted": _interrupted(stop_reason),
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
        summary.update(_collision_numbers(scenario, log))
    return summary


def _interrupted(stop_reason: str) -> bool:
    """Whether a run with this stop reason was cut short by a KeyboardInterrupt."""
    return stop_reason.startswith("interrupted")


def _collision_numbers(scenario: Scenario, log: dict[str, np.ndarray]) -> dict:
    """D before and during the collisions, the contact's torque peak, the posture's deflection
    during the contact and its error RECOVERY_DELAY after it."""
    t, D = log["t"], log["rcm_distance"]
    t0 = min(e.t_start for e in scenario.events)
    t1 = max(e.t_end for e in scenario.events)
    before = t < t0
    during = (t >= t0) & (t <= t1 + COLLISION_TAIL)
    contact = (t >= t0) & (t <= t1)
    deviation = np.rad2deg(np.abs(log["q"] - log["q_d"])).max(axis=1) if t.size else np.zeros(0)
    # the last tick of a run that ends exactly RECOVERY_DELAY after the contact counts
    after = t >= t1 + RECOVERY_DELAY - 1.5 * scenario.simulation.control_period
    return {
        "rcm_distance_max_before_collision_m": _max(D[before]),
        "rcm_distance_max_collision_m": _max(D[during]),
        "collision_external_torque_peak_nm": _max(np.abs(log["tau_ext"][contact]).ravel()),
        "posture_deflection_max_deg": _max(deviation[contact]),
        "posture_recovery_error_deg": _max(deviation[after]),
    }


def joint_limit_numbers(log: dict[str, np.ndarray], robot: RobotDescription) -> dict:
    """How close the plant's joints came to their ranges and velocity limits (the data sheet's,
    not the controller's margins): the largest excess beyond a range [deg] (0 if none), the
    smallest distance to a limit [deg] (negative beyond it), the largest |q̇| over its limit, and
    the joints of the last two."""
    q, qdot = log["q"], log["qdot"]
    if not q.size:
        return {
            "joint_limit_excess_max_deg": None,
            "joint_limit_margin_min_deg": None,
            "joint_limit_margin_min_joint": None,
            "joint_velocity_ratio_max": None,
            "joint_velocity_ratio_joint": None,
        }
    margin = np.minimum(q - robot.q_lower, robot.q_upper - q)  # (ticks, n) [rad]
    ratio = np.abs(qdot) / robot.velocity_limits
    return {
        "joint_limit_excess_max_deg": float(np.rad2deg(max(-margin.min(), 0.0))),
        "joint_limit_margin_min_deg": float(np.rad2deg(margin.min())),
        "joint_limit_margin_min_joint": robot.joint_names[int(margin.min(axis=0).argmin())],
        "joint_velocity_ratio_max": float(ratio.max()),
        "joint_velocity_ratio_joint": robot.joint_names[int(ratio.max(axis=0).argmax())],
    }


def torque_limit_numbers(log: dict[str, np.ndarray], limits: TorqueLimits) -> dict:
    """How often some joint was at its torque limit, and by how much any limit was exceeded."""
    if not log["t"].size:
        return {}
    lo, hi = limits.lower, limits.upper
    tau_c = log["tau_c"]
    at_limit = np.any((tau_c <= lo + LIMIT_TOL) | (tau_c >= hi - LIMIT_TOL), axis=1)
    return {
        "torque_saturation_fraction": float(np.mean(at_limit)),
        "torque_limit_violation_max_nm": float(max(np.max(lo - tau_c), np.max(tau_c - hi), 0.0)),
    }


def fixture_penetration(log: dict[str, np.ndarray], tasks) -> float | None:
    """The largest violation [m] of any inequality task's rows h ≥ 0 over the run (in the
    controller's model: its ``value_<task>``), 0 if none was violated; None without one."""
    fixtures = [task.name for task in tasks if task.is_inequality]
    if not fixtures:
        return None
    worst = [max(0.0, -float(log[f"value_{name}"].min(initial=0.0))) for name in fixtures]
    return max(worst)


def link_numbers(sim: SimulationConfig, link: Fieldbus, done: int) -> dict:
    """What the fieldbus model did over the ``done`` ticks run: the latencies [s] and the
    command packets lost (``packets_lost``), beside the configured loss."""
    period, config = sim.control_period, sim.link
    return {
        "command_latency_s": config.command_latency * period,
        "measurement_latency_s": config.measurement_latency * period,
        "packet_loss": config.packet_loss,
        "packets_lost": link.packets_lost(done),
    }
