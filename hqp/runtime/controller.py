"""The controller: state update, the stack's terms, a solver, and the compensation (eq. 2).

    τ_c = τ + ĥ(q, q̇),   ĥ = Ĉ(q, q̇) q̇ + ĝ(q) (+ b q̇ + τ_comp)   (the controller's model)

then clipped to the actuators' range (the actuator saturates anyway; the clipping is recorded
so a run reports how often it happened). One tick, in order: the measurement check (once),
one ``RobotState.update``, each task's term, ĥ, the tick's ``AugmentedJacobians`` (each
level's row basis, as the solver declares it wants them, computed here once and shared by the
external-torque compensation and the solver), one ``Dynamics``, the solve within the torque box
the controller owns.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from hqp.core.contract import (
    AccelerationBounds,
    Dynamics,
    Solution,
    Solver,
    TorqueLimits,
    augmented_jacobians,
)
from hqp.core.errors import ControllerError, HqpError, MeasurementError, StateError, TaskError
from hqp.core.linalg import AugmentedJacobians
from hqp.model.inputs import (
    angle,
    applied_input,
    as_measurement,
    brief,
    number,
    seconds,
    tick_inputs,
)
from hqp.model.state import RobotState
from hqp.runtime.disturbance import ExternalTorqueCompensation
from hqp.solvers.joint_limits import JointLimits

if TYPE_CHECKING:
    from hqp.runtime.compiled import CompiledTick
    from hqp.tasks import Task, TaskTerm

__all__ = [
    "Q_RANGE_TOLERANCE",
    "VELOCITY_RANGE_FACTOR",
    "ControlOutput",
    "Controller",
    "JointRanges",
    "MeasurementError",
]

#: [rad] a measured q may lie this far outside the joint's range before the controller refuses
#: it: the plant's joint limits are soft (a joint pressed into its stop passes it; 0.8 deg was
#: measured on A5 in paper.yaml's collision), a real arm's hard stops are a few degrees out.
Q_RANGE_TOLERANCE = float(np.deg2rad(2.0))
#: a measured |q̇| above this many times the data sheet's velocity limit is refused: the drives
#: cannot reach it, so it is a sensor fault or a runaway (``hqp.sim.run`` stops a run at 10x)
VELOCITY_RANGE_FACTOR = 2.0
#: a measured |τ_ext| above this many times the joint's rated torque is refused: a joint-torque
#: sensor is built for about its joint's rating and saturates not far beyond, so a reading ten
#: times over it is a fault, not a contact (and ~1e308 N m would overflow the tick's arithmetic,
#: where each backend may overflow at a different step)
TORQUE_RANGE_FACTOR = 10.0


@dataclass(frozen=True)
class JointRanges:
    """What a measurement may be: q within [q_lower − q_tolerance, q_upper + q_tolerance] [rad]
    and |q̇| ≤ velocity_factor · velocity [rad/s], per joint; a measured external torque
    |τ_ext| ≤ torque_factor · torque [N m] where ``torque`` (the joints' rated torques) is
    given; ``names`` for the messages."""

    names: tuple[str, ...]
    q_lower: np.ndarray
    q_upper: np.ndarray
    velocity: np.ndarray
    q_tolerance: float = Q_RANGE_TOLERANCE
    velocity_factor: float = VELOCITY_RANGE_FACTOR
    torque: np.ndarray | None = None
    torque_factor: float = TORQUE_RANGE_FACTOR
    # the bounds of the fast path, (n,) each, set by __post_init__
    _lo: np.ndarray = field(init=False, repr=False)
    _hi: np.ndarray = field(init=False, repr=False)
    _vmax: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_lo", self.q_lower - self.q_tolerance)
        object.__setattr__(self, "_hi", self.q_upper + self.q_tolerance)
        object.__setattr__(self, "_vmax", self.velocity_factor * self.velocity)

    def check(self, q, qdot) -> tuple[np.ndarray, np.ndarray]:
        """q and qdot as float64 arrays, when they are measurements the controller may act on;
        else ``StateError`` (not real numbers, wrong shape: ``hqp.model.inputs``) or
        ``MeasurementError`` naming the first bad joint."""
        n = len(self.names)
        q, qdot = as_measurement(q, n, "q"), as_measurement(qdot, n, "qdot")
        if (self._lo <= q).all() and (q <= self._hi).all() and (np.abs(qdot) <= self._vmax).all():
            return q, qdot  # the usual tick: everything in range (NaN fails every comparison)
        raise self._refusal(q, qdot)

    @property
    def tau_ext_max(self) -> np.ndarray | None:
        """[N m] (n,) the largest |τ_ext| a measurement may have, or None (no bound)."""
        return None if self.torque is None else self.torque_factor * self.torque

    def check_torque(self, torque: np.ndarray, what: str = "tau_ext") -> None:
        """``MeasurementError`` naming the first joint whose measured torque ``what`` (float64,
        shape (n,), finite: ``tau_ext``, ``tau_applied``) is beyond ``tau_ext_max``."""
        bound = self.tau_ext_max
        if bound is None or (np.abs(torque) <= bound).all():
            return
        j = int(np.argmax(np.abs(torque) > bound))
        raise MeasurementError(
            f"measured {what} of joint {self.names[j]} = {number(torque[j])} N m is over "
            f"{self.torque_factor:g}x its rated torque ({self.torque[j]:g} N m)",  # type: ignore[index]
            what,
            self.names[j],
            float(torque[j]),
        )

    def _refusal(self, q: np.ndarray, qdot: np.ndarray) -> StateError:
        """The error for a measurement (float64, shape (n,)) that failed the fast check of
        ``check``; its message formats any value (``hqp.model.inputs.angle``)."""
        for quantity, x in (("q", q), ("qdot", qdot)):
            bad = ~np.isfinite(x)
            if np.any(bad):
                j = int(np.argmax(bad))
                return MeasurementError(
                    f"non-finite measurement: {quantity} of joint {self.names[j]} = {x[j]}",
                    quantity,
                    self.names[j],
                    float(x[j]),
                )
        tol = self.q_tolerance
        outside = (q < self.q_lower - tol) | (q > self.q_upper + tol)
        if np.any(outside):
            j = int(np.argmax(outside))
            return MeasurementError(
                f"measured q of joint {self.names[j]} = {angle(q[j])} is outside "
                f"its range [{np.rad2deg(self.q_lower[j]):g}, {np.rad2deg(self.q_upper[j]):g}] "
                f"deg by more than {np.rad2deg(tol):g} deg",
                "q",
                self.names[j],
                float(q[j]),
            )
        j = int(np.argmax(np.abs(qdot) > self._vmax))
        return MeasurementError(
            f"measured qdot of joint {self.names[j]} = {angle(qdot[j], 1, 'deg/s')} is "
            f"over {self.velocity_factor:g}x its velocity limit "
            f"({np.rad2deg(self.velocity[j]):.0f} deg/s)",
            "qdot",
            self.names[j],
            float(qdot[j]),
        )


@dataclass
class ControlOutput:
    """One tick's result. The terms' arrays may be views of the state, valid until the next
    tick (``tasks.TaskTerm``): copy what you keep.

    Attributes:
        tau_c: (n,) commanded joint torque [N m], within the limits.
        tau: (n,) the hierarchy's task torque τ (eq. 3), before compensation and clipping.
        h: (n,) the compensation ĥ added [N m].
        terms: each task's term: J, F, and what a log reads (reference, value, error).
        solution: the solver's answer (levels, per-level status, iterations).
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
        solver: a ``hqp.core.contract.Solver`` (``hqp.solvers.registry.build_solver``).
        limits: the joint-torque box on τ_c [N m], which the controller owns: the solver gets it
            every tick, and τ_c is clipped to it.
        gravity, coriolis: which parts of ĥ to add (eq. 2).
        external: optional compensation of the external torque (``hqp.runtime.disturbance``).
        ranges: the joints' ranges; a measurement outside them is refused (``MeasurementError``)
            instead of acted on. None: only a wrong shape or a non-finite value is refused.
        friction: (n,) viscous joint friction [N m s/rad] the controller knows and compensates
            (ĥ += b q̇), or None.
        joint_limits: the ranges the hierarchy keeps (``hqp.solvers.joint_limits``), or None. A
            solver that ``holds_inequalities`` (the cascade) keeps them as bounds on the
            acceleration of every level; the projector cannot, and they are not computed for it.
    """

    def __init__(
        self,
        state: RobotState,
        tasks: Sequence[Task],
        solver: Solver,
        limits: TorqueLimits,
        gravity: bool = True,
        coriolis: bool = True,
        external: ExternalTorqueCompensation | None = None,
        ranges: JointRanges | None = None,
        friction: np.ndarray | None = None,
        joint_limits: JointLimits | None = None,
    ) -> None:
        self.state = state
        self.tasks = list(tasks)
        self.solver = solver
        self.limits = limits
        self.gravity = gravity
        self.coriolis = coriolis
        self.external = external
        self.ranges = ranges
        self.friction = friction
        self.joint_limits = joint_limits
        self.last: ControlOutput | None = None
        #: the C++ tick that runs in place of ``_tick`` (``hqp.runtime.compiled``), or None: Python
        self.compiled: CompiledTick | None = None

    @property
    def backend(self) -> str:
        """Where the tick runs: ``"compiled"`` or ``"python"``."""
        return "python" if self.compiled is None else "compiled"

    @property
    def task_names(self) -> list[str]:
        return [task.name for task in self.tasks]

    def reset(self) -> None:
        """Forget everything of the previous ticks: latched references, the observer's
        estimate, the QP warm starts."""
        for task in self.tasks:
            task.reset()
        if self.external is not None:
            self.external.reset()
        self.solver.reset()
        if self.compiled is not None:
            self.compiled.reset()
        self.last = None

    def set_reference(
        self,
        task: str,
        value: np.ndarray,
        velocity: np.ndarray | None = None,
        acceleration: np.ndarray | None = None,
    ) -> None:
        """Set task ``task``'s reference online (e.g. the tool tip's position [m] from a
        teleoperation device); it holds until the next call or ``reset``. A reference the task
        refuses (not its size, not finite, not real numbers: ``hqp.model.inputs``) is a
        ``TaskError`` and changes nothing."""
        if not isinstance(task, str):
            raise TaskError(f"name the task by its name (a str), got {brief(task)}")
        for i, candidate in enumerate(self.tasks):
            if candidate.name == task:
                candidate.set_reference(value, velocity, acceleration)  # (validates)
                if self.compiled is not None:  # (what the task kept: checked float64 arrays)
                    online = candidate.online
                    assert online is not None  # (a task with a settable reference says so)
                    self.compiled.set_reference(i, online)
                return
        raise TaskError(f"no task named {task!r}; the stack has {', '.join(self.task_names)}")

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
        self,
        t: float,
        q: np.ndarray,
        qdot: np.ndarray,
        tau_ext: np.ndarray | None = None,
        tau_applied: np.ndarray | None = None,
    ) -> ControlOutput:
        """The torque for time t [s], joint positions q [rad] and velocities qdot [rad/s].

        ``tau_ext`` is the measured external joint torque [N m]; it is needed (and only used)
        when the controller compensates a sensed external torque; given, it must be finite.
        ``tau_applied`` is the torque the drives report having applied over the last period
        [N m] (the command they used, which a latency or a lost packet makes differ from the
        last one sent); it is needed (and only used) by a momentum observer that integrates it
        (``observer_torque: reported``), and ignored at the first tick after a reset. Both are
        refused beyond 10x the joints' rated torques, as a sensor's reading would be.
        Every refusal is a ``ControllerError``: an input that is not what ``hqp.model.inputs``
        describes (``StateError``: a type, a shape, a non-finite t or tau_ext) or out of
        ``ranges`` (``MeasurementError``), refused before anything is computed; a task whose
        term is not finite on this state, or a solver that fails. No torque is returned for a
        refused tick.
        """
        if self.compiled is not None:  # (it checks the inputs itself, as below)
            self.last = self.compiled.compute(t, q, qdot, tau_ext, tau_applied)
            return self.last
        external = self.external
        needs_tau_ext = external is not None and external.needs_measurement
        t, q, qdot, tau_ext = tick_inputs(t, q, qdot, tau_ext, self.state.n, needs_tau_ext)
        needs_applied = external is not None and external.needs_reported_torque
        tau_applied = applied_input(tau_applied, self.state.n, needs_applied)
        if self.ranges is not None:
            q, qdot = self.ranges.check(q, qdot)
            for name, torque in (("tau_ext", tau_ext), ("tau_applied", tau_applied)):
                if torque is not None:
                    self.ranges.check_torque(torque, name)
        try:
            # An overflow or a NaN inside the tick (a reference 1e308 m away) warns of nothing:
            # it reaches the checks of the terms and the torque, which refuse the tick.
            with np.errstate(all="ignore"):
                return self._tick(t, q, qdot, tau_ext, tau_applied)
        except HqpError:
            raise
        except (ValueError, ArithmeticError) as error:  # LinAlgError is a ValueError
            raise ControllerError(
                f"the {self.solver.name} controller failed at t = {seconds(t)}: "
                f"{type(error).__name__}: {error}"
            ) from error

    def _tick(self, t: float, q, qdot, tau_ext, tau_applied=None) -> ControlOutput:
        st = self.state.update(q, qdot, validate=self.ranges is None)
        terms = [task.compute(st, t) for task in self.tasks]
        bad = non_finite_term(terms)
        if bad is not None:  # (before ĥ, the observer and the solver: they keep nothing of it)
            raise non_finite_term_error(self.tasks[bad].name, t)
        h = self.compensation()
        rows = augmented_jacobians(self.solver, terms, st.M_chol)  # (once: shared)
        if self.external is not None:
            h = h + self._external_compensation(rows, h, tau_ext, tau_applied)
        bounds = self._acceleration_bounds(h) if self.solver.holds_inequalities else None
        dynamics = Dynamics(st.M, st.M_chol, st.M_inv, h, bounds)
        solution = self.solver.solve(terms, dynamics, rows, self.limits)
        tau_raw = solution.tau + h
        if not np.all(np.isfinite(tau_raw)):
            raise ControllerError(
                f"the {self.solver.name} solver returned a non-finite torque at t = {seconds(t)}"
            )
        tau_c = np.clip(tau_raw, self.limits.lower, self.limits.upper)
        clipped = bool(np.any(np.abs(tau_c - tau_raw) > 1e-9))
        self.last = ControlOutput(tau_c, solution.tau, h, terms, solution, clipped)
        return self.last

    def _acceleration_bounds(self, h: np.ndarray) -> AccelerationBounds | None:
        """The joint limits as a box on q̈ = M⁻¹ τ + drift, the drift being what ĥ and the
        estimated external torque accelerate beyond the model's Ĉq̇ + ĝ + b q̇."""
        if self.joint_limits is None:
            return None
        st = self.state
        lower, upper = self.joint_limits.acceleration_bounds(st.q, st.v)
        unbalanced = h - st.h  # ĥ − Ĉq̇ − ĝ
        if self.friction is not None:
            unbalanced = unbalanced - self.friction * st.v
        if self.external is not None and self.external.estimate is not None:
            unbalanced = unbalanced + self.external.estimate
        return AccelerationBounds(lower, upper, st.M_inv @ unbalanced)

    def _external_compensation(
        self,
        rows: AugmentedJacobians,
        h: np.ndarray,
        tau_ext: np.ndarray | None,
        tau_applied: np.ndarray | None = None,
    ) -> np.ndarray:
        """τ_comp: the external-torque estimate, updated with this tick's measurement, kept out
        of the top levels (``hqp.runtime.disturbance``)."""
        st, external = self.state, self.external
        assert external is not None  # (only called with one)
        if external.needs_measurement:
            assert tau_ext is not None  # (``tick_inputs`` requires it, finite, of shape (n,))
            external.observe(tau_ext)
        else:
            if external.needs_reported_torque:
                previous = tau_applied  # (``applied_input`` requires it)
            else:
                previous = None if self.last is None else self.last.tau_c
            external.observe_momentum(st.M, st.v, h, previous)
        return external.torque(rows, st.M_inv)

    def __call__(
        self,
        t: float,
        q: np.ndarray,
        qdot: np.ndarray,
        tau_ext: np.ndarray | None = None,
        tau_applied: np.ndarray | None = None,
    ) -> np.ndarray:
        return self.compute(t, q, qdot, tau_ext, tau_applied).tau_c

    def errors(self) -> dict[str, np.ndarray]:
        """Each task's error t_d − t at the last tick."""
        if self.last is None:
            return {}
        pairs = zip(self.tasks, self.last.terms, strict=True)
        return {task.name: term.error for task, term in pairs}


def non_finite_term(terms: Sequence[TaskTerm]) -> int | None:
    """The index of the first term with a non-finite J, F, feed-forward acceleration or
    inequality rows, or None (one ``isfinite`` over all of them: ~3 us for three terms)."""
    parts = [_term_arrays(term) for term in terms]
    if np.isfinite(np.concatenate([a for arrays in parts for a in arrays])).all():
        return None
    return next(
        i for i, arrays in enumerate(parts) if not np.isfinite(np.concatenate(arrays)).all()
    )


def _term_arrays(term: TaskTerm) -> list[np.ndarray]:
    arrays = [term.J.ravel(), term.F]
    if term.acceleration is not None:
        arrays.append(term.acceleration)
    if term.bound is not None:
        arrays += [term.bound.J.ravel(), term.bound.lower]
    return arrays


def non_finite_term_error(task: str, t: float) -> ControllerError:
    """The refusal of a tick whose task ``task`` computed a non-finite term (both backends)."""
    return ControllerError(
        f"task {task!r} computed a non-finite term at t = {seconds(t)} (its J, F or "
        "feed-forward overflowed): check its reference and gains; no torque was computed"
    )
