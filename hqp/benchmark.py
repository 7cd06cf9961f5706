"""``hqp bench``: how long a control tick takes, and what the cascade's QPs cost on each QP solver.

Everything is measured on the classes the product runs (``Controller``, ``RobotState``, the tasks,
``ProjectorSolver``, ``CascadeQPSolver``); nothing of the tick is re-implemented here.

1. **Ticks.** The scenario runs once in closed loop in MuJoCo (``hqp.run.simulate``, with the
   config's solver) and its (t, q, q̇, τ_ext) are recorded. Each solver's controller then replays
   those states in order: a warm-up, then ``ticks`` timed calls of ``Controller.compute`` (the
   whole tick: state update, tasks, solve, compensation, clipping). A second, instrumented
   replay times the stages (``RobotState.update``, the tasks' ``compute``, ``solver.solve``;
   "other" is the rest of ``Controller.compute``), and a third times the library calls inside
   the update alone (Pinocchio's pass, Coal's distance query) on a separate ``pin.Data``.
2. **QP shootout.** In a replay of the cascade, every level's QP is rebuilt from the same inputs
   with the formulation of ``hqp.cascade``'s docstring::

       min ½ δᵀ H δ − (H g_i)ᵀ δ    s.t.  A δ = 0,  lb ≤ δ ≤ ub
       H = M⁻¹,  g_i = J_iᵀ F_i,  A = rows B M⁻¹ / σ (``hqp.linalg.row_basis``),
       lb, ub = τ_min − ĥ − τ_{i−1}, τ_max − ĥ − τ_{i−1}   (bounds within PIN_TOL of 0 pinned)

   and checked against the cascade's own δ_i. Each is solved by ProxSuite through its own API
   (one dense QP per level, allocated once: ``update`` + warm start, and cold ``init``) and by
   every installed qpsolvers backend. The reference is the closed form N_i g_i when it lies in
   the box (it is then the QP's unique optimum), else the KKT point of the active set found by
   the backends, polished by a direct solve and verified (primal feasibility, multiplier signs).
   A backend is *correct* when it solved every QP with a max abs error below ``QP_TOLERANCE``.
3. **Scaling.** Tick time against the number of levels (1–6 tasks on the scenario's robot,
   replaying the recorded states) and the number of joints (synthetic serial arms built with
   Pinocchio, same three-level stack as the paper: tool tip, RCM, joint compliance), with the
   exponent of a log-log fit.

Timing is wall time (``time.perf_counter_ns``) of single calls, the garbage collector left on (as
in a run). The timed replays (and the QP solvers) run interleaved, ``CHUNK`` ticks (QPs) at a
time, so that a burst of load from another process on a shared machine slows them alike; quote
medians, and compare solvers within one run.
"""

from __future__ import annotations

import contextlib
import csv
import functools
import gc
import json
import math
import os
import platform
import subprocess
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

import numpy as np
import pinocchio as pin

from tasks import CartesianImpedance, JointCompliance, Rcm

from .build import build_controller
from .config import Scenario, load_scenario, parse_scenario
from .controller import Controller, solver_class
from .errors import ConfigError, HqpError
from .linalg import feedforward_force, row_basis
from .run import cpu_model, machine_description, simulate
from .solver import TorqueLimits
from .state import FLANGE, TOOL_TIP, RobotState

SOLVERS = ("projector", "cascade_qp")
#: [N m] a QP solution is correct when no entry of δ differs from the reference by more
QP_TOLERANCE = 1e-6
#: the qpsolvers backends of the shootout, with the settings used: tolerances asked near 1e-9,
#: like the cascade's eps_abs (defaults such as OSQP's 1e-3 would fail QP_TOLERANCE outright)
BACKEND_SETTINGS: dict[str, dict] = {
    "proxqp": {"eps_abs": 1e-9, "eps_rel": 0.0},
    "osqp": {"eps_abs": 1e-9, "eps_rel": 0.0, "polishing": True, "max_iter": 100_000},
    "daqp": {},
    "quadprog": {},
    "clarabel": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10},
    "piqp": {"eps_abs": 1e-9, "eps_rel": 1e-12},
    "highs": {"primal_feasibility_tolerance": 1e-9, "dual_feasibility_tolerance": 1e-9},
}
#: ProxSuite through its own API: the cascade's settings (``hqp.cascade``)
PROXSUITE_SETTINGS = {"eps_abs": 1e-9, "eps_rel": 0.0, "max_iter": 200, "warm_max_iter": 20}
PROXSUITE_WARM = "proxsuite_api_warm"
#: as PROXSUITE_WARM, but ``update(..., update_preconditioner=False)``: the equilibration of the
#: first tick is kept (the cascade recomputes it every tick, most of its ``update``'s cost)
PROXSUITE_WARM_KEEP = "proxsuite_api_warm_keep_scaling"
PROXSUITE_COLD = "proxsuite_api_cold"
#: extra Cartesian levels of the level scaling (frame, name), after the scenario's own tasks
EXTRA_FRAMES = (("link_4", "elbow"), ("link_6", "wrist"), ("link_3", "link3"))
#: ticks (or QPs) a timed replay runs before the next takes over (``interleave``)
CHUNK = 250
#: [N m] torque limits of the synthetic arms: wide, so that the cascade's boxes do not bind
SYNTHETIC_TORQUE_LIMIT = 1e3
#: packages whose versions the record names (distribution names)
PACKAGES = (
    "pin",
    "proxsuite",
    "mujoco",
    "coal",
    "qpsolvers",
    "numpy",
    "scipy",
    "osqp",
    "daqp",
    "quadprog",
    "clarabel",
    "piqp",
    "highspy",
)


class BenchError(HqpError, ValueError):
    """Options the benchmark cannot run with, or a recording run that did not complete."""


