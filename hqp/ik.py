"""The initial posture from a tool pose: the tool tip at a point with the shaft along a
direction (through the trocar), found by inverse kinematics within the joint limits.

Damped least squares on the 6-D error [tip position; shaft-axis rotation], from a seed posture:
the axis error is ω = z × a_d (z the shaft's axis, a_d the wanted one), which has no component
about the shaft, so the roll about the shaft stays near the seed's; each step is clipped into
the joint range shrunk by ``margin``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .state import TOOL_TIP

#: [m], [rad]: the tip position and the shaft direction are solved to these
POSITION_TOLERANCE, AXIS_TOLERANCE = 1e-9, 1e-9
ITERATIONS = 300


def solve_tool_pose(
    model: pin.Model,
    tip: np.ndarray,
    axis: np.ndarray,
    seed: np.ndarray,
    margin: float = np.deg2rad(2.0),
) -> np.ndarray | None:
    """q [rad] with the tool tip at ``tip`` [m] (W) and the shaft (flange → tip) along ``axis``,
    within the joint limits less ``margin`` [rad], from ``seed`` [rad]; None if the iteration
    does not get there (out of reach, or only beyond the limits)."""
    data = model.createData()
    frame = model.getFrameId(TOOL_TIP)
    a_d = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    lower = model.lowerPositionLimit + margin
    upper = model.upperPositionLimit - margin
    q = np.clip(np.asarray(seed, dtype=float).copy(), lower, upper)
    for _ in range(ITERATIONS):
        pin.framesForwardKinematics(model, data, q)
        pose = data.oMf[frame]
        e_p = np.asarray(tip, dtype=float) - pose.translation
        e_a = np.cross(pose.rotation[:, 2], a_d)
        if np.linalg.norm(e_p) < POSITION_TOLERANCE and np.linalg.norm(e_a) < AXIS_TOLERANCE:
            return q
        J = pin.computeFrameJacobian(model, data, q, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        e = np.concatenate([e_p, e_a])
        dq = J.T @ np.linalg.solve(J @ J.T + 1e-10 * np.eye(6), e)
        q = np.clip(q + dq, lower, upper)
    return None


def shaft_offset(model: pin.Model, q: np.ndarray, trocar: np.ndarray) -> float:
    """Distance [m] from the trocar to the shaft segment (flange to tool tip) at q."""
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    a = data.oMf[model.getFrameId("flange")].translation
    b = data.oMf[model.getFrameId(TOOL_TIP)].translation
    ab = b - a
    s = min(max(float((trocar - a) @ ab / (ab @ ab)), 0.0), 1.0)
    return float(np.linalg.norm(trocar - (a + s * ab)))
