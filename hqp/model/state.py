"""RobotState: everything one control tick needs, computed once from (q, q̇).

Frames (one convention everywhere): world ``W``; the robot base ``B``; the flange ``F``; the tool
tip ``T``. Positions are in W [m]; frame Jacobians are 6 × n ``[v; ω]`` of the frame origin,
expressed in W axes (Pinocchio's LOCAL_WORLD_ALIGNED).

``update`` makes these calls, and no other Pinocchio algorithm runs in a tick:

- ``computeAllTerms``: forward kinematics, the joint Jacobians, ``M`` (CRBA, upper triangle) and
  ``h = C(q, q̇) q̇ + g(q)`` (RNEA with zero acceleration), in one pass;
- ``updateFramePlacements``: the operational frames (flange, tool tip) from the joint placements;
- ``getFrameJacobian`` for each registered frame read in the tick (on its first read; the tool
  tip's always, for the shaft): a copy out of the joint Jacobians already computed (no
  kinematics pass);
- Coal: one distance query between the tool shaft (a segment from flange to tool tip) and the
  trocar point, for the RCM task.

``M⁻¹`` comes from the Cholesky factor of ``M`` (n = 7, cheaper than Pinocchio's
``computeMinverse`` pass and needed anyway by the solvers).

This is the controller's hot path (once per tick, 1 kHz), so it avoids what costs time in
Python at n = 7 rather than flops: ``np.linalg``'s wrappers (~3–5 us per call, checks and
error-state contexts) give way to SciPy's direct LAPACK wrappers (~1 us), small Python objects
(the Coal transform, the shaft record) are allocated once and refilled. ``M``, ``M_chol``,
``M_inv`` and ``shaft`` are therefore valid until the next ``update``: copy what you keep.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

from hqp.core.errors import ControllerError, StateError
from hqp.model.inputs import as_measurement

__all__ = ["FLANGE", "TOOL_TIP", "RobotState", "ShaftGeometry", "StateError", "skew"]

TOOL_TIP = "tool_tip"
FLANGE = "flange"


def skew(v: np.ndarray) -> np.ndarray:
    """``[v]×`` such that ``skew(v) @ w == np.cross(v, w)``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


#: (3, 3, 3) with ``_SKEW @ v == skew(v)`` exactly (entries 0, ±1): one matmul in the tick
#: instead of building a nested list of numpy scalars.
_SKEW = np.zeros((3, 3, 3))
_SKEW[0, 1, 2] = _SKEW[1, 2, 0] = _SKEW[2, 0, 1] = -1.0
_SKEW[0, 2, 1] = _SKEW[1, 0, 2] = _SKEW[2, 1, 0] = 1.0


@dataclass
class ShaftGeometry:
    """The tool shaft against the trocar point, as the RCM task needs it (all in W).
    One instance per ``RobotState``, refilled by every ``update``.

    Attributes:
        distance: D [m], distance from the trocar point to the shaft segment (Coal).
        nearest_point: c [m], the point of the shaft nearest the trocar.
        trocar: p_T [m].
        axis: unit shaft axis (flange z, pointing from flange to tip).
        normal_axes: (2, 3) rows u₁, u₂ ⟂ axis (flange x and y).
        J_point: (3, n) translational Jacobian of the body-fixed point at c.
        J_angular: (3, n) angular Jacobian of the tool (link 7).
    """

    distance: float
    nearest_point: np.ndarray
    trocar: np.ndarray
    axis: np.ndarray
    normal_axes: np.ndarray
    J_point: np.ndarray
    J_angular: np.ndarray