@dataclass
class BenchOptions:
    """What ``hqp bench`` measures; see ``hqp bench --help``."""

    config: str = "configs/paper.yaml"
    out: str = "bench/results"
    ticks: int = 5000
    warmup: int = 500
    scaling_ticks: int = 1000
    levels: tuple[int, ...] = (1, 2, 3, 4, 5, 6)
    joints: tuple[int, ...] = (7, 14, 28)
    backends: tuple[str, ...] | None = None  # None: every installed one of BACKEND_SETTINGS
    plots: bool = True
    seed: int = 0

    def check(self) -> None:
        problems = []
        if self.ticks < 1 or self.warmup < 0 or self.scaling_ticks < 1:
            problems.append("need --ticks >= 1, --warmup >= 0 and --scaling-ticks >= 1")
        if any(k < 1 or k > 1 + len(EXTRA_FRAMES) + 2 for k in self.levels):
            problems.append(f"--levels must lie in 1..{3 + len(EXTRA_FRAMES)}")
        if any(n < 2 for n in self.joints):
            problems.append("--joints must be >= 2")
        unknown = [b for b in self.backends or () if b not in BACKEND_SETTINGS]
        if unknown:
            problems.append(f"unknown backends {unknown}; known: {', '.join(BACKEND_SETTINGS)}")
        if problems:
            raise BenchError("; ".join(problems))


@dataclass
class Recording:
    """Per-tick inputs of the controller from a closed-loop run: t [s], q [rad], q̇ [rad/s], τ_ext
    [N m], and the solver that drove the run."""

    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    tau_ext: np.ndarray
    solver: str


@dataclass
class LevelQP:
    """One level QP of the cascade at one tick (see the module docstring); n = joints."""

    tick: int
    level: int
    H: np.ndarray  # (n, n) [1/(kg m²)]
    q: np.ndarray  # (n,) linear term −H g [rad/s²]
    A: np.ndarray  # (k, n) independent equality rows, b = 0
    n_eq: int  # the cascade's (zero-padded) equality count for this level
    lb: np.ndarray | None  # (n,) [N m]
    ub: np.ndarray | None
    free: np.ndarray  # (n,) the closed form N_i g_i [N m]
    cascade: np.ndarray  # (n,) the cascade's δ_i in the loop [N m]
    solutions: dict[str, np.ndarray | None] = field(default_factory=dict)
    reference: np.ndarray | None = None
    reference_kind: str = ""


def _progress(message: str) -> None:
    print(f"[hqp bench] {message}", file=sys.stderr, flush=True)


# -- 1. ticks -----------------------------------------------------------------------------------
def record_states(scenario: Scenario, ticks: int) -> Recording:
    """(t, q, q̇, τ_ext) of the first ``ticks`` control ticks of a closed-loop run."""
    period = scenario.simulation.control_period
    result = simulate(scenario, duration=ticks * period)
    log = result.log
    if log["t"].size < ticks:
        raise BenchError(
            f"the closed-loop run of {scenario.name} stopped after {log['t'].size} of {ticks} "
            f"ticks: {result.stop_reason}"
        )
    return Recording(log["t"], log["q"], log["qdot"], log["tau_ext"], result.solver)


class Replay:
    """Feeds the first ``ticks`` recorded states to ``controller`` in order, ``step(count)``
    ticks at a time, and keeps the wall time [ns] of each ``Controller.compute`` call in
    ``times``. ``after(k, output)`` runs untimed after each tick."""

    def __init__(
        self,
        controller: Controller,
        rec: Recording,
        ticks: int,
        after: Callable[[int, object], None] | None = None,
    ) -> None:
        self.controller, self.rec, self.after = controller, rec, after
        self.times = np.empty(ticks)
        self.clock = rec.t.tolist()  # Python floats, as ``hqp.run`` passes t (numpy's are slower)
        self.k = 0

    @property
    def done(self) -> bool:
        return self.k >= self.times.size

    def step(self, count: int) -> None:
        compute, rec, after, times = self.controller.compute, self.rec, self.after, self.times
        external = self.controller.external is not None
        perf = time.perf_counter_ns
        stop = min(self.k + count, times.size)
        for k in range(self.k, stop):
            t, q, v = self.clock[k], rec.q[k], rec.qdot[k]
            tau_ext = rec.tau_ext[k] if external else None
            start = perf()
            out = compute(t, q, v, tau_ext)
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
    after: Callable[[int, object], None] | None = None,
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


def _stats(ns: np.ndarray) -> dict[str, float]:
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
        self.warmup, self.iterations, self.failures = warmup, [], 0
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
    have_coal = st.trocar is not None and st.tool_length
    if have_coal:
        shaft, point = coal.Capsule(0.0, st.tool_length), coal.Sphere(0.0)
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
            R, centre = tip.rotation, tip.translation - 0.5 * st.tool_length * tip.rotation[:, 2]
            start = perf()
            shaft_tf.setRotation(R)
            shaft_tf.setTranslation(centre)
            result.clear()
            distance(shaft_tf, trocar_tf, request, result)
            coal_ns[k] = perf() - start
    return {"pinocchio": pinocchio_ns, "coal": coal_ns if have_coal else None}


