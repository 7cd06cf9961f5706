"""Ticks: how long each solver's control tick takes, and where the time goes.

The scenario runs once in closed loop in MuJoCo (``hqp.sim.run.simulate``, with the config's solver)
and its (t, q, q̇, τ_ext) are recorded. Each solver's controller then replays those states in
order: a warm-up, then ``ticks`` timed calls of ``Controller.compute`` (the whole tick: state
update, tasks, solve, compensation, clipping). A second, instrumented replay times the stages
(``RobotState.update``, the tasks' ``compute``, ``solver.solve``; "other" is the rest of
``Controller.compute``), and a third times the library calls inside the update alone
(Pinocchio's pass, Coal's distance query) on a separate ``pin.Data``.

Timed replays run interleaved (``interleave``), ``CHUNK`` ticks at a time; see ``hqp.apps.bench``.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hqp.apps.bench.settings import CHUNK, BenchError
from hqp.config.scenario import Scenario
from hqp.model.state import TOOL_TIP
from hqp.runtime.controller import Controller, ControlOutput
from hqp.sim.run import simulate


@dataclass
class Recording:
    """Per-tick inputs of the controller from a closed-loop run: t [s], q [rad], q̇ [rad/s], τ_ext
    [N m], the solver that drove the run, and the torque the drives report having applied over
    the period before each tick [N m] (what an observer on the reported torque integrates; zeros
    at tick 0), or None where not recorded."""

    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    tau_ext: np.ndarray
    solver: str
    tau_applied: np.ndarray | None = None


def record_states(scenario: Scenario, ticks: int) -> Recording:
    """(t, q, q̇, τ_ext, reported torque) of the first ``ticks`` control ticks of a closed-loop
    run. The reported torque of tick k is what the plant held over tick k − 1, as the run loop
    passes it without measurement latency."""
    period = scenario.simulation.control_period
    result = simulate(scenario, duration=ticks * period)
    log = result.log
    if log["t"].size < ticks:
        raise BenchError(
            f"the closed-loop run of {scenario.name} stopped after {log['t'].size} of {ticks} "
            f"ticks: {result.stop_reason}"
        )
    held = log["tau_applied"]
    reported = np.zeros_like(held)
    reported[1:] = held[:-1]
    return Recording(log["t"], log["q"], log["qdot"], log["tau_ext"], result.solver, reported)


class Replay:
    """Feeds the first ``ticks`` recorded states to ``controller`` in order, ``step(count)``
    ticks at a time, and keeps the wall time [ns] of each ``Controller.compute`` call in
    ``times``. ``after(k, output)`` runs untimed after each tick."""

    def __init__(
        self,
        controller: Controller,
        rec: Recording,
        ticks: int,
        after: Callable[[int, ControlOutput], None] | None = None,
    ) -> None:
        self.controller, self.rec, self.after = controller, rec, after
        self.times = np.empty(ticks)
        self.clock = (
            rec.t.tolist()
        )  # Python floats, as ``hqp.sim.run`` passes t (numpy's are slower)
        self.k = 0

    @property
    def done(self) -> bool:
        return self.k >= self.times.size

    def step(self, count: int) -> None:
        compute, rec, after, times = self.controller.compute, self.rec, self.after, self.times
        external = self.controller.external is not None
        reported = external and self.controller.external.needs_reported_torque  # type: ignore[union-attr]
        if reported and rec.tau_applied is None:
            raise BenchError(
                "this controller's observer integrates the reported torque; the recording has none"
            )
        perf = time.perf_counter_ns
        stop = min(self.k + count, times.size)
        for k in range(self.k, stop):
            t, q, v = self.clock[k], rec.q[k], rec.qdot[k]
            tau_ext = rec.tau_ext[k] if external else None
            applied = rec.tau_applied[k] if reported else None  # type: ignore[index]
            start = perf()
            out = compute(t, q, v, tau_ext, applied)
            times[k] = perf() - start
            if after is not None:
                after(k, out)
        self.k = stop


def interleave(jobs: Sequence, chunk: int = CHUNK) -> None:
    """Run jobs (with ``step(count)`` and ``done``) round-robin, ``chunk`` steps at a time. On
    a shared machine a burst of load from another process then slows every job alike instead of
    the one that happened to run; within its chunk each job runs warm (caches, warm starts).

    The objects alive before (controllers, models, recordings, captured QPs) are frozen out of
    the cyclic garbage collector meanwhile (``gc.freeze``): its full collections then cost what
    they would in a process running one controller, not one holding dozens (measured: +10 % on
    the paper's projector tick with 24 controllers alive). Each tick's garbage is still
    collected as usual."""
    gc.collect()
    gc.freeze()
    try:
        while not all(job.done for job in jobs):
            for job in jobs:
                if not job.done:
                    job.step(chunk)
    finally:
        gc.unfreeze()


def replay(
    controller: Controller,
    rec: Recording,
    ticks: int,
    after: Callable[[int, ControlOutput], None] | None = None,
) -> np.ndarray:
    """All ``ticks`` of a ``Replay`` at once; returns the per-tick times [ns]."""
    job = Replay(controller, rec, ticks, after)
    job.step(ticks)
    return job.times


def _instrument(controller: Controller, ticks: int):
    """Wrap the controller's stages in timers (instance attributes shadow the methods).

    Returns per-tick stage times [ns] (filled during the replay) and the ``after`` callback for
    ``replay`` that closes each tick."""
    stages = {name: np.zeros(ticks) for name in ("update", "tasks", "solve")}
    current = {"update": 0, "tasks": 0, "solve": 0}
    perf = time.perf_counter_ns

    def wrap(obj, method: str, stage: str) -> None:
        inner = getattr(obj, method)

        def timed(*args, **kwargs):
            start = perf()
            result = inner(*args, **kwargs)
            current[stage] += perf() - start
            return result

        setattr(obj, method, timed)

    wrap(controller.state, "update", "update")
    for task in controller.tasks:
        wrap(task, "compute", "tasks")
    wrap(controller.solver, "solve", "solve")

    def close_tick(k: int, _out) -> None:
        for name in stages:
            stages[name][k] = current[name]
            current[name] = 0

    return stages, close_tick


def time_stats(ns: np.ndarray) -> dict[str, float]:
    us = np.asarray(ns, dtype=float) / 1e3
    return {
        "median": float(np.median(us)),
        "p95": float(np.percentile(us, 95)),
        "max": float(np.max(us)),
        "mean": float(np.mean(us)),
    }


class Timing:
    """Clean and instrumented replays of two fresh controllers from ``make`` (run ``jobs`` with
    ``interleave``). ``result()``: per-tick times [ns] after the warm-up (``total`` from the
    clean replay; ``update``, ``tasks``, ``solve`` and ``other``, the rest of
    ``Controller.compute``, from the instrumented one), the clean controller's per-level solver
    iterations per tick, and its count of ticks with ``Solution.ok`` False."""

    def __init__(
        self, make: Callable[[], Controller], rec: Recording, warmup: int, ticks: int
    ) -> None:
        n_ticks = warmup + ticks
        self.warmup, self.failures = warmup, 0
        self.iterations: list[list[int]] = []
        self.clean = Replay(make(), rec, n_ticks, self._note)
        instrumented = make()
        self.stages, close_tick = _instrument(instrumented, n_ticks)
        self.instrumented = Replay(instrumented, rec, n_ticks, close_tick)
        self.jobs = [self.clean, self.instrumented]

    def _note(self, k: int, out) -> None:
        if k >= self.warmup:
            self.iterations.append(out.solution.iterations)
            self.failures += not out.solution.ok

    def result(self) -> tuple[dict[str, np.ndarray], np.ndarray, int]:
        w = self.warmup
        stages = {name: values[w:] for name, values in self.stages.items()}
        whole = self.instrumented.times[w:]
        stages["other"] = whole - stages["update"] - stages["tasks"] - stages["solve"]
        stages["total"] = self.clean.times[w:]
        return stages, np.array(self.iterations), self.failures


def library_times(controller: Controller, rec: Recording, warmup: int, ticks: int) -> dict:
    """Wall time [ns] per tick of the library calls inside ``RobotState.update``: Pinocchio's
    pass (computeAllTerms, updateFramePlacements, the Jacobians of the frames the tick reads:
    the tool tip's and the tasks') on a separate Data, and Coal's shaft–trocar distance query
    (pose set + query) at the tick's tool-tip pose."""
    import coal

    st = controller.state
    model, data = st.model, st.model.createData()
    read = dict.fromkeys([TOOL_TIP, *(getattr(t, "frame", TOOL_TIP) for t in controller.tasks)])
    frames = [model.getFrameId(name) for name in read]
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    perf = time.perf_counter_ns
    pinocchio_ns, coal_ns = np.zeros(ticks), np.zeros(ticks)
    tool_length = st.tool_length or 0.0
    have_coal = st.trocar is not None and tool_length > 0.0
    if have_coal:
        shaft, point = coal.Capsule(0.0, tool_length), coal.Sphere(0.0)
        distance = coal.ComputeDistance(shaft, point)
        request, result = coal.DistanceRequest(), coal.DistanceResult()
        trocar_tf, shaft_tf = coal.Transform3s(np.eye(3), st.trocar), coal.Transform3s()
    for k in range(ticks):
        q, v = rec.q[warmup + k], rec.qdot[warmup + k]
        start = perf()
        pin.computeAllTerms(model, data, q, v)
        pin.updateFramePlacements(model, data)
        for fid in frames:
            pin.getFrameJacobian(model, data, fid, lwa)
        pinocchio_ns[k] = perf() - start
        if have_coal:
            tip = data.oMf[model.getFrameId(TOOL_TIP)]
            R, centre = tip.rotation, tip.translation - 0.5 * tool_length * tip.rotation[:, 2]
            start = perf()
            shaft_tf.setRotation(R)
            shaft_tf.setTranslation(centre)
            result.clear()
            distance(shaft_tf, trocar_tf, request, result)
            coal_ns[k] = perf() - start
    return {"pinocchio": pinocchio_ns, "coal": coal_ns if have_coal else None}
