"""QP shootout: the cascade's level QPs (``hqp.bench.levelqp``) on each QP solver.

Each captured QP is solved by ProxSuite through its own API (one dense QP per level, allocated
once: ``update`` + warm start, and cold ``init``) and by every installed qpsolvers backend of
``BACKEND_SETTINGS``. A backend is *correct* when it solved every QP with a max abs error below
``QP_TOLERANCE`` against the reference. The solvers run interleaved (``interleave``), ``CHUNK``
QPs at a time.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
import warnings
from collections.abc import Callable, Sequence

import numpy as np

from .levelqp import LevelQP, _reference
from .settings import (
    BACKEND_SETTINGS,
    PROXSUITE_COLD,
    PROXSUITE_SETTINGS,
    PROXSUITE_WARM,
    PROXSUITE_WARM_KEEP,
    QP_TOLERANCE,
)
from .ticks import _stats, interleave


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


def _installed_backends() -> list[str]:
    import qpsolvers

    return [name for name in BACKEND_SETTINGS if name in qpsolvers.available_solvers]