class RobotState:
    """Kinematic and dynamic quantities of one tick, for the controller's model.

    Args:
        model: Pinocchio model of the controller (may differ from the plant's).
        frames: names of the operational frames whose placement and Jacobian tasks read.
        tool_length: shaft length [m] from the flange along flange z to the tool tip.
        trocar: trocar point p_T in W [m], or None when no RCM task is used.
    """

    def __init__(
        self,
        model: pin.Model,
        frames: Iterable[str] = (TOOL_TIP,),
        tool_length: float | None = None,
        trocar: np.ndarray | None = None,
    ) -> None:
        self.model = model
        self.data = model.createData()
        self.n = model.nv
        names = list(dict.fromkeys([*frames, TOOL_TIP]))
        for name in names:
            if not model.existFrame(name):
                raise StateError(f"frame {name!r} is not in the robot model")
        self._frame_ids = {name: model.getFrameId(name) for name in names}
        self._jacobians = {name: np.zeros((6, self.n)) for name in names}
        # Views of Pinocchio's data, taken once: its arrays are fixed-size members that every
        # pass overwrites in place, so the views stay live (each ``data.oMf[i].translation``
        # or ``data.M`` lookup costs ~0.3 us through the bindings). ``self.data`` keeps them
        # alive.
        self._data_M, self._data_nle = self.data.M, self.data.nle
        poses = {name: self.data.oMf[fid] for name, fid in self._frame_ids.items()}
        self._rotations = {name: pose.rotation for name, pose in poses.items()}
        self._positions = {name: pose.translation for name, pose in poses.items()}
        self.trocar = None if trocar is None else np.asarray(trocar, dtype=float).copy()
        self.shaft: ShaftGeometry | None = None
        self.tool_length = None if tool_length is None else float(tool_length)
        if self.trocar is not None:
            if self.tool_length is None or self.tool_length <= 0.0:
                raise StateError("the RCM needs the tool length (> 0 m)")
            # A zero-radius capsule is the shaft's axis segment; the trocar is a point.
            self._shaft = coal.Capsule(0.0, self.tool_length)
            self._point = coal.Sphere(0.0)
            self._distance = coal.ComputeDistance(self._shaft, self._point)
            self._request = coal.DistanceRequest()
            self._result = coal.DistanceResult()
            self._trocar_tf = coal.Transform3s(np.eye(3), self.trocar)
            self._shaft_tf = coal.Transform3s()  # the shaft's pose, set in place every tick
            self._half_length = 0.5 * self.tool_length
        self.q = np.zeros(self.n)
        self.v = np.zeros(self.n)
        self.M = np.eye(self.n)
        self.M_chol = np.eye(self.n)
        self.M_inv = np.eye(self.n)
        self.h = np.zeros(self.n)
        # flat index of M[min(i, j), max(i, j)] for every (i, j): one ``take`` mirrors the
        # upper triangle Pinocchio's CRBA guarantees into a full symmetric M
        i, j = np.indices((self.n, self.n))
        self._upper = np.minimum(i, j) * self.n + np.maximum(i, j)
        self._zeros = np.zeros(self.n)

    # -- the tick ---------------------------------------------------------------------------
    def update(self, q: np.ndarray, v: np.ndarray, *, validate: bool = True) -> RobotState:
        """Recompute everything for joint positions q [rad] and velocities v [rad/s].

        ``validate=False``: the caller has checked that q and v are finite float arrays of
        shape (n,) (the controller does, once per tick, against the joints' ranges)."""
        if validate:
            q, v = self.validated(q, v)
        model, data = self.model, self.data
        self.q[:] = q
        self.v[:] = v
        pin.computeAllTerms(model, data, q, v)
        pin.updateFramePlacements(model, data)
        self._data_M.take(self._upper, out=self.M)
        # LAPACK directly: potrf (clean=1 zeroes the upper triangle, as np.linalg.cholesky),
        # trtri for L⁻¹; M⁻¹ = L⁻ᵀ L⁻¹ is exactly symmetric.
        L, info = lapack.dpotrf(self.M, lower=1)
        if info:
            raise ControllerError(
                f"the model's joint-space inertia M(q) is not positive definite at q = {self.q}"
            )
        L_inv, _ = lapack.dtrtri(L, lower=1)  # L is non-singular: potrf succeeded
        self.M_chol = L
        self.M_inv = L_inv.T @ L_inv
        self.h = self._data_nle.copy()
        self._jacobians.clear()  # recomputed on first read: most ticks read only some frames
        if self.trocar is not None:
            self._update_shaft()
        return self

    def validated(self, q, v) -> tuple[np.ndarray, np.ndarray]:
        """q, v as float64 arrays of shape (n,) with finite entries, else ``StateError`` (what
        an input may be: ``hqp.model.inputs``)."""
        q, v = as_measurement(q, self.n, "q"), as_measurement(v, self.n, "qdot")
        # x·0 is 0 for a finite x and NaN for NaN or ±inf: one dot product per vector tests
        # all its entries (np.isfinite(...).all() costs twice as much; vdot does not warn)
        if not math.isfinite(np.vdot(q, self._zeros) + np.vdot(v, self._zeros)):
            raise StateError(f"non-finite measurement: q={q}, qdot={v}")
        return q, v

    def _update_shaft(self) -> None:
        R, p_tip = self._rotations[TOOL_TIP], self._positions[TOOL_TIP]
        axis = R[:, 2]
        # Coal's capsule is centred on its frame, along its z axis.
        tf = self._shaft_tf
        tf.setRotation(R)
        tf.setTranslation(p_tip - self._half_length * axis)
        self._result.clear()
        distance = self._distance(tf, self._trocar_tf, self._request, self._result)
        c = self._result.getNearestPoint1()  # a new array
        J_tip = self.frame_jacobian(TOOL_TIP)
        J_angular = J_tip[3:]
        # v_c = v_T + ω × (c − p_T)  ⇒  J_c = J_v − [c − p_T]× J_ω
        J_point = J_tip[:3] - (_SKEW @ (c - p_tip)) @ J_angular
        distance = float(max(distance, 0.0))
        normal_axes = R[:, :2].T  # like axis, a view valid until the next update
        shaft = self.shaft
        if shaft is None:
            trocar = self.trocar
            assert trocar is not None  # (the shaft is only updated with a trocar)
            self.shaft = ShaftGeometry(distance, c, trocar, axis, normal_axes, J_point, J_angular)
            return
        shaft.distance, shaft.nearest_point, shaft.axis = distance, c, axis
        shaft.normal_axes, shaft.J_point, shaft.J_angular = normal_axes, J_point, J_angular

    def gravity(self) -> np.ndarray:
        """ĝ(q) [N m] alone (an extra Pinocchio pass; ``h`` already holds Ĉq̇ + ĝ)."""
        return pin.computeGeneralizedGravity(self.model, self.data, self.q).copy()

    # -- what tasks read --------------------------------------------------------------------
    def frame_position(self, name: str) -> np.ndarray:
        """Origin of frame ``name`` in W [m] (a view, valid until the next update)."""
        return self._positions[name]

    def frame_rotation(self, name: str) -> np.ndarray:
        """Orientation of frame ``name`` in W, (3, 3) (a view, valid until the next update)."""
        return self._rotations[name]

    def frame_bias_acceleration(self, name: str) -> np.ndarray:
        """J̇q̇ of frame ``name``'s origin in W [m/s²]: its classical acceleration at q̈ = 0
        (``computeAllTerms`` already ran the zero-acceleration pass)."""
        return pin.getFrameClassicalAcceleration(
            self.model, self.data, self._frame_ids[name], pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        ).linear

    def frame_jacobian(self, name: str) -> np.ndarray:
        """(6, n) ``[v; ω]`` Jacobian of frame ``name``'s origin, in W axes."""
        J = self._jacobians.get(name)
        if J is None:
            J = self._jacobians[name] = pin.getFrameJacobian(
                self.model, self.data, self._frame_ids[name], pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
            )
        return J

    @property
    def frames(self) -> tuple[str, ...]:
        return tuple(self._frame_ids)
