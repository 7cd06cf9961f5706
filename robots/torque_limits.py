"""The arm's torque limits [N m], as the metadata and the model give them, and the actuators
that already are the torque motors the loader would add (``robots.contract`` reads the rest)."""

from __future__ import annotations

import mujoco
import numpy as np

from .mjcf import element_name


def _is_torque_motor(mj, a: int) -> bool:
    """A direct torque actuator: no activation dynamics, a fixed gain, no bias."""
    return (
        mj.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_NONE
        and mj.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
        and mj.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
    )


def read_torque_limits(mj, joints, names, meta, fail) -> tuple[np.ndarray, dict[int, int]]:
    """[N m] per arm joint: the metadata's, else the smallest bound the model puts on the
    joint's torque (a torque motor's ctrlrange, an actuator's forcerange, the joint's
    actuatorfrcrange); and the actuators that already are those joints' torque motors."""
    n = len(joints)
    if meta.torque_limits is not None and len(meta.torque_limits) != n:
        fail(
            f"torque_limits in {fail.metadata}: expected {n} values [N m], got "
            f"{len(meta.torque_limits)}"
        )
    limits, kept = np.zeros(n), {}
    joint_acts = [a for a in range(mj.nu) if mj.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT]
    for i, (j, name) in enumerate(zip(joints, names, strict=True)):
        acts = [a for a in joint_acts if mj.actuator_trnid[a, 0] == j]
        bounds = []
        for a in acts:
            gear = float(mj.actuator_gear[a, 0])
            if _is_torque_motor(mj, a) and mj.actuator_ctrllimited[a]:
                bounds.append(
                    _symmetric(
                        mj.actuator_ctrlrange[a] * gear * mj.actuator_gainprm[a, 0],
                        f"actuator {element_name(mj, 'actuator', a)!r}'s ctrlrange",
                        fail,
                    )
                )
            if mj.actuator_forcelimited[a]:
                bounds.append(
                    _symmetric(
                        mj.actuator_forcerange[a] * gear,
                        f"actuator {element_name(mj, 'actuator', a)!r}'s forcerange",
                        fail,
                    )
                )
        if mj.jnt_actfrclimited[j]:
            bounds.append(
                _symmetric(mj.jnt_actfrcrange[j], f"joint {name!r}'s actuatorfrcrange", fail)
            )
        model_limit = min(bounds) if bounds else None
        if meta.torque_limits is not None:
            limits[i] = meta.torque_limits[i]
            if model_limit is not None and limits[i] > model_limit * (1.0 + 1e-12):
                fail(
                    f"torque_limits in {fail.metadata}: {limits[i]:g} N m for joint {name!r} is "
                    f"beyond the model's own bound ({model_limit:g} N m)"
                )
        elif model_limit is not None:
            limits[i] = model_limit
        else:
            fail(
                f"no torque limit for joint {name!r}: give it a <motor> with a ctrlrange, an "
                f"actuator with a forcerange, or torque_limits [N m] in {fail.metadata}"
            )
        if len(acts) == 1 and _keeps(mj, acts[0], limits[i]):
            kept[i] = acts[0]
    return limits, kept


def _symmetric(bounds: np.ndarray, what: str, fail) -> float:
    lo, hi = sorted(float(b) for b in bounds)
    if lo != -hi or hi <= 0.0:
        fail(f"{what} must be symmetric about 0 (a torque limit), got [{lo:g}, {hi:g}]")
    return hi


def _keeps(mj, a: int, limit: float) -> bool:
    """Whether actuator ``a`` is already the torque motor the loader would add: τ = ctrl,
    ctrl within ±limit, no narrower force limit, a name."""
    unit = mj.actuator_gear[a, 0] * mj.actuator_gainprm[a, 0] == 1.0
    ctrl = bool(mj.actuator_ctrllimited[a]) and list(mj.actuator_ctrlrange[a]) == [-limit, limit]
    force = not mj.actuator_forcelimited[a] or (
        mj.actuator_forcerange[a, 0] <= -limit and mj.actuator_forcerange[a, 1] >= limit
    )
    return (
        _is_torque_motor(mj, a)
        and unit
        and ctrl
        and force
        and bool(element_name(mj, "actuator", a))
    )
