"""What ``hqp drive`` checks before it engages torque control, and the motion to the start.

In order (``hqp.arms.drive``): the host answers on libfranka's port (``reach``); libfranka
connects (``connect``: its own errors, e.g. another protocol version, in one line); the
scenario's robot is a Franka (``check_robot``); the controller's model is libfranka's
(``check_model``: mass matrix, Coriolis and, where libfranka gives one, gravity, at the
current posture); the arm is at the scenario's start posture or is moved there
(``start_error``, ``move_to_start``), and the hand-over is checked (joint error, RCM distance).
Each refusal is an ``ArmError``: one line, exit 2, nothing moved.
"""

from __future__ import annotations

import math
import socket
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from hqp.core.errors import ArmError

__all__ = [
    "FRANKA_MODELS",
    "FRANKA_PORT",
    "ModelCheck",
    "check_model",
    "check_robot",
    "connect",
    "reach",
    "realtime_kernel",
    "start_error",
]

#: libfranka's command port (fixed by the protocol)
FRANKA_PORT = 1337
#: the robots of ``robots/`` that are Franka arms
FRANKA_MODELS = ("panda", "fr3")


def reach(host: str, timeout: float = 3.0, port: int = FRANKA_PORT) -> None:
    """Refuse (``ArmError``) a host that does not accept a TCP connection on ``port`` within
    ``timeout`` [s] (libfranka itself waits far longer before it gives up)."""
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except ConnectionRefusedError:
        raise ArmError(
            f"{host} refused the connection on port {port}: is the robot's FCI activated in "
            "Desk (or the simulator running)?"
        ) from None
    except TimeoutError:
        raise ArmError(f"{host} did not answer on port {port} within {timeout:g} s") from None
    except OSError as error:
        raise ArmError(f"cannot reach {host} on port {port}: {error.strerror or error}") from None


def realtime_kernel() -> bool:
    """Whether this machine runs a real-time (PREEMPT_RT) kernel."""
    try:
        return Path("/sys/kernel/realtime").read_text().strip() == "1"
    except OSError:
        return False


def connect(host: str, realtime: bool):
    """pylibfranka's ``Robot`` at ``host`` (``realtime``: libfranka's ``kEnforce``, else
    ``kIgnore``); libfranka's refusal (another protocol version, FCI off) as one line."""
    franka = franka_module()
    reach(host)
    config = franka.RealtimeConfig.kEnforce if realtime else franka.RealtimeConfig.kIgnore
    try:
        return franka.Robot(host, config)
    except Exception as error:  # (FrankaException and its kinds, or RuntimeError)
        message = " ".join(str(error).split())
        raise ArmError(f"libfranka cannot connect to {host}: {message}") from None


def franka_module():
    """pylibfranka, or ``ArmError`` saying how to install it."""
    try:
        import pylibfranka
    except ImportError:
        raise ArmError(
            'pylibfranka is not installed: pip install -e ".[franka]" (Franka\'s client library)'
        ) from None
    return pylibfranka


def check_robot(robot_name: str, host: str) -> None:
    """Refuse a scenario whose robot is not a Franka: the arm at ``host`` answers libfranka."""
    if robot_name not in FRANKA_MODELS:
        raise ArmError(
            f"the scenario's robot is {robot_name!r}, but the arm at {host} answers libfranka: "
            f"a Franka ({' or '.join(FRANKA_MODELS)}); hqp drive runs a Franka scenario only"
        )


@dataclass(frozen=True)
class ModelCheck:
    """The controller's model against libfranka's at one posture (relative errors: the norm
    of the difference over the norm of libfranka's; gravity None where libfranka gives none)."""

    mass: float
    coriolis: float
    gravity: float | None
    tolerance: float

    @property
    def passed(self) -> bool:
        return max(self.mass, self.coriolis, self.gravity or 0.0) <= self.tolerance

    def numbers(self) -> dict:
        return {
            "model_check_mass_rel": self.mass,
            "model_check_coriolis_rel": self.coriolis,
            "model_check_gravity_rel": self.gravity,
            "model_check_tolerance": self.tolerance,
        }


def check_model(
    lib_model,
    state,
    model: pin.Model,
    armature: np.ndarray,
    tolerance: float,
    speed: float = 0.5,
) -> ModelCheck:
    """Compare the controller's ``model`` with libfranka's ``lib_model`` at ``state``'s q:
    M (the controller's less its rotor ``armature``, which libfranka's model does not have),
    C(q, q̇) q̇ at q̇ = ``speed`` [rad/s] on every joint, and g where libfranka's is not zero
    (a simulator may send none). ``ArmError`` where one differs by more than ``tolerance``."""
    data = model.createData()
    q = np.array(state.q, dtype=float)
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T - np.diag(armature)
    M_lib = np.array(lib_model.mass(state), dtype=float).reshape(model.nv, model.nv, order="F")
    g = pin.computeGeneralizedGravity(model, data, q).copy()
    v = np.full(model.nv, speed)
    c = pin.rnea(model, data, q, v, np.zeros(model.nv)) - g  # C(q, v) v
    saved = list(state.dq)
    state.dq = v.tolist()
    c_lib = np.array(lib_model.coriolis(state), dtype=float)
    state.dq = saved
    g_lib = np.array(lib_model.gravity(state), dtype=float)
    check = ModelCheck(
        _relative(M, M_lib), _relative(c, c_lib),
        None if not g_lib.any() else _relative(g, g_lib), tolerance,
    )  # fmt: skip
    if not check.passed:
        raise ArmError(
            f"the controller's model is not the arm's (libfranka's): mass matrix "
            f"{check.mass:.1%}, Coriolis {check.coriolis:.1%}"
            + ("" if check.gravity is None else f", gravity {check.gravity:.1%}")
            + f" apart, more than {tolerance:.0%}: check robot.model, robot.payload, the tool"
        )
    return check


def _relative(ours: np.ndarray, theirs: np.ndarray) -> float:
    return float(np.linalg.norm(ours - theirs) / max(np.linalg.norm(theirs), 1e-12))


def start_error(q: np.ndarray, q0: np.ndarray, joint_names) -> tuple[float, str]:
    """The largest |q − q0| [rad] and the joint it is at."""
    error = np.abs(np.asarray(q, float) - q0)
    j = int(np.argmax(error))
    return float(error[j]), joint_names[j]


def refuse_start(q: np.ndarray, q0: np.ndarray, joint_names, tolerance: float) -> None:
    """``ArmError`` where the arm is farther than ``tolerance`` [rad] from ``q0``."""
    error, joint = start_error(q, q0, joint_names)
    if error > tolerance:
        raise ArmError(
            f"the arm is {math.degrees(error):.1f} deg from the scenario's start posture at "
            f"{joint} (tolerance {math.degrees(tolerance):g} deg): move it there, or pass "
            "--move-to-start to have hqp drive move it first"
        )
