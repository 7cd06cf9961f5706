"""The controller: state update, the stack's terms, a solver, and the compensation (eq. 2).

    τ_c = τ + ĥ(q, q̇),   ĥ = Ĉ(q, q̇) q̇ + ĝ(q)   (from the controller's model, not the plant)

then clipped to the actuators' range (the actuator saturates anyway; the clipping is recorded
so a run reports how often it happened).
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tasks import Task, TaskTerm

from .disturbance import ExternalTorqueCompensation
from .errors import ControllerError
from .linalg import DEFAULT_RANK_TOL
from .solver import Dynamics, Solution, TorqueLimits
from .state import RobotState, StateError

#: solver name (YAML ``controller.solver``) → "module:Class"; imported on first use so that a
#: run with the projector does not import the QP solver.
SOLVERS: dict[str, str] = {
    "projector": "hqp.projector:ProjectorSolver",
    "cascade_qp": "hqp.cascade:CascadeQPSolver",
}


def solver_class(name: str) -> type:
    """The class registered as ``name`` in ``SOLVERS``."""
    if name not in SOLVERS:
        raise ControllerError(f"unknown solver {name!r}; available: {', '.join(SOLVERS)}")
    module, cls = SOLVERS[name].split(":")
    return getattr(importlib.import_module(module), cls)


#: [rad] a measured q may lie this far outside the joint's range before the controller refuses
#: it: the plant's joint limits are soft (a joint pressed into its stop passes it; 0.8 deg was
#: measured on A5 in paper.yaml's collision), a real arm's hard stops are a few degrees out.
Q_RANGE_TOLERANCE = float(np.deg2rad(2.0))
#: a measured |q̇| above this many times the data sheet's velocity limit is refused: the drives
#: cannot reach it, so it is a sensor fault or a runaway (``hqp.run`` stops a run at 10x)
VELOCITY_RANGE_FACTOR = 2.0


class MeasurementError(StateError):
    """A measured q [rad] or q̇ [rad/s] the controller refuses: not finite, or out of range.

    Attributes:
        quantity: "q" or "qdot".
        joint: the joint's name (e.g. "A4").
        value: the measured value [rad or rad/s].
    """

    def __init__(self, message: str, quantity: str, joint: str, value: float) -> None:
        super().__init__(message)
        self.quantity, self.joint, self.value = quantity, joint, value


@dataclass(frozen=True)
class JointRanges:
    """What a measurement may be: q within [q_lower − q_tolerance, q_upper + q_tolerance] [rad]
    and |q̇| ≤ velocity_factor · velocity [rad/s], per joint; ``names`` for the messages."""

    names: tuple[str, ...]
    q_lower: np.ndarray
    q_upper: np.ndarray
    velocity: np.ndarray
    q_tolerance: float = Q_RANGE_TOLERANCE
    velocity_factor: float = VELOCITY_RANGE_FACTOR

    def __post_init__(self) -> None:
        # the bounds of the fast path, computed once: (n,) each
        object.__setattr__(self, "_lo", self.q_lower - self.q_tolerance)
        object.__setattr__(self, "_hi", self.q_upper + self.q_tolerance)
        object.__setattr__(self, "_vmax", self.velocity_factor * self.velocity)

    def check(self, q: np.ndarray, qdot: np.ndarray) -> None:
        """Raise ``StateError`` (wrong shape) or ``MeasurementError`` naming the first bad joint."""
        if (
            q.shape == self._lo.shape
            and qdot.shape == self._lo.shape
            and (self._lo <= q).all()
            and (q <= self._hi).all()
            and (np.abs(qdot) <= self._vmax).all()
        ):
            return  # the usual tick: everything in range (NaN fails every comparison)
        n = len(self.names)
        if q.shape != (n,) or qdot.shape != (n,):
            raise StateError(f"expected q and qdot of shape ({n},), got {q.shape} and {qdot.shape}")
        for quantity, x in (("q", q), ("qdot", qdot)):
            bad = ~np.isfinite(x)
            if np.any(bad):
                j = int(np.argmax(bad))
                raise MeasurementError(
                    f"non-finite measurement: {quantity} of joint {self.names[j]} = {x[j]}",
                    quantity,
                    self.names[j],
                    float(x[j]),
                )
        tol = self.q_tolerance
        outside = (q < self.q_lower - tol) | (q > self.q_upper + tol)
        if np.any(outside):
            j = int(np.argmax(outside))
            raise MeasurementError(
                f"measured q of joint {self.names[j]} = {np.rad2deg(q[j]):.2f} deg is outside "
                f"its range [{np.rad2deg(self.q_lower[j]):g}, {np.rad2deg(self.q_upper[j]):g}] "
                f"deg by more than {np.rad2deg(tol):g} deg",
                "q",
                self.names[j],
                float(q[j]),
            )
        fast = np.abs(qdot) > self.velocity_factor * self.velocity
        if np.any(fast):
            j = int(np.argmax(fast))
            raise MeasurementError(
                f"measured qdot of joint {self.names[j]} = {np.rad2deg(qdot[j]):.1f} deg/s is "
                f"over {self.velocity_factor:g}x its velocity limit "
                f"({np.rad2deg(self.velocity[j]):.0f} deg/s)",
                "qdot",
                self.names[j],
                float(qdot[j]),
            )


@dataclass
class ControlOutput:
    """One tick's result.

    Attributes:
        tau_c: (n,) commanded joint torque [N m], within the limits.
        tau: (n,) the hierarchy's task torque τ (eq. 3), before compensation and clipping.
        h: (n,) the compensation ĥ added.
        terms: each task's (J, F, error).
        solution: the solver's answer (levels, status).
        clipped: whether τ + ĥ had to be clipped to the limits.
    """

    tau_c: np.ndarray
    tau: np.ndarray
    h: np.ndarray
    terms: list[TaskTerm]
    solution: Solution
    clipped: bool


class Controller:
    """A strict task hierarchy for a torque-controlled arm.

    Args:
        state: the controller model's RobotState (frames and trocar registered).
        tasks: the stack, highest priority first.
        solver: an object with ``solve(terms, dynamics) -> Solution``.
        limits: the joint-torque box on τ_c [N m].
        gravity, coriolis: which parts of ĥ to add (eq. 2).
        external: optional compensation of the measured external torque (``hqp.disturbance``).
        ranges: the joints' ranges; a measurement outside them is refused (``MeasurementError``)
            instead of acted on. None: only non-finite values are refused (``RobotState``).
    """

    def __init__(
        self,
        state: RobotState,
        tasks: Sequence[Task],
        solver,
        limits: TorqueLimits,
        gravity: bool = True,
        coriolis: bool = True,
        external: ExternalTorqueCompensation | None = None,
        rank_tol: float = DEFAULT_RANK_TOL,
        ranges: JointRanges | None = None,
    ) -> None:
        self.state = state
        self.tasks = list(tasks)
        self.solver = solver
        self.limits = limits
        self.gravity = gravity
        self.coriolis = coriolis
        self.external = external
        self.rank_tol = rank_tol
        self.ranges = ranges
        self.last: ControlOutput | None = None

    @property
    def task_names(self) -> list[str]:
        return [task.name for task in self.tasks]

    def reset(self) -> None:
        for task in self.tasks:
            task.reset()
        if self.external is not None:
            self.external.reset()
        self.last = None

    #: (n,) viscous joint friction [N m s/rad] the controller compensates (ĥ += b q̇), or None
    friction: np.ndarray | None = None

    def compensation(self) -> np.ndarray:
        """ĥ of eq. (2) from the updated state, plus the known joint friction b q̇ if any."""
        st = self.state
        if self.gravity and self.coriolis:
            h = st.h
        elif not (self.gravity or self.coriolis):
            h = np.zeros(st.n)
        else:
            g = st.gravity()  # an extra RNEA pass, only when one of the two terms is off
            h = g if self.gravity else st.h - g
        return h if self.friction is None else h + self.friction * st.v

    def compute(
        self, t: float, q: np.ndarray, qdot: np.ndarray, tau_ext: np.ndarray | None = None
    ) -> ControlOutput:
        """The torque for time t [s], joint positions q [rad] and velocities qdot [rad/s].

        ``tau_ext`` is the measured external joint torque [N m]; it is needed (and only used)
        when the controller compensates external torques. A measurement out of ``ranges``
        raises ``MeasurementError`` (a ``ControllerError``): no torque is returned for it.
        """
        if self.ranges is not None:
            self.ranges.check(np.asarray(q, dtype=float), np.asarray(qdot, dtype=float))
        st = self.state.update(q, qdot)
        terms = [task.compute(st, t) for task in self.tasks]
        h = self.compensation()
        if self.external is not None:
            if self.external.needs_measurement:
                if tau_ext is None:
                    raise ControllerError(
                        "this controller compensates a measured external torque: pass tau_ext"
                    )
                tau_ext = np.asarray(tau_ext, dtype=float)
                if tau_ext.shape != (st.n,) or not np.all(np.isfinite(tau_ext)):
                    raise ControllerError(f"tau_ext must be {st.n} finite values, got {tau_ext}")
                self.external.observe(tau_ext)
            else:
                previous = None if self.last is None else self.last.tau_c
                self.external.observe_momentum(st.M, st.v, h, previous)
            h = h + self.external.torque(terms, Dynamics(st.M, st.M_chol, st.M_inv, h))
        dynamics = Dynamics(st.M, st.M_chol, st.M_inv, h)
        try:
            solution = self.solver.solve(terms, dynamics)
        except np.linalg.LinAlgError as error:  # a non-finite task term reached an SVD
            raise ControllerError(
                f"the {self.solver.name} solver failed at t = {t:.4f} s: {error}"
            ) from None
        tau_raw = solution.tau + h
        if not np.all(np.isfinite(tau_raw)):
            raise ControllerError(
                f"the {self.solver.name} solver returned a non-finite torque at t = {t:.4f} s"
            )
        tau_c = np.clip(tau_raw, self.limits.lower, self.limits.upper)
        clipped = bool(np.any(np.abs(tau_c - tau_raw) > 1e-9))
        self.last = ControlOutput(tau_c, solution.tau, h, terms, solution, clipped)
        return self.last

    def __call__(
        self, t: float, q: np.ndarray, qdot: np.ndarray, tau_ext: np.ndarray | None = None
    ) -> np.ndarray:
        return self.compute(t, q, qdot, tau_ext).tau_c

    def errors(self) -> dict[str, np.ndarray]:
        """Each task's error t_d − t at the last tick."""
        if self.last is None:
            return {}
        pairs = zip(self.tasks, self.last.terms, strict=True)
        return {task.name: term.error for task, term in pairs}
