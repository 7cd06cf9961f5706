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

from hqp.model.state import TOOL_TIP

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


#: seeded random starts of the reach's ascent, besides the neutral posture and the middle of the
#: ranges; its iterations per start
REACH_STARTS, REACH_ITERATIONS = 8, 80
_REACH_CACHE: dict[bytes, tuple[np.ndarray, float]] = {}


def arm_reach(model: pin.Model) -> tuple[np.ndarray, float]:
    """The shoulder [m] (W) and the reach [m]: the largest distance from it to the tool tip over
    the postures within the joint ranges.

    The shoulder is the second joint's origin, moved onto the first joint's axis if it lies off
    it: the first joint then turns the arm about an axis through it, which keeps every distance
    to it, so the reach is a function of the other joints. It is maximised by projected gradient
    ascent (the gradient of |tip − shoulder| is eᵀ J_tip, e the unit vector to the tip) from the
    neutral posture (the stretched arm, for the iiwa: there the gradient is zero and the reach
    is the stretched arm's length), from the middle of the ranges and from ``REACH_STARTS``
    seeded random postures; the best is kept (cached per model, the ascent takes ~50 ms)."""
    key = model.saveToString().encode()  # (the model's whole description: placements, limits)
    if key in _REACH_CACHE:
        centre, reach = _REACH_CACHE[key]
        return centre.copy(), reach
    data = model.createData()
    frame = model.getFrameId(TOOL_TIP)
    lower, upper = model.lowerPositionLimit, model.upperPositionLimit
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    centre = data.oMi[min(2, model.njoints - 1)].translation.copy()
    axis_point, axis = data.oMi[1].translation, data.oMi[1].rotation @ _joint_axis(model, 1)
    off_axis = (centre - axis_point) - axis * ((centre - axis_point) @ axis)
    if np.linalg.norm(off_axis) > 1e-12:
        centre = centre - off_axis

    def distance(q: np.ndarray) -> float:
        pin.framesForwardKinematics(model, data, q)
        return float(np.linalg.norm(data.oMf[frame].translation - centre))

    rng = np.random.default_rng(0)
    starts = [np.clip(pin.neutral(model), lower, upper), 0.5 * (lower + upper)]
    starts += [rng.uniform(lower, upper) for _ in range(REACH_STARTS)]
    best = 0.0
    for q in starts:
        f, step = distance(q), 0.5  # [m], [rad]
        for _ in range(REACH_ITERATIONS):
            tip = data.oMf[frame].translation
            J = pin.computeFrameJacobian(
                model, data, q, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
            )[:3]
            gradient = J.T @ ((tip - centre) / max(f, 1e-12))
            norm = float(np.linalg.norm(gradient))
            if norm < 1e-12:
                break
            trial = np.clip(q + step * gradient / norm, lower, upper)
            f_trial = distance(trial)
            if f_trial > f:
                q, f, step = trial, f_trial, min(2.0 * step, 1.0)
            else:
                distance(q)  # (back to q's frames for the next gradient)
                step *= 0.5
                if step < 1e-6:
                    break
        best = max(best, f)
    _REACH_CACHE[key] = (centre, best)
    return centre.copy(), best


def _joint_axis(model: pin.Model, joint: int) -> np.ndarray:
    """The axis of a revolute joint in its own frame."""
    motion = model.joints[joint].shortname()
    if motion.endswith(("RX", "RY", "RZ")):
        return np.eye(3)["XYZ".index(motion[-1])]
    return np.asarray(model.joints[joint].extract().axis, dtype=float).copy()
