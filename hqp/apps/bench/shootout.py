"""QP shootout: the cascade's level QPs (``hqp.apps.bench.levelqp``) on each QP solver.

Each captured QP is solved by the cascade's own engines (``hqp.solvers.engine.LevelEngine``,
``ENGINE_NAMES``: ProxSuite as the cascade runs it, warm-started and polished, and the dual
active-set method), by ProxSuite through its own API with the bench's settings (one dense QP
per level, allocated once: ``update`` + warm start, and cold ``init``) and by every installed
qpsolvers backend of ``BACKEND_SETTINGS``. A solver is *correct* when it solved every QP with a
max abs error below ``QP_TOLERANCE`` against the reference. The solvers run interleaved
(``interleave``), ``CHUNK`` QPs at a time.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeAlias

import numpy as np

from hqp.apps.bench.levelqp import CapturedQP, attach_reference
from hqp.apps.bench.settings import (
    BACKEND_SETTINGS,
    PROXSUITE_COLD,
    PROXSUITE_SETTINGS,
    PROXSUITE_WARM,
    PROXSUITE_WARM_KEEP,
    QP_TOLERANCE,
)
from hqp.apps.bench.ticks import interleave, time_stats

Solve: TypeAlias = Callable[[CapturedQP], np.ndarray | None]
"""A solver of one level QP: its solution, or None when it failed."""
_CASCADE = "cascade (in the loop)"  # the cascade's own δ_i, in the results as a solver
#: the cascade's engines in the shoot-out, by ``controller.qp.engine``
ENGINE_NAMES = {"proxsuite": "engine: proxsuite", "active_set": "engine: active_set"}
#: the cascade's tolerance of a level QP, relative to its torque scale (``controller.qp.eps_abs``)
ENGINE_EPS = 1e-10


def _qpsolvers_solve(name: str, qp: CapturedQP, settings: dict) -> np.ndarray | None:
    import qpsolvers

    p = qp.problem
    A, b = (p.A, p.b) if p.A.shape[0] else (None, None)
    try:
        x = qpsolvers.solve_qp(
            p.P, p.c, A=A, b=b, lb=p.box_lower, ub=p.box_upper, solver=name, **settings
        )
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
        self.qps: dict[int, Any] = {}  # proxqp.dense.QP (proxsuite ships no type information)
        self.ready: dict[int, bool] = {}

    def _qp(self, qp: CapturedQP) -> Any:
        level = self.qps.get(qp.level)
        if level is None:
            n = qp.problem.P.shape[0]
            level = self.proxqp.dense.QP(n, qp.n_eq, 0, qp.problem.box_lower is not None)
            s = level.settings
            s.eps_abs, s.eps_rel = PROXSUITE_SETTINGS["eps_abs"], PROXSUITE_SETTINGS["eps_rel"]
            s.verbose, s.max_iter_in = False, 50
            s.eps_primal_inf = s.eps_dual_inf = -1.0  # as the cascade: feasible by construction
            self.qps[qp.level], self.ready[qp.level] = level, False
        return level

    def solve(self, qp: CapturedQP) -> tuple[np.ndarray | None, int]:
        IG = self.proxqp.InitialGuess
        level = self._qp(qp)
        p = qp.problem
        A = np.zeros((qp.n_eq, p.n_var))
        A[: p.A.shape[0]] = p.A
        args: tuple[np.ndarray | None, ...] = (p.P, p.c, A, np.zeros(qp.n_eq), None, None, None)
        args += (p.box_lower, p.box_upper) if p.box_lower is not None else ()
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
def _quiet_stdout() -> Iterator[None]:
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


class _QPJob:
    """One solver through the QPs in order (``interleave`` it with the others): a chunk of
    consecutive QPs at a time, so a solver runs warm as in a controller."""

    def __init__(self, name: str, solve: Solve, qps: list[CapturedQP]) -> None:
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


def qp_shootout(qps: list[CapturedQP], backends: Sequence[str]) -> dict:
    """Solve every captured QP with ProxSuite's own API (warm and cold) and each backend;
    per solver: times [us], failures, max abs error [N m] against the reference."""
    iterations: dict[str, list[int]] = {}
    solvers = {
        **_engine_solvers(iterations, qps),
        **_proxsuite_solvers(iterations),
        **_backend_solvers(backends),
    }
    times = _time_solvers(solvers, qps)
    for qp in qps:
        qp.solutions[_CASCADE] = qp.cascade
        attach_reference(qp)
    kinds = [qp.reference_kind for qp in qps]
    referenced = [(qp, qp.reference) for qp in qps if qp.reference is not None]
    results = {
        name: _solver_entry(name, qps, referenced, times.get(name), iterations.get(name))
        for name in [*solvers, _CASCADE]
    }
    timed = [name for name in solvers if results[name]["correct"]]
    fastest = min(timed, key=lambda name: results[name]["qp_solve_us_median"]) if timed else None
    capture = [float(np.abs(qp.cascade - reference).max()) for qp, reference in referenced]
    return {
        "qp_count": len(qps),
        "qp_tolerance_nm": QP_TOLERANCE,
        "reference_kinds": {kind: kinds.count(kind) for kind in sorted(set(kinds))},
        "qps_with_active_bound": _active_bound_count(referenced),
        "capture_max_abs_diff_nm": max(capture) if capture else float("nan"),
        "fastest_correct": fastest,
        "backends": results,
    }


def _engine_solvers(iterations: dict[str, list[int]], qps: list[CapturedQP]) -> dict[str, Solve]:
    """The cascade's level engines, each its own ``LevelEngine`` (its warm starts across the
    QPs in order, as in the loop), on the level as the cascade built it; each solve appends
    its iterations (Newton steps, or the active-set method's steps) to ``iterations[name]``."""
    from hqp.solvers.engine import LevelEngine

    levels = 1 + max((qp.level for qp in qps), default=0)

    def engine(name: str, active_set: bool) -> Solve:
        levels_engine = LevelEngine(levels, int(PROXSUITE_SETTINGS["max_iter"]), active_set)
        iterations[name] = []

        def solve(qp: CapturedQP) -> np.ndarray | None:
            p = qp.source
            assert p is not None  # (captured from the cascade)
            result = levels_engine.solve(qp.level, p, ENGINE_EPS * p.scale)
            iterations[name].append(result.iterations)
            return result.delta

        return solve

    return {name: engine(name, key == "active_set") for key, name in ENGINE_NAMES.items()}


def _proxsuite_solvers(iterations: dict[str, list[int]]) -> dict[str, Solve]:
    """ProxSuite's own API, warm, warm keeping the scaling and cold; each solve appends its
    iteration count to ``iterations[name]``."""
    variants = {
        PROXSUITE_WARM: ProxSuiteLevels(warm=True),
        PROXSUITE_WARM_KEEP: ProxSuiteLevels(warm=True, keep_scaling=True),
        PROXSUITE_COLD: ProxSuiteLevels(warm=False),
    }
    iterations.update({name: [] for name in variants})

    def proxsuite(levels: ProxSuiteLevels, name: str) -> Solve:
        def solve(qp: CapturedQP) -> np.ndarray | None:
            x, its = levels.solve(qp)
            iterations[name].append(its)
            return x

        return solve

    return {name: proxsuite(levels, name) for name, levels in variants.items()}


def _backend_solvers(backends: Sequence[str]) -> dict[str, Solve]:
    """The qpsolvers ``backends``, each with its ``BACKEND_SETTINGS``."""

    def backend(name: str, settings: dict) -> Solve:
        return lambda qp: _qpsolvers_solve(name, qp, settings)

    return {name: backend(name, BACKEND_SETTINGS[name]) for name in backends}


def _time_solvers(solvers: dict[str, Solve], qps: list[CapturedQP]) -> dict[str, np.ndarray]:
    """Run every solver through ``qps`` (interleaved, quietly) and record each solution in
    ``qp.solutions``; returns the solve times [ns] per solver."""
    jobs = {name: _QPJob(name, solve, qps) for name, solve in solvers.items()}
    with warnings.catch_warnings(), _quiet_stdout():
        warnings.simplefilter("ignore")  # qpsolvers' notes on dense → sparse conversions
        interleave(list(jobs.values()))
    return {name: job.times for name, job in jobs.items()}


def _solver_entry(
    name: str,
    qps: list[CapturedQP],
    referenced: list[tuple[CapturedQP, np.ndarray]],
    times: np.ndarray | None,
    iterations: list[int] | None,
) -> dict[str, Any]:
    """One solver's results: errors against the references, failures, whether it is correct,
    and (when it was timed) its times, settings and interface, and ProxSuite's iterations."""
    errors = [
        float(np.abs(x - reference).max())
        for qp, reference in referenced
        if (x := qp.solutions[name]) is not None
    ]
    failed = sum(qp.solutions[name] is None for qp in qps)
    max_error = max(errors) if errors else float("nan")
    entry: dict[str, Any] = {
        "qp_max_abs_error": max_error,
        "qp_median_abs_error": float(np.median(errors)) if errors else float("nan"),
        "failed": int(failed),
        "correct": bool(failed == 0 and errors and max_error < QP_TOLERANCE),
    }
    if times is not None:
        entry.update({f"qp_solve_us_{k}": v for k, v in time_stats(times).items()})
        entry["settings"], entry["interface"] = _settings(name)
    if iterations:
        entry["iterations_median"] = float(np.median(iterations))
        entry["iterations_max"] = int(np.max(iterations))
    return entry


def _settings(name: str) -> tuple[dict, str]:
    """A solver's settings and the interface it is called through."""
    if name in ENGINE_NAMES.values():
        return {"eps_abs": ENGINE_EPS, "relative_to": "the level's torque scale"}, (
            "hqp.solvers.engine.LevelEngine"
        )
    if name.startswith("proxsuite"):
        return dict(PROXSUITE_SETTINGS), "proxsuite.proxqp.dense.QP"
    return BACKEND_SETTINGS[name], "qpsolvers"


def _active_bound_count(referenced: list[tuple[CapturedQP, np.ndarray]]) -> int:
    """How many QPs have their reference on a bound (within 1e-9 N m)."""
    return sum(
        1
        for qp, reference in referenced
        if (lb := qp.problem.box_lower) is not None
        and (ub := qp.problem.box_upper) is not None
        and (np.any(reference <= lb + 1e-9) or np.any(reference >= ub - 1e-9))
    )


def installed_backends() -> list[str]:
    import qpsolvers

    return [name for name in BACKEND_SETTINGS if name in qpsolvers.available_solvers]
