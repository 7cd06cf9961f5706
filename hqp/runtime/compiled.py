"""The compiled tick ``hqp._core`` (C++: ``include/hqp/``, ``src/python/``): the Python side.

``controller.backend: compiled`` (or ``--backend compiled``) runs the tick of a Python
``Controller`` in C++: the state update (Pinocchio, Coal), the tasks' terms, ĥ, the projector
and the clip to the torque box, one call per tick. The Python tick stays the reference: the
compiled one is built from the Python controller's own objects (its Pinocchio model, serialised;
its tasks' gains and references; its flags), so the two compute the same thing, and
``tests/test_compiled.py`` holds them to 1e-9 of each other.

What the compiled tick covers so far (``unsupported`` says why a controller is not covered, and
``hqp.config.build`` then runs it wholly in Python, with a one-line notice):

- both solvers: the ``projector`` (and its saturation of the joint limits), and the
  ``cascade_qp`` (ProxSuite's dense QP in C++, one per level and shape, allocated once; the
  torque box, the joint limits, inequality levels, the active-set polish, the warm and cold
  solves, the statuses and their messages);
- the task types ``rcm`` (both forms), ``cartesian_impedance`` (every point reference, the
  feed-forward, references set online), ``joint_compliance`` (every posture reference),
  ``joint_limit_avoidance``, ``tool_roll`` and the virtual fixtures ``plane_fixture``,
  ``sphere_fixture`` and ``rcm_tolerance`` (as the projector runs them: an equality while
  active; the cascade keeps their exact rows, ``TaskTerm.bound``);
- gravity, Coriolis and known joint friction in ĥ, and the external-torque compensation
  (the momentum observer or the low-passed sensor, ``hqp.runtime.disturbance``).

The inputs are checked as the Python tick checks them: their types and shapes, t and tau_ext
by ``hqp.model.inputs.tick_inputs`` (in Python, before the call: the C++ sees only float64 arrays of
shape (n,)), the values (``JointRanges``' fast test) in C++; a measurement the C++ refuses is
handed to the Python check, which raises the same error with the same message. A task whose
term is not finite stops the tick after the tasks, in both backends, with the same error. The
Python ``RobotState`` of a compiled controller is not updated by its ticks.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from hqp.core.contract import LevelRecord, LevelStatus, Solution
from hqp.core.errors import ControllerError, StateError, TaskError
from hqp.model.inputs import applied_input, seconds, tick_inputs

if TYPE_CHECKING:
    from hqp.runtime.controller import Controller, ControlOutput
    from hqp.tasks import Task
    from hqp.tasks.references import PointReference


#: a level's fields in the tick's output, in their order (tick.hpp's ``walk_level``)
LEVEL_FIELDS = ("status", "iterations", "primal", "dual", "note", "note_value")


def _level_statuses() -> list[LevelStatus]:
    """The C++ LevelStatus codes (``hqp._core.LevelStatus``) as the Python ones, by name."""
    core = load_core()
    if core is None:
        return []
    codes = core.LevelStatus.__members__.values()
    return [LevelStatus[code.name] for code in sorted(codes, key=lambda code: code.value)]


def load_core():
    """The extension module, or None if it is not built (a source tree without its build)."""
    import pinocchio  # noqa: F401  (loads libpinocchio first, whatever the RPATH finds)

    try:
        from hqp import _core
    except ImportError:
        return None
    return _core


def unsupported(controller: Controller) -> str | None:
    """Why ``controller`` cannot run compiled (None: it can)."""
    if load_core() is None:
        return "the compiled module hqp._core is not built"
    from hqp.solvers.cascade import CascadeQPSolver
    from hqp.solvers.projector import ProjectorSolver

    solver = controller.solver
    if type(solver) not in (ProjectorSolver, CascadeQPSolver):
        return f"the {solver.name} solver has no compiled version yet"
    for task in controller.tasks:
        if not type(task).has_compiled_twin() or task.compiled_twin() is None:
            why = type(task).python_only or "has no compiled version yet"
            return f"task {task.name!r} ({type(task).__name__}) {why}"
    # the sizes the C++ types hold (tick.hpp's required_size)
    need = load_core().required_size(
        controller.state.n,
        [task.dim for task in controller.tasks],
        [task.is_inequality for task in controller.tasks],
        isinstance(solver, CascadeQPSolver),
        solver.keeps_joint_limits and not isinstance(solver, CascadeQPSolver),
    )
    if need > load_core().MAX_SIZE:
        return (
            f"the stack needs {need} rows and columns, more than the compiled tick's "
            f"{load_core().MAX_SIZE}"
        )
    return None


def point_reference(reference: PointReference):
    """The C++ ``PointReference`` of a ``tasks.references.PointReference``: its parts, each leg
    built by the ``hqp._core`` function its kind names (``line``, ``circle``)."""
    core = load_core()
    out = core.PointReference()
    for start, legs in reference.compiled_parts():
        out.add_part(start, [getattr(core, kind)(*arguments) for kind, arguments in legs])
    return out


def add_task(tick, task: Task) -> None:
    """Add ``task``'s C++ twin to ``tick`` (``Task.compiled_twin``; ``unsupported`` said that it
    has one), its point references turned into the C++ ones."""
    from hqp.tasks.references import PointReference

    twin = task.compiled_twin()
    if twin is None:
        raise ControllerError(f"task {task.name!r} has no compiled version")
    arguments = [point_reference(a) if isinstance(a, PointReference) else a for a in twin.args]
    getattr(tick, twin.method)(*arguments, **twin.kwargs)


class CompiledTick:
    """The C++ tick of ``controller`` (``unsupported(controller)`` must be None)."""

    def __init__(self, controller: Controller) -> None:
        core = load_core()
        st = controller.state
        self.controller = controller
        self.n = st.n
        self.tick = core.Tick(
            st.model.saveToString(),
            list(st.frames),
            st.tool_length or 0.0,
            None if st.trocar is None else st.trocar,
            controller.limits.lower,
            controller.limits.upper,
            controller.gravity,
            controller.coriolis,
            controller.friction,
            controller.solver.rank_tol,
        )
        for task in controller.tasks:
            add_task(self.tick, task)
        self._set_solver(controller)
        self._set_inputs(controller)
        self._views(controller)
        self._statuses = _level_statuses()
        from hqp.runtime.controller import ControlOutput

        self._output = ControlOutput  # (an import in the tick would cost ~1 us a call)

    def _set_solver(self, controller: Controller) -> None:
        """The cascade's settings and joint limits, where the solver is the cascade."""
        from hqp.solvers.cascade import QP_ENGINES, CascadeQPSolver

        solver = controller.solver
        if isinstance(solver, CascadeQPSolver):
            if solver.qp_engine not in QP_ENGINES:
                raise ControllerError(
                    f"the compiled tick's QP engines are {' and '.join(QP_ENGINES)}; a cascade "
                    f"with the level solver {solver.qp_engine!r} runs in the Python tick "
                    "(controller.backend: python)"
                )
            self.tick.set_cascade(
                solver.rank_tol,
                solver.max_iter,
                solver.eps_abs,
                solver.task_weight,
                solver.active_set,
            )
        elif solver.keeps_joint_limits:
            self.tick.set_saturation(True)
        if solver.keeps_joint_limits and controller.joint_limits is not None:
            jl = controller.joint_limits
            self.tick.set_joint_limits(
                jl.q_lower, jl.q_upper, jl.velocity, jl.deceleration, jl.period
            )
        self.cascade = isinstance(solver, CascadeQPSolver)
        #: the levels have statuses and notes to read (the cascade's, the projector's saturation)
        self.reads_levels = self.cascade or solver.keeps_joint_limits

    def _set_inputs(self, controller: Controller) -> None:
        """The measurement ranges and the external-torque compensation the tick checks, uses."""
        if controller.ranges is not None:
            r = controller.ranges
            self.tick.set_ranges(
                r.q_lower - r.q_tolerance,
                r.q_upper + r.q_tolerance,
                r.velocity_factor * r.velocity,
                r.tau_ext_max,
            )
        external = controller.external
        #: the C++ tick compensates a measured external torque: tau_ext is required
        self.needs_tau_ext = external is not None and external.needs_measurement
        #: the C++ tick's observer integrates the torque the drives report: tau_applied required
        self.needs_applied = external is not None and external.needs_reported_torque
        if external is not None:
            self.tick.set_external(
                external.levels,
                external.gain,
                external.period,
                external.needs_measurement,
                external.needs_reported_torque,
            )

    def _views(self, controller: Controller) -> None:
        """One output buffer for the C++ tick to write into, and the views of it that the
        tick's output hands out, at the offsets the C++ gives (``Tick.layout``: its fields'
        name, task, offset and size, the one definition of the layout being tick.hpp's
        ``walk``)."""
        from hqp.core.contract import TaskBound
        from hqp.tasks.base import TaskTerm

        n = controller.state.n
        self.out = out = np.zeros(self.tick.output_size)
        fields = {(task, name): (k, size) for name, task, k, size in self.tick.layout}

        def take(name: str, task: int = -1, shape: tuple[int, ...] | None = None) -> np.ndarray:
            k, size = fields[task, name]
            view = out[k : k + size]
            view.flags.writeable = False
            return view if shape is None else view.reshape(shape)

        self._tau_c, self._tau, self._h = take("tau_c"), take("tau"), take("h")
        self._clipped, self._dropped_total, self._plain = (
            fields[-1, name][0] for name in ("clipped", "dropped_total", "plain")
        )
        self.terms, self._deltas, self._dropped, self._level_fields = [], [], [], []
        for i, task in enumerate(controller.tasks):
            m = task.dim
            has_acceleration = task.is_inequality or getattr(task, "feedforward_enabled", False)
            bound = None
            if task.is_inequality:
                bound = TaskBound(take("bound_J", i, (m, n)), take("bound_lower", i))
            term = TaskTerm(
                take("J", i, (m, n)), take("F", i), take("error", i), take("reference", i),
                take("value", i), take("acceleration", i) if has_acceleration else None, bound,
            )  # fmt: skip
            self.terms.append(term)
            self._deltas.append(take("level", i))
            self._dropped.append(fields[i, "dropped"][0])
            self._level_fields.append([fields[i, name][0] for name in LEVEL_FIELDS])
        self.solution = Solution(self._tau, tuple(LevelRecord(delta) for delta in self._deltas))
        # whether the solution's records hold the values of a tick with no row dropped (every
        # level plain): then a tick that is so again keeps them (its δ_i are views)
        self._no_drops = self._plain_levels = True

    def reset(self) -> None:
        self.tick.reset()

    def set_reference(self, index: int, target) -> None:
        """Task ``index``'s online reference: the ``tasks.base.Target`` its Python task built
        from what ``Controller.set_reference`` was given (and checked: ``hqp.model.inputs``)."""
        zeros = np.zeros(3)
        velocity, acceleration = target.velocity, target.acceleration
        try:
            self.tick.set_reference(
                index,
                target.value,
                zeros if velocity is None else velocity,
                zeros if acceleration is None else acceleration,
            )
        except (TypeError, ValueError, IndexError) as error:
            raise TaskError(f"task {self.controller.tasks[index].name!r}: {error}") from None

    def compute(
        self,
        t: float,
        q: np.ndarray,
        qdot: np.ndarray,
        tau_ext: np.ndarray | None = None,
        tau_applied: np.ndarray | None = None,
    ) -> ControlOutput:
        """The tick at time t [s] (the inputs as ``Controller.compute`` takes them): its
        output's ``terms`` and ``solution`` are views of one buffer, valid until the next tick
        (as the Python tick's terms are views of its state); τ_c, τ and ĥ are copies.

        The usual tick (t a float, q, qdot and any tau_ext or tau_applied arrays) goes to the
        C++ as it is: its binding takes only float64 arrays, the C++ checks their size and
        values, and that what the controller needs is given (``noconvert``: anything else is a
        TypeError, not a silent conversion); only a refused or unusual input takes
        ``hqp.model.inputs``' checks and conversions (a subclass of ndarray, a masked array among
        them, always does), which then say why or convert."""
        out, step = self.out, self.tick.step
        code = -1
        if (
            type(t) is float
            and type(q) is np.ndarray
            and type(qdot) is np.ndarray
            and (tau_ext is None or type(tau_ext) is np.ndarray)
            and (tau_applied is None or type(tau_applied) is np.ndarray)
        ):
            try:
                code = step(t, q, qdot, out, tau_ext, tau_applied)
            except TypeError:  # (a dtype, a layout or a dimension the binding refuses)
                pass
            except (ValueError, RuntimeError) as error:
                raise self._failed(t, error) from error
        if code < 0:  # refused, or not the usual tick: the checks say why, or give inputs it takes
            t, q, qdot, tau_ext = tick_inputs(t, q, qdot, tau_ext, self.n, self.needs_tau_ext)
            tau_applied = applied_input(tau_applied, self.n, self.needs_applied)
            try:
                code = step(t, q, qdot, out, tau_ext, tau_applied)
            except (TypeError, ValueError, RuntimeError) as error:
                raise self._failed(t, error) from error
        if code:  # (0: computed; -1: a measurement refused; 1 + i: task i's term non-finite)
            if code < 0:
                self._refuse(q, qdot, tau_ext, tau_applied)
            from hqp.runtime.controller import non_finite_term_error

            raise non_finite_term_error(self.controller.tasks[code - 1].name, t)
        dropped, plain = out.item(self._dropped_total), out.item(self._plain)
        if (
            dropped
            or not self._no_drops
            or (self.reads_levels and not (plain and self._plain_levels))
        ):
            self._read_solution()
            self._no_drops, self._plain_levels = not dropped, bool(plain)
        return self._output(
            self._tau_c.copy(), self._tau.copy(), self._h.copy(), self.terms, self.solution,
            out.item(self._clipped) != 0.0,
        )  # fmt: skip

    def _failed(self, t: float, error: Exception) -> ControllerError:
        """The error of a tick the C++ could not compute (a valid t [s])."""
        return ControllerError(
            f"the compiled {self.controller.solver.name} failed at t = {seconds(t)}: {error}"
        )

    def _read_solution(self) -> None:
        """The tick's per-level records from the buffer, in place (the solution, as its δ_i
        views, is valid until the next tick): the rows dropped and, for the cascade, its
        status, counts and note."""
        item, notes = self.out.item, []
        levels = self.solution.levels
        if not self.reads_levels:
            for record, d in zip(levels, self._dropped, strict=True):
                record.rank_dropped = int(item(d))
            return
        fields = zip(levels, self._dropped, self._level_fields, strict=True)
        for i, (record, d, at) in enumerate(fields):
            status, iterations, primal, dual, note, value = [item(k) for k in at]
            record.status, record.iterations = self._statuses[int(status)], int(iterations)
            record.primal_residual, record.dual_residual = float(primal), float(dual)
            record.rank_dropped = int(item(d))
            if note:
                notes.append(self._note(i, int(note), float(value), int(iterations)))
        self.solution.message = "; ".join(notes)

    def _note(self, i: int, kind: int, value: float, iterations: int) -> str:
        """Level i's message, in the Python cascade's words (``hqp._core.Note``: the C++
        ``Note`` of level_problem.hpp, by name)."""
        from hqp.solvers.notes import level_note

        limits = self.controller.limits
        box = (limits.lower - self._h, limits.upper - self._h)
        return level_note(load_core().Note(kind).name, i, value, iterations, box)

    @property
    def estimate(self) -> np.ndarray | None:
        """The external-torque estimate τ̂_ext [N m] (None before the first tick, or without)."""
        return self.tick.estimate

    def _refuse(
        self,
        q: np.ndarray,
        qdot: np.ndarray,
        tau_ext: np.ndarray | None,
        tau_applied: np.ndarray | None,
    ) -> None:
        """Raise the Python tick's error for a measurement the compiled tick did not accept
        (t passed ``tick_inputs``, and the torques their type, shape and finiteness checks: it
        is q, qdot or a torque's range)."""
        controller = self.controller
        if controller.ranges is not None:
            q, qdot = controller.ranges.check(q, qdot)
            for name, torque in (("tau_ext", tau_ext), ("tau_applied", tau_applied)):
                if torque is not None:
                    controller.ranges.check_torque(torque, name)
        controller.state.validated(q, qdot)
        raise StateError(f"q and qdot must be {self.n} finite numbers each")
