"""QP shootout: the cascade's level QPs (``hqp.apps.bench.levelqp``) on each QP solver.

Every solver gets each captured QP through one interface, ``LevelSolver.solve``
(``hqp.core.contract``), on the same ``LevelQP`` the cascade built (``level_solvers``): the
cascade's own engines as it runs them (``ENGINE_NAMES``: ProxSuite warm-started and polished,
and the dual active-set method), ProxSuite's plain API with the bench's settings (one dense QP
per level, allocated once: ``update`` + warm start, and cold ``init``; no polish) and every
installed qpsolvers backend of ``BACKEND_SETTINGS``. A solver is *correct* when it solved every
QP with a max abs error below ``QP_TOLERANCE`` against the reference. The solvers run
interleaved (``interleave``), ``CHUNK`` QPs at a time.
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
from hqp.core.contract import LevelSolver
from hqp.solvers.engine import LevelEngine, first_solver
from hqp.solvers.proxsuite_levels import ProxSuiteLevels, ProxSuiteSettings
from hqp.solvers.qpsolvers_levels import QpsolversLevels

Solve: TypeAlias = Callable[[CapturedQP], np.ndarray | None]
"""A solver of one level QP: its solution, or None when it failed."""
_CASCADE = "cascade (in the loop)"  # the cascade's own δ_i, in the results as a solver
#: the cascade's engines in the shoot-out, by ``controller.qp.engine``
ENGINE_NAMES = {"proxsuite": "engine: proxsuite", "active_set": "engine: active_set"}
#: the cascade's tolerance of a level QP, relative to its torque scale (``controller.qp.eps_abs``)
ENGINE_EPS = 1e-10
#: inner (Newton) iterations per outer one of ProxSuite's plain API in the shoot-out
PROXSUITE_ITER_IN = 50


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
    levels = level_solvers(backends)
    iterations: dict[str, list[int]] = {
        name: [] for name, (solver, _) in levels.items() if not isinstance(solver, QpsolversLevels)
    }
    solvers = {
        name: _solve(solver, relative, iterations.get(name))
        for name, (solver, relative) in levels.items()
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


def level_solvers(backends: Sequence[str]) -> dict[str, tuple[LevelSolver, bool]]:
    """Every solver of the shoot-out as a ``LevelSolver`` (``hqp.core.contract``), by name, with
    whether its tolerance is relative to the level's torque scale: the cascade's engines as the
    cascade runs them (``LevelEngine.solver``), ProxSuite's plain API (no polish, one chunk of
    its whole budget) warm, warm keeping the scaling and cold, and the qpsolvers ``backends``,
    each with its ``BACKEND_SETTINGS``."""
    max_iter = int(PROXSUITE_SETTINGS["max_iter"])
    solvers: dict[str, tuple[LevelSolver, bool]] = {
        name: (LevelEngine(0, max_iter, first_solver(key)).solver, True)
        for key, name in ENGINE_NAMES.items()
    }

    def api(warm: bool, keep_scaling: bool) -> ProxSuiteLevels:
        settings = ProxSuiteSettings(
            max_iter=max_iter, chunk=None, warm=warm, keep_scaling=keep_scaling, certify=False,
            warm_max_iter=int(PROXSUITE_SETTINGS["warm_max_iter"]), max_iter_in=PROXSUITE_ITER_IN,
        )  # fmt: skip
        return ProxSuiteLevels(settings)

    solvers[PROXSUITE_WARM] = (api(True, False), False)
    solvers[PROXSUITE_WARM_KEEP] = (api(True, True), False)
    solvers[PROXSUITE_COLD] = (api(False, False), False)
    for name in backends:
        solvers[name] = (QpsolversLevels(name, BACKEND_SETTINGS[name]), False)
    return solvers


def _solve(solver: LevelSolver, relative: bool, iterations: list[int] | None) -> Solve:
    """``solver`` on a captured QP, at the cascade's tolerance (relative to the level's torque
    scale where ``relative``, else ProxSuite's absolute ``eps_abs``); appends the solver's
    iteration count to ``iterations`` (where not None)."""

    def solve(qp: CapturedQP) -> np.ndarray | None:
        assert qp.level_qp is not None and qp.source is not None  # (captured from the cascade)
        eps = ENGINE_EPS * qp.source.scale if relative else PROXSUITE_SETTINGS["eps_abs"]
        # (feasible: a captured level has a box and equalities only, and δ = 0 or the box's
        # point nearest it meets them, as the cascade knows)
        answer = solver.solve(qp.level, qp.level_qp, qp.rank, eps, feasible=True)
        if iterations is not None:
            iterations.append(answer.iterations)
        return answer.x

    return solve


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
            "hqp.solvers.engine.EngineSolver"
        )
    if name.startswith("proxsuite"):
        settings = {**PROXSUITE_SETTINGS, "max_iter_in": PROXSUITE_ITER_IN}
        return settings, "hqp.solvers.proxsuite_levels.ProxSuiteLevels (proxqp.dense.QP)"
    return BACKEND_SETTINGS[name], "hqp.solvers.qpsolvers_levels.QpsolversLevels (qpsolvers)"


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
