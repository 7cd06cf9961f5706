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
from dataclasses import dataclass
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
from hqp.core.errors import ControllerError, HqpError, MeasurementError, TaskError
from hqp.core.linalg import AugmentedJacobians
from hqp.model.inputs import applied_input, brief, seconds, tick_inputs
from hqp.model.state import RobotState
from hqp.runtime.disturbance import ExternalTorqueCompensation
from hqp.runtime.fixed_rows import drop_fixed_rows
from hqp.runtime.ranges import (
    Q_RANGE_TOLERANCE,
    TORQUE_RANGE_FACTOR,
    VELOCITY_RANGE_FACTOR,
    JointRanges,
)
from hqp.solvers.joint_limits import JointLimits

if TYPE_CHECKING:
    from hqp.runtime.compiled import CompiledTick
    from hqp.tasks import Task, TaskTerm

__all__ = [
    "Q_RANGE_TOLERANCE",
    "TORQUE_RANGE_FACTOR",
    "VELOCITY_RANGE_FACTOR",
    "ControlOutput",
    "Controller",
    "JointRanges",
    "MeasurementError",
]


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
        gravity: add the model's gravity torque to ĥ (eq. 2).
        coriolis: add the model's Coriolis and centrifugal torque to ĥ (eq. 2).
        external: optional compensation of the external torque (``hqp.runtime.disturbance``).
        ranges: the joints' ranges; a measurement outside them is refused (``MeasurementError``)
            instead of acted on. None: only a wrong shape or a non-finite value is refused.
        friction: (n,) viscous joint friction [N m s/rad] the controller knows and compensates
            (ĥ += b q̇), or None.
        joint_limits: the ranges the hierarchy keeps (``hqp.solvers.joint_limits``), or None. A
            solver that ``keeps_joint_limits`` keeps them as bounds on the acceleration (the
            cascade in every level, the projector by saturation); for another they are not
            computed.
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
        #: some task drops the rows the levels above fix (``hqp.runtime.fixed_rows``)
        self._drops_fixed_rows = any(t.min_independence for t in self.tasks)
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

    def augmented_rows(self, terms: list[TaskTerm]) -> AugmentedJacobians:
        """The augmented Jacobians of ``terms`` as this controller's solver wants them (at the
        state last updated)."""
        return augmented_jacobians(self.solver, terms, self.state.M_chol)

    def _tick(self, t: float, q, qdot, tau_ext, tau_applied=None) -> ControlOutput:
        st = self.state.update(q, qdot, validate=self.ranges is None)
        terms = [task.compute(st, t) for task in self.tasks]
        bad = non_finite_term(terms)
        if bad is not None:  # (before ĥ, the observer and the solver: they keep nothing of it)
            raise non_finite_term_error(self.tasks[bad].name, t)
        h = self.compensation()
        rows = augmented_jacobians(self.solver, terms, st.M_chol)  # (once: shared)
        if self._drops_fixed_rows:
            terms, rows = drop_fixed_rows(
                self.tasks, terms, rows, st.M_chol,
                lambda t: augmented_jacobians(self.solver, t, st.M_chol),
            )  # fmt: skip
        if self.external is not None:
            h = h + self._external_compensation(rows, h, tau_ext, tau_applied)
        bounds = self._acceleration_bounds(h) if self.solver.keeps_joint_limits else None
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