# -- 2. QP shootout -----------------------------------------------------------------------------
def capture_level_qps(controller: Controller, rec: Recording, warmup: int, ticks: int):
    """Replay the cascade and rebuild every level QP of the timed ticks from the tick's inputs
    (terms, the state's M⁻¹ and Cholesky factor, ĥ, the cascade's τ_{i−1}); see the module
    docstring. Ticks where the cascade reported a level not solved are skipped (their δ is a
    fallback, not a QP solution); returns (QPs, skipped ticks)."""
    from . import cascade

    pin_tol = getattr(cascade, "PIN_TOL", 1e-6)
    solver = controller.solver
    limits: TorqueLimits | None = getattr(solver, "limits", None)
    rank_tol = solver.rank_tol
    qps: list[LevelQP] = []
    skipped = 0

    def rebuild(k: int, out) -> None:
        nonlocal skipped
        if k < warmup:
            return
        if not out.solution.ok and "not solved" in out.solution.message:
            skipped += 1
            return
        st = controller.state
        H = 0.5 * (st.M_inv + st.M_inv.T)
        n = H.shape[0]
        if limits is not None:
            lo, hi = limits.lower - out.h, limits.upper - out.h
        tau = np.zeros(n)
        rows: list[np.ndarray] = []
        for i, (term, delta) in enumerate(zip(out.terms, out.solution.levels, strict=True)):
            above = np.vstack(rows) if rows else None
            F = feedforward_force(term, above, st.M_chol, H, tau, rank_tol)
            g = term.J.T @ F
            A, free = np.zeros((0, n)), g
            if above is not None:
                basis = row_basis(above, st.M_chol, rank_tol)
                if basis.rank:
                    A = (basis.B @ H) / basis.sigma[:, None]
                    free = g - basis.B.T @ ((basis.B @ (H @ g)) / basis.sigma**2)
            lb = ub = None
            if limits is not None:
                lb, ub = lo - tau, hi - tau
                pin_lb, pin_ub = np.abs(lb) < pin_tol, np.abs(ub) < pin_tol
                if i == 0:
                    pin_lb, pin_ub = pin_lb & (lb < 0.0), pin_ub & (ub > 0.0)
                lb, ub = np.where(pin_lb, 0.0, lb), np.where(pin_ub, 0.0, ub)
            n_eq = min(sum(r.shape[0] for r in rows), n)
            qps.append(
                LevelQP(k, i, H, -H @ g, A, n_eq, lb, ub, free, np.array(delta, dtype=float))
            )
            tau = tau + delta
            rows.append(term.J)

    replay(controller, rec, warmup + ticks, rebuild)
    return qps, skipped


def _qpsolvers_solve(name: str, qp: LevelQP, settings: dict) -> np.ndarray | None:
    import qpsolvers

    A = qp.A if qp.A.shape[0] else None
    b = np.zeros(qp.A.shape[0]) if A is not None else None
    try:
        x = qpsolvers.solve_qp(qp.H, qp.q, A=A, b=b, lb=qp.lb, ub=qp.ub, solver=name, **settings)
    except Exception:  # a backend that fails raises its own exception types
        return None
    return None if x is None or not np.all(np.isfinite(x)) else np.asarray(x, dtype=float)


class ProxSuiteLevels:
    """ProxSuite dense QPs through its own API, one per level, allocated once (as the cascade).

    ``warm``: ``update`` + ``WARM_START_WITH_PREVIOUS_RESULT`` (``warm_max_iter`` outer
    iterations), then a cold retry; not warm: ``init`` with the equality-constrained initial
    guess every time. ``keep_scaling``: ``update`` keeps the preconditioner of the last ``init``.
    ``solve`` returns the solution or None and the iterations."""

    def __init__(self, warm: bool, keep_scaling: bool = False) -> None:
        from proxsuite import proxqp

        self.proxqp, self.warm, self.keep_scaling = proxqp, warm, keep_scaling
        self.qps: dict[int, object] = {}
        self.ready: dict[int, bool] = {}

    def _qp(self, qp: LevelQP):
        level = self.qps.get(qp.level)
        if level is None:
            n = qp.H.shape[0]
            level = self.proxqp.dense.QP(n, qp.n_eq, 0, qp.lb is not None)
            s = level.settings
            s.eps_abs, s.eps_rel = PROXSUITE_SETTINGS["eps_abs"], PROXSUITE_SETTINGS["eps_rel"]
            s.verbose, s.max_iter_in = False, 50
            s.eps_primal_inf = s.eps_dual_inf = -1.0  # as the cascade: feasible by construction
            self.qps[qp.level], self.ready[qp.level] = level, False
        return level

    def solve(self, qp: LevelQP) -> tuple[np.ndarray | None, int]:
        IG = self.proxqp.InitialGuess
        level = self._qp(qp)
        n = qp.H.shape[0]
        A = np.zeros((qp.n_eq, n))
        A[: qp.A.shape[0]] = qp.A
        args = (qp.H, qp.q, A, np.zeros(qp.n_eq), None, None, None)
        args += (qp.lb, qp.ub) if qp.lb is not None else ()
        iterations = 0
        attempts = (True, False) if self.warm and self.ready[qp.level] else (False,)
        for warm in attempts:
            if warm:
                level.update(*args, update_preconditioner=not self.keep_scaling)
            else:
                level.cleanup()
                level.init(*args)
            s = level.settings
            s.initial_guess = (
                IG.WARM_START_WITH_PREVIOUS_RESULT
                if warm
                else IG.EQUALITY_CONSTRAINED_INITIAL_GUESS
            )
            s.max_iter = (
                PROXSUITE_SETTINGS["warm_max_iter"] if warm else PROXSUITE_SETTINGS["max_iter"]
            )
            level.solve()
            info, x = level.results.info, level.results.x
            iterations += int(info.iter)
            solved = info.status == self.proxqp.QPSolverOutput.PROXQP_SOLVED
            self.ready[qp.level] = bool(solved and np.all(np.isfinite(x)))
            if self.ready[qp.level]:
                return np.array(x), iterations
        return None, iterations


