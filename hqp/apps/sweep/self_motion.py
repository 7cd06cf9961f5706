"""The self-motion at a tool pose (``hqp sweep --elbow``): the postures of a 7-joint arm that
keep the tool tip's pose (position and orientation) where it is, and the elbow angle that
parametrises them.

The curve is traced from q0 both ways along the null space of the tip's 6 × 7 Jacobian, each
step corrected back onto the pose (damped least squares on ``log6``), until a joint would come
within ``IK_MARGIN`` of its limit or the pose cannot be kept. The elbow angle ψ is the angle of
the elbow (joint 4's origin) about the shoulder-wrist line (joint 2's origin to joint 6's),
measured from the plane through that line and the base's z axis: it turns monotonically along
the curve of an arm whose shoulder and wrist are spherical (the iiwa's, the Panda's nearly).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from hqp.model.state import TOOL_TIP

#: [rad] a posture of the curve stays this far inside the joint limits (as the trocar's IK)
IK_MARGIN = math.radians(2.0)
#: [rad] the joint-space length of one step along the curve
STEP = 0.01
#: at most this many steps each way
MAX_STEPS = 1500
#: the joints whose origins are the shoulder, the elbow and the wrist (Pinocchio's joint ids)
SHOULDER, ELBOW, WRIST = 2, 4, 6


def pose_ik(robot, q: np.ndarray, target: pin.SE3, iterations: int = 50) -> np.ndarray | None:
    """q near ``q`` [rad] with the tool tip at ``target``, within the joint limits less
    IK_MARGIN; None if the damped least squares do not converge from there."""
    model = robot.pin_model
    data = model.createData()
    fid = model.getFrameId(TOOL_TIP)
    lower, upper = robot.q_lower + IK_MARGIN, robot.q_upper - IK_MARGIN
    q = np.asarray(q, dtype=float).copy()
    for _ in range(iterations):
        pin.framesForwardKinematics(model, data, q)
        error = data.oMf[fid].actInv(target)
        e = pin.log6(error).vector  # [v; ω] in the tip frame
        if np.linalg.norm(e[:3]) < 1e-9 and np.linalg.norm(e[3:]) < 1e-8:
            return q if np.all(q >= lower) and np.all(q <= upper) else None
        J = pin.computeFrameJacobian(model, data, q, fid, pin.ReferenceFrame.LOCAL)
        J = pin.Jlog6(error.inverse()) @ J
        q = q + J.T @ np.linalg.solve(J @ J.T + 1e-8 * np.eye(6), e)
    return None


def elbow_angle(robot, q: np.ndarray) -> float:
    """ψ [rad] of posture q (module docstring)."""
    model = robot.pin_model
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    s, e, w = (data.oMi[j].translation for j in (SHOULDER, ELBOW, WRIST))
    u = (w - s) / np.linalg.norm(w - s)
    z = np.array([0.0, 0.0, 1.0])
    ref = z - (z @ u) * u
    if np.linalg.norm(ref) < 1e-9:  # (the shoulder-wrist line vertical: the base's x instead)
        x = np.array([1.0, 0.0, 0.0])
        ref = x - (x @ u) * u
    ref /= np.linalg.norm(ref)
    p = (e - s) - ((e - s) @ u) * u
    return float(math.atan2(u @ np.cross(ref, p), ref @ p))


def _null_direction(robot, q: np.ndarray, previous: np.ndarray | None) -> np.ndarray:
    """The unit joint-space direction that keeps the tip's pose, continuing ``previous``."""
    model = robot.pin_model
    data = model.createData()
    fid = model.getFrameId(TOOL_TIP)
    J = pin.computeFrameJacobian(model, data, q, fid, pin.ReferenceFrame.LOCAL)
    n = np.linalg.svd(J)[2][-1]
    return n if previous is None or n @ previous >= 0.0 else -n


def self_motion(robot, q0: np.ndarray) -> list[tuple[float, np.ndarray]]:
    """(ψ, q) along the self-motion through q0 within the joint limits less IK_MARGIN,
    sorted by ψ (module docstring)."""
    model = robot.pin_model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q0)
    target = data.oMf[model.getFrameId(TOOL_TIP)].copy()
    curve = [(elbow_angle(robot, q0), np.asarray(q0, dtype=float).copy())]
    first = _null_direction(robot, q0, None)
    for sign in (1.0, -1.0):
        q, direction = curve[0][1], sign * first
        for _ in range(MAX_STEPS):
            direction = _null_direction(robot, q, direction)
            moved = pose_ik(robot, q + STEP * direction, target)
            if moved is None:
                break
            q = moved
            curve.append((elbow_angle(robot, q), q))
    return sorted(curve, key=lambda point: point[0])


def posture_at(curve: list[tuple[float, np.ndarray]], psi: float) -> np.ndarray:
    """The posture of ``curve`` (``self_motion``) whose ψ is nearest ``psi``."""
    angles = np.array([point[0] for point in curve])
    return curve[int(np.argmin(np.abs(angles - psi)))][1].copy()