@contextlib.contextmanager
def _quiet_stdout():
    """Silence the C libraries' own prints on stdout (OSQP's polishing notes), at the fd level."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def _kkt_point(qp: LevelQP, lower: np.ndarray, upper: np.ndarray):
    """The minimiser with the bounds ``lower``/``upper`` (boolean masks) active, by one direct
    KKT solve, and its multipliers r = Hx + q + Aᵀλ on the fixed entries."""
    n = qp.H.shape[0]
    fixed = lower | upper
    x = np.zeros(n)
    x[lower], x[upper] = qp.lb[lower], qp.ub[upper]
    free = ~fixed
    k = qp.A.shape[0]
    Hf = qp.H[np.ix_(free, free)]
    Af = qp.A[:, free]
    K = np.block([[Hf, Af.T], [Af, np.zeros((k, k))]])
    rhs = np.concatenate(
        [-(qp.q[free] + qp.H[np.ix_(free, fixed)] @ x[fixed]), -qp.A[:, fixed] @ x[fixed]]
    )
    sol = np.linalg.lstsq(K, rhs, rcond=None)[0]
    x[free] = sol[: free.sum()]
    lam = sol[free.sum() :]
    r = qp.H @ x + qp.q + qp.A.T @ lam
    return x, r


def _certified(qp: LevelQP, x: np.ndarray, tol: float = 1e-9) -> np.ndarray | None:
    """Polish a candidate solution on its active set and return it if it meets the KKT
    conditions of the (strictly convex, hence uniquely solved) QP; else None."""
    scale = max(1.0, float(np.abs(qp.lb).max()), float(np.abs(qp.ub).max()))
    lower = np.abs(x - qp.lb) <= 1e-7 * scale
    upper = (np.abs(x - qp.ub) <= 1e-7 * scale) & ~lower
    y, r = _kkt_point(qp, lower, upper)
    gscale = max(1.0, float(np.abs(qp.q).max()))
    ok = (
        np.all(y >= qp.lb - tol * scale)
        and np.all(y <= qp.ub + tol * scale)
        and (qp.A.shape[0] == 0 or np.abs(qp.A @ y).max() <= tol * gscale)
        and np.all(np.abs(r[~(lower | upper)]) <= 1e-7 * gscale)  # stationarity where free
        and np.all(r[lower] >= -1e-7 * gscale)  # lower bound pushes up
        and np.all(r[upper] <= 1e-7 * gscale)
    )
    return y if ok else None


def _reference(qp: LevelQP) -> None:
    if qp.lb is None or (np.all(qp.free >= qp.lb) and np.all(qp.free <= qp.ub)):
        qp.reference, qp.reference_kind = qp.free, "closed form"
        return
    for x in qp.solutions.values():
        if x is not None:
            y = _certified(qp, x)
            if y is not None:
                qp.reference, qp.reference_kind = y, "KKT"
                return
    qp.reference_kind = "none"


class _QPJob:
    """One solver through the QPs in order (``interleave`` it with the others): a chunk of
    consecutive QPs at a time, so a solver runs warm as in a controller."""

    def __init__(self, name: str, solve: Callable, qps: list[LevelQP]) -> None:
        self.name, self.solve, self.qps = name, solve, qps
        self.times = np.zeros(len(qps))
        self.j = 0

    @property
    def done(self) -> bool:
        return self.j >= len(self.qps)

    def step(self, count: int) -> None:
        perf, name, solve = time.perf_counter_ns, self.name, self.solve
        stop = min(self.j + count, len(self.qps))
        for j in range(self.j, stop):
            qp = self.qps[j]
            start = perf()
            qp.solutions[name] = solve(qp)
            self.times[j] = perf() - start
        self.j = stop


def qp_shootout(qps: list[LevelQP], backends: Sequence[str]) -> dict:
    """Solve every captured QP with ProxSuite's own API (warm and cold) and each backend;
    per solver: times [us], failures, max abs error [N m] against the reference."""
    solvers: dict[str, Callable[[LevelQP], np.ndarray | None]] = {}
    variants = {
        PROXSUITE_WARM: ProxSuiteLevels(warm=True),
        PROXSUITE_WARM_KEEP: ProxSuiteLevels(warm=True, keep_scaling=True),
        PROXSUITE_COLD: ProxSuiteLevels(warm=False),
    }
    iterations = {name: [] for name in variants}

    def proxsuite(levels: ProxSuiteLevels, name: str):
        def solve(qp: LevelQP):
            x, its = levels.solve(qp)
            iterations[name].append(its)
            return x

        return solve

    for name, levels in variants.items():
        solvers[name] = proxsuite(levels, name)
    for name in backends:
        settings = BACKEND_SETTINGS[name]
        solvers[name] = lambda qp, name=name, settings=settings: _qpsolvers_solve(
            name, qp, settings
        )
    jobs = {name: _QPJob(name, solve, qps) for name, solve in solvers.items()}
    with warnings.catch_warnings(), _quiet_stdout():
        warnings.simplefilter("ignore")  # qpsolvers' notes on dense → sparse conversions
        interleave(list(jobs.values()))
    times = {name: job.times for name, job in jobs.items()}
    for qp in qps:
        qp.solutions["cascade (in the loop)"] = qp.cascade
        _reference(qp)
    kinds = [qp.reference_kind for qp in qps]
    referenced = [qp for qp in qps if qp.reference is not None]
    results = {}
    for name in [*solvers, "cascade (in the loop)"]:
        errors = [
            float(np.abs(qp.solutions[name] - qp.reference).max())
            for qp in referenced
            if qp.solutions[name] is not None
        ]
        failed = sum(qp.solutions[name] is None for qp in qps)
        max_error = max(errors) if errors else float("nan")
        entry = {
            "qp_max_abs_error": max_error,
            "qp_median_abs_error": float(np.median(errors)) if errors else float("nan"),
            "failed": int(failed),
            "correct": bool(failed == 0 and errors and max_error < QP_TOLERANCE),
        }
        if name in times:
            entry.update({f"qp_solve_us_{k}": v for k, v in _stats(times[name]).items()})
            entry["settings"] = (
                dict(PROXSUITE_SETTINGS) if name.startswith("proxsuite") else BACKEND_SETTINGS[name]
            )
            entry["interface"] = (
                "proxsuite.proxqp.dense.QP" if name.startswith("proxsuite") else "qpsolvers"
            )
        if iterations.get(name):
            entry["iterations_median"] = float(np.median(iterations[name]))
            entry["iterations_max"] = int(np.max(iterations[name]))
        results[name] = entry
    timed = [name for name in solvers if results[name]["correct"]]
    fastest = min(timed, key=lambda name: results[name]["qp_solve_us_median"]) if timed else None
    capture = [float(np.abs(qp.cascade - qp.reference).max()) for qp in referenced]
    active = sum(
        1
        for qp in referenced
        if qp.lb is not None
        and (np.any(qp.reference <= qp.lb + 1e-9) or np.any(qp.reference >= qp.ub - 1e-9))
    )
    return {
        "qp_count": len(qps),
        "qp_tolerance_nm": QP_TOLERANCE,
        "reference_kinds": {kind: kinds.count(kind) for kind in sorted(set(kinds))},
        "qps_with_active_bound": active,
        "capture_max_abs_diff_nm": max(capture) if capture else float("nan"),
        "fastest_correct": fastest,
        "backends": results,
    }


# -- 3. scaling ---------------------------------------------------------------------------------
def level_stacks(scenario: Scenario, levels: Sequence[int]) -> dict[int, Scenario]:
    """Scenarios with 1…6 levels: the scenario's own non-joint tasks, then Cartesian tasks on
    the frames of ``EXTRA_FRAMES`` holding their initial position; the joint compliance last
    from 3 levels on (so 3 levels is the paper's stack). External-torque compensation is
    dropped (it needs more levels than some stacks have)."""
    data = scenario.model_dump(mode="python")
    stack = data["controller"]["stack"]
    joint = next((t for t in stack if t["type"] == "joint_compliance"), None)
    if joint is None:
        joint = {
            "name": "posture",
            "type": "joint_compliance",
            "stiffness": 100.0,
            "damping_ratio": 30.0,
            "reference": {"type": "initial"},
        }
    others = [t for t in stack if t["type"] != "joint_compliance"]
    others += [
        {
            "name": name,
            "type": "cartesian_impedance",
            "frame": frame,
            "stiffness": 300.0,
            "damping": 30.0,
            "reference": {"type": "constant", "point": "initial"},
        }
        for frame, name in EXTRA_FRAMES
    ]
    data["controller"]["external_torque"] = None
    scenarios = {}
    for k in levels:
        data["controller"]["stack"] = others[:k] if k < 3 else [*others[: k - 1], joint]
        data["name"] = f"{scenario.name}_{k}_levels"
        try:
            scenarios[k] = parse_scenario(data, f"<{scenario.name}, {k} levels>")
        except ConfigError as error:
            _progress(f"skipping {k} levels: {error}")
    return scenarios


def serial_arm(n: int, seed: int = 0, tool_length: float = 0.15) -> pin.Model:
    """A serial arm of n revolute joints with alternating axes (z, y, z, …), ~1.1 m long,
    random but plausible link inertias (rods of radius 6 cm, ~20 kg in all, heavier at the
    base, each ±20 %), armature 0.01 kg m², frames ``link_i``, ``flange`` and ``tool_tip``
    (``tool_length`` beyond the flange along its z axis)."""
    rng = np.random.default_rng(seed * 1000 + n)
    model = pin.Model()
    length, radius = 1.1 / n, 0.06
    parent, placement = 0, pin.SE3.Identity()
    for i in range(n):
        joint = pin.JointModelRZ() if i % 2 == 0 else pin.JointModelRY()
        jid = model.addJoint(parent, joint, placement, f"J{i + 1}")
        mass = 20.0 / n * 1.5 * (1.0 - 0.6 * i / n) * rng.uniform(0.8, 1.2)
        com = np.array([rng.normal(0, 0.005), rng.normal(0, 0.005), 0.5 * length])
        I_xx = mass * (3 * radius**2 + length**2) / 12.0
        inertia = np.diag([I_xx, I_xx, 0.5 * mass * radius**2]) * rng.uniform(0.8, 1.2, 3)
        model.appendBodyToJoint(jid, pin.Inertia(mass, com, inertia), pin.SE3.Identity())
        model.addFrame(pin.Frame(f"link_{i + 1}", jid, pin.SE3.Identity(), pin.FrameType.BODY))
        parent, placement = jid, pin.SE3(np.eye(3), np.array([0.0, 0.0, length]))
    for name, offset in ((FLANGE, length), (TOOL_TIP, length + tool_length)):
        frame = pin.Frame(
            name, parent, pin.SE3(np.eye(3), np.array([0.0, 0.0, offset])), pin.FrameType.OP_FRAME
        )
        model.addFrame(frame)
    model.armature = np.full(n, 0.01)
    return model


def synthetic_run(n: int, ticks: int, seed: int, scenario: Scenario):
    """A smooth random joint trajectory for the n-joint arm (q0 bent ±0.6 rad, each joint
    oscillating by ±0.1 rad at 0.2–0.5 Hz), and a factory of its controllers for a solver:
    tool tip 5 mm from its initial position, RCM with the trocar on the shaft 1 mm off its axis,
    joint compliance about q0 (the scenario's gains where it has them)."""
    tool_length = 0.15
    model = serial_arm(n, seed, tool_length)
    rng = np.random.default_rng(seed * 1000 + n + 1)
    q0 = rng.uniform(-0.6, 0.6, n)
    amplitude, freq, phase = (
        rng.uniform(0.05, 0.1, n),
        rng.uniform(0.2, 0.5, n),
        rng.uniform(0, 6, n),
    )
    period = scenario.simulation.control_period
    t = np.arange(ticks) * period
    arg = 2 * np.pi * freq[None, :] * t[:, None] + phase[None, :]
    q = q0 + amplitude * (np.sin(arg) - np.sin(phase))
    qdot = amplitude * 2 * np.pi * freq * np.cos(arg)
    rec = Recording(t, q, qdot, np.zeros_like(q), "synthetic")

    probe = RobotState(model, (TOOL_TIP, FLANGE)).update(q[0], np.zeros(n))
    tip, R = probe.frame_position(TOOL_TIP).copy(), probe.frame_rotation(TOOL_TIP).copy()
    trocar = tip - 0.4 * tool_length * R[:, 2] + 0.001 * R[:, 0]
    stack = {task.type: task for task in scenario.controller.stack}
    cart, rcm = stack.get("cartesian_impedance"), stack.get("rcm")
    gains = (cart.stiffness, cart.damping) if cart else (700.0, 70.0)
    cc = scenario.controller

    def make(solver: str) -> Controller:
        state = RobotState(model, (TOOL_TIP, FLANGE), tool_length=tool_length, trocar=trocar)
        state.update(q[0], qdot[0])
        tasks = [
            CartesianImpedance(
                CartesianImpedance.Config(
                    name="tool_tip",
                    type="cartesian_impedance",
                    stiffness=gains[0],
                    damping=gains[1],
                    reference={"type": "constant", "point": (tip + 0.005).tolist()},
                ),
                state,
            ),
            Rcm(
                Rcm.Config(
                    name="rcm",
                    type="rcm",
                    formulation=rcm.formulation if rcm else "distance",
                    stiffness=rcm.stiffness if rcm else 500.0,
                    damping=rcm.damping if rcm else 50.0,
                ),
                state,
            ),
            JointCompliance(
                JointCompliance.Config(
                    name="posture",
                    type="joint_compliance",
                    stiffness=100.0,
                    damping_ratio=30.0,
                    reference={"type": "initial"},
                ),
                state,
            ),
        ]
        limit = np.full(n, SYNTHETIC_TORQUE_LIMIT)
        limits = TorqueLimits(-limit, limit)
        options = {"rank_tol": cc.rank_tolerance}
        if solver == "cascade_qp":
            options.update(max_iter=cc.qp.max_iter, eps_abs=cc.qp.eps_abs)
        solver_obj = solver_class(solver)([task.dim for task in tasks], limits, **options)
        return Controller(state, tasks, solver_obj, limits, rank_tol=cc.rank_tolerance)

    return rec, make


def _exponent(x: Sequence[float], y: Sequence[float]) -> float | None:
    """Slope of log y against log x (least squares): y ∝ x^slope."""
    if len(x) < 2:
        return None
    return float(np.polyfit(np.log(np.asarray(x, float)), np.log(np.asarray(y, float)), 1)[0])


def scaling(scenario: Scenario, rec: Recording, options: BenchOptions) -> dict:
    """Tick medians against levels and joints (all points interleaved), with the fitted
    exponents and the marginal costs (linear fits)."""
    warmup = min(options.warmup, max(rec.t.size - options.scaling_ticks, 0))
    ticks = min(options.scaling_ticks, rec.t.size - warmup)
    out: dict = {"levels": {}, "joints": {}, "ticks": ticks}
    points: dict[tuple[str, int, str], Timing] = {}
    for k, sc in level_stacks(scenario, options.levels).items():
        out["levels"][k] = {"stack": [f"{t.name} ({t.type})" for t in sc.controller.stack]}
        for solver in SOLVERS:
            make = functools.partial(build_controller, sc, solver)
            points["levels", k, solver] = Timing(make, rec, warmup, ticks)
    synthetic_warmup = 100
    for n in options.joints:
        rec_n, factory = synthetic_run(n, synthetic_warmup + ticks, options.seed, scenario)
        out["joints"][n] = {
            "stack": ["tool_tip (cartesian_impedance)", "rcm (rcm)", "posture (joint_compliance)"]
        }
        for solver in SOLVERS:
            make = functools.partial(factory, solver)
            points["joints", n, solver] = Timing(make, rec_n, synthetic_warmup, ticks)
    _progress(f"scaling: {len(points)} points, interleaved")
    interleave([job for timing in points.values() for job in timing.jobs])
    for (axis, x, solver), timing in points.items():
        stages, _, failures = timing.result()
        out[axis][x][solver] = {name: _stats(v)["median"] for name, v in stages.items()}
        out[axis][x][solver]["solver_failures"] = failures
    fits: dict = {}
    slopes: dict = {}
    for axis in ("levels", "joints"):
        xs = sorted(out[axis])
        for solver in SOLVERS:
            for stage in ("total", "solve"):
                ys = [out[axis][x][solver][stage] for x in xs]
                fits[f"{solver}_{stage}_vs_{axis}"] = _exponent(xs, ys)
                if len(xs) > 1:  # and the marginal cost: us per level, us per joint
                    slopes[f"{solver}_{stage}_us_per_{axis[:-1]}"] = float(np.polyfit(xs, ys, 1)[0])
    out["exponents"], out["linear_slopes"] = fits, slopes
    return out


# -- record -------------------------------------------------------------------------------------
def versions() -> dict[str, str | None]:
    found = {}
    for package in PACKAGES:
        try:
            found[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            found[package] = None
    found["pinocchio (module)"] = pin.__version__
    found["python"] = platform.python_version()
    return found


def machine() -> dict:
    cpu = cpu_model()
    try:
        load = os.getloadavg()
    except OSError:
        load = None
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "load_average": load,
        "description": machine_description(),
    }


def _git_commit() -> str | None:
    root = Path(__file__).resolve().parents[1]
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=5
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain"], cwd=root, capture_output=True, text=True, timeout=5
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return (commit + ("+dirty" if dirty else "")) or None


def _resolve_config(path: str) -> Path:
    p = Path(path)
    if not p.exists() and not p.is_absolute():
        repo = Path(__file__).resolve().parents[1] / p  # the default, run from elsewhere
        if repo.exists():
            return repo
    return p


def run_benchmark(options: BenchOptions) -> dict:
    """All measurements; returns the record written to ``bench.json``."""
    options.check()
    config = _resolve_config(options.config)
    scenario = load_scenario(config)
    installed = _installed_backends()
    backends = list(options.backends) if options.backends is not None else installed
    missing = [b for b in backends if b not in installed]
    if missing:
        raise BenchError(f"backends not installed: {missing}; installed: {installed}")
    n_ticks = options.warmup + options.ticks
    _progress(f"recording {n_ticks} closed-loop ticks of {scenario.name}")
    rec = record_states(scenario, n_ticks)
    record: dict = {
        "scenario": scenario.name,
        "config": str(config),
        "recorded_with": rec.solver,
        "ticks": options.ticks,
        "warmup": options.warmup,
        "date_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "git_commit": _git_commit(),
        "machine": machine(),
        "versions": versions(),
        "stack": [f"{t.name} ({t.type})" for t in scenario.controller.stack],
    }
    ticks: dict = {}
    _progress(f"timing {', '.join(SOLVERS)}, interleaved: {options.warmup} + {options.ticks} ticks")
    timings = {
        solver: Timing(
            functools.partial(build_controller, scenario, solver),
            rec,
            options.warmup,
            options.ticks,
        )
        for solver in SOLVERS
    }
    interleave([job for timing in timings.values() for job in timing.jobs])
    for solver, timing in timings.items():
        stages, iterations, failures = timing.result()
        key = "projector" if solver == "projector" else "cascade"
        entry = {name: _stats(values) for name, values in stages.items()}
        entry["solver_failures"] = failures
        if iterations.size and iterations.any():
            entry["iterations_median_per_level"] = np.median(iterations, axis=0).tolist()
            entry["iterations_max_per_level"] = iterations.max(axis=0).tolist()
        ticks[solver] = entry
        record[f"{key}_tick_us_median"] = entry["total"]["median"]
        record[f"{key}_tick_us_p95"] = entry["total"]["p95"]
        record[f"{key}_tick_us_max"] = entry["total"]["max"]
        for stage in ("update", "tasks", "solve", "other"):
            record[f"{key}_{stage}_us_median"] = entry[stage]["median"]
            record[f"{key}_{stage}_us_p95"] = entry[stage]["p95"]
        record.setdefault("_tick_ns", {})[solver] = stages["total"]  # plot only, not in the JSON
    lib = library_times(build_controller(scenario, "projector"), rec, options.warmup, options.ticks)
    record["update_pinocchio_us_median"] = _stats(lib["pinocchio"])["median"]
    record["update_coal_us_median"] = (
        _stats(lib["coal"])["median"] if lib["coal"] is not None else None
    )
    record["tick_stages"] = ticks

    _progress(f"capturing the cascade's level QPs of {options.ticks} ticks")
    qps, skipped = capture_level_qps(
        build_controller(scenario, "cascade_qp"), rec, options.warmup, options.ticks
    )
    _progress(f"QP shootout: {len(qps)} QPs, ProxSuite API + {', '.join(backends)}")
    shootout = qp_shootout(qps, backends)
    shootout["skipped_ticks"] = skipped
    record["qp"] = shootout
    record["fastest_correct_backend"] = shootout["fastest_correct"]
    record["scaling"] = scaling(scenario, rec, options)
    return record


def _installed_backends() -> list[str]:
    import qpsolvers

    return [name for name in BACKEND_SETTINGS if name in qpsolvers.available_solvers]


# -- output -------------------------------------------------------------------------------------
def _json_safe(value):
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items() if not str(k).startswith("_")}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def write_outputs(record: dict, out: Path, plots: bool = True) -> list[Path]:
    """bench.json, bench.csv and the plots in ``out``; returns the files written."""
    out.mkdir(parents=True, exist_ok=True)
    files = [out / "bench.json", out / "bench.csv"]
    files[0].write_text(json.dumps(_json_safe(record), indent=2) + "\n")
    with files[1].open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(
            [
                "section",
                "name",
                "x",
                "stage",
                "median_us",
                "p95_us",
                "max_us",
                "max_abs_error_nm",
                "failed",
                "correct",
            ]
        )
        for solver, entry in record["tick_stages"].items():
            for stage in ("total", "update", "tasks", "solve", "other"):
                s = entry[stage]
                writer.writerow(
                    [
                        "tick",
                        solver,
                        "",
                        stage,
                        s["median"],
                        s["p95"],
                        s["max"],
                        "",
                        entry["solver_failures"],
                        "",
                    ]
                )
        for name, entry in record["qp"]["backends"].items():
            writer.writerow(
                [
                    "qp",
                    name,
                    "",
                    "solve",
                    entry.get("qp_solve_us_median", ""),
                    entry.get("qp_solve_us_p95", ""),
                    entry.get("qp_solve_us_max", ""),
                    entry["qp_max_abs_error"],
                    entry["failed"],
                    entry["correct"],
                ]
            )
        for axis in ("levels", "joints"):
            for x, entry in record["scaling"][axis].items():
                for solver in SOLVERS:
                    for stage in ("total", "update", "tasks", "solve", "other"):
                        writer.writerow(
                            [
                                f"scaling_{axis}",
                                solver,
                                x,
                                stage,
                                entry[solver][stage],
                                "",
                                "",
                                "",
                                "",
                                "",
                            ]
                        )
    if plots:
        files += plot(record, out)
    return files


def plot(record: dict, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import ticker

    files = []
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    for solver, ns in record["_tick_ns"].items():
        us = np.asarray(ns) / 1e3
        lo = max(float(us.min()), 1.0)
        hi = max(float(us.max()), 1.01 * lo)
        ax1.hist(us, bins=np.geomspace(lo, hi, 80), histtype="step", label=solver)
    ax1.set(
        xscale="log",
        xlabel="tick [us]",
        ylabel="ticks",
        title=f"Controller.compute, {record['scenario']}",
    )
    ax1.legend()
    bottom = np.zeros(2)
    names = list(record["tick_stages"])
    for stage in ("update", "tasks", "solve", "other"):
        values = np.array([record["tick_stages"][s][stage]["median"] for s in names])
        ax2.bar(names, values, bottom=bottom, label=stage)
        bottom += values
    ax2.set(ylabel="median [us]", title="breakdown (medians, instrumented replay)")
    ax2.legend()
    fig.tight_layout()
    files.append(out / "bench_ticks.png")
    fig.savefig(files[-1], dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4))
    entries = [(n, e) for n, e in record["qp"]["backends"].items() if "qp_solve_us_median" in e]
    entries.sort(key=lambda item: item[1]["qp_solve_us_median"])
    labels = [n for n, _ in entries]
    medians = [e["qp_solve_us_median"] for _, e in entries]
    colors = ["tab:green" if e["correct"] else "tab:red" for _, e in entries]
    ax.barh(labels, medians, color=colors)
    for i, (_, e) in enumerate(entries):
        err = e["qp_max_abs_error"]
        ax.text(
            medians[i],
            i,
            f"  err {err:.1e} N m" + ("" if not e["failed"] else f", {e['failed']} failed"),
            va="center",
            fontsize=8,
        )
    ax.set(
        xscale="log",
        xlabel="median solve time per level QP [us]",
        title=f"{record['qp']['qp_count']} level QPs of the cascade; "
        f"green: max error < {QP_TOLERANCE:g} N m",
    )
    ax.invert_yaxis()
    fig.tight_layout()
    files.append(out / "bench_qp.png")
    fig.savefig(files[-1], dpi=120)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    fits = record["scaling"]["exponents"]
    for ax, axis, label in zip(
        axes, ("levels", "joints"), ("levels (tasks)", "joints n"), strict=True
    ):
        xs = sorted(record["scaling"][axis], key=float)
        for solver in SOLVERS:
            ys = [record["scaling"][axis][x][solver]["total"] for x in xs]
            slope = fits.get(f"{solver}_total_vs_{axis}")
            text = f"{solver} (∝ {axis}^{slope:.2f})" if slope is not None else solver
            ax.plot([float(x) for x in xs], ys, "o-", label=text)
        ax.set(xscale="log", yscale="log", xlabel=label, ylabel="tick median [us]")
        ax.xaxis.set_major_locator(ticker.FixedLocator([float(x) for x in xs]))
        ax.xaxis.set_major_formatter(ticker.ScalarFormatter())
        ax.xaxis.set_minor_locator(ticker.NullLocator())
        ax.yaxis.set_major_formatter(ticker.ScalarFormatter())
        ax.yaxis.set_minor_formatter(ticker.ScalarFormatter())
        ax.legend()
    axes[0].set_title(f"{record['scenario']}: levels")
    axes[1].set_title("synthetic serial arms: tip > RCM > posture")
    fig.tight_layout()
    files.append(out / "bench_scaling.png")
    fig.savefig(files[-1], dpi=120)
    plt.close(fig)
    return files


def format_report(record: dict) -> str:
    """The tables ``hqp bench`` prints."""
    m = record["machine"]
    lines = [
        f"hqp bench: {record['scenario']} ({record['config']}), {record['ticks']} ticks after "
        f"{record['warmup']} warm-up, states recorded with {record['recorded_with']}",
        f"machine: {m['cpu']}, {m['cores']} cores; load average {m['load_average']}",
        "",
        "per tick [us]       median      p95      max | medians: update  tasks  solve  other",
    ]
    for solver, e in record["tick_stages"].items():
        lines.append(
            f"{solver:<16}{e['total']['median']:>10.1f}{e['total']['p95']:>9.1f}{e['total']['max']:>9.0f}"
            f" |          {e['update']['median']:>6.1f} {e['tasks']['median']:>6.1f}"
            f" {e['solve']['median']:>6.1f} {e['other']['median']:>6.1f}"
        )
    coal_us = record["update_coal_us_median"]
    lines.append(
        f"in the update: Pinocchio {record['update_pinocchio_us_median']:.1f} us, Coal "
        + (f"{coal_us:.1f} us" if coal_us is not None else "-")
        + " (medians)"
    )
    qp = record["qp"]
    kinds = ", ".join(f"{v} {k}" for k, v in qp["reference_kinds"].items())
    lines += [
        "",
        f"QP shootout: {qp['qp_count']} level QPs ({qp['qps_with_active_bound']} with an active "
        f"bound); reference: {kinds}; rebuilt vs the cascade's δ: "
        f"{qp['capture_max_abs_diff_nm']:.1e} N m",
        "solver                            median us   p95 us   max abs err [N m]  failed  correct",
    ]
    for name, e in sorted(
        qp["backends"].items(), key=lambda item: item[1].get("qp_solve_us_median", math.inf)
    ):
        med = e.get("qp_solve_us_median")
        p95 = e.get("qp_solve_us_p95")
        lines.append(
            f"{name:<32}{(f'{med:10.1f}' if med is not None else '         -')}"
            f"{(f'{p95:9.1f}' if p95 is not None else '        -')}"
            f"{e['qp_max_abs_error']:>20.2e}{e['failed']:>8}  {'yes' if e['correct'] else 'no'}"
        )
    lines.append(
        f"fastest correct (max abs error < {qp['qp_tolerance_nm']:g} N m, no failure): "
        f"{qp['fastest_correct']}"
    )
    sc = record["scaling"]
    lines += ["", f"scaling (tick medians [us], {sc['ticks']} ticks each)"]
    for axis in ("levels", "joints"):
        xs = sorted(sc[axis], key=float)
        head = f"{axis:<10}" + "".join(f"{x:>9}" for x in xs)
        lines.append(head + f"   exponent   us per {axis[:-1]}")
        for solver in SOLVERS:
            slope = sc["exponents"].get(f"{solver}_total_vs_{axis}")
            linear = sc["linear_slopes"].get(f"{solver}_total_us_per_{axis[:-1]}")
            lines.append(
                f"{solver:<10}"
                + "".join(f"{sc[axis][x][solver]['total']:>9.1f}" for x in xs)
                + (f"   {slope:8.2f}   {linear:10.1f}" if slope is not None else "          -")
            )
    return "\n".join(lines)


def main(options: BenchOptions) -> int:
    record = run_benchmark(options)
    out = Path(options.out)
    files = write_outputs(record, out, options.plots)
    print(format_report(record))
    print("wrote " + ", ".join(str(f) for f in files))
    return 0


def parse_list(text: str, cast=int) -> tuple:
    """'1,2,3' → (1, 2, 3)."""
    try:
        return tuple(cast(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise BenchError(f"expected a comma-separated list, got {text!r}") from None
