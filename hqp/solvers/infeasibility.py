"""Cascade levels whose rows may be infeasible (``hqp.solvers.cascade``): level 1's joint rows
against the torque box, an inequality level's rows taken as hard rows.

Such a level gets its warm attempt (where its last answer converged) or the engine's first
solver (the active-set method, which proves infeasibility itself), and FIRST_CHUNKS of the cold
solve where its rows held at its last solve (none where they did not: rows that were infeasible
usually still are, at a jump as in closed loop); if that does not decide it, the rows' least
violation over the box does (``LevelEngine.rows_infeasible``): infeasible rows are widened
(level 1: the box holds, the joint rows widen to the box point nearest 0) or get their slack
(an inequality level) at once; feasible ones get the rest of the cold solve. ProxSuite does not
converge on an infeasible QP: it spends its budget first (1,000-2,200 Newton steps at random
states of lateral.yaml, a first chunk of 10 outer iterations 160 of them), where the least
violation takes 15-20 (bench/README.md).
"""

from __future__ import annotations

import numpy as np

from hqp.core.contract import LevelStatus
from hqp.solvers.engine import LevelEngine, LevelResult
from hqp.solvers.levels import LevelProblem
from hqp.solvers.notes import not_converged_note, widened_note

#: Chunks of the cold solve a level whose rows may be infeasible gets before its least violation
#: decides, where its rows held at its last solve (module docstring)
FIRST_CHUNKS = 1
#: ... and where they did not: none, only the warm attempt or the first solver
FIRST_CHUNKS_AFTER_INFEASIBLE = 0


def solve_maybe_infeasible(
    engine: LevelEngine, i: int, problem: LevelProblem, eps: float
) -> LevelResult:
    """Level i's QP where its rows C may be infeasible: the warm attempt or the first solver
    and FIRST_CHUNKS of the cold solve (FIRST_CHUNKS_AFTER_INFEASIBLE where its rows did not
    hold at its last solve), then, if that failed, the rest of it only where the rows' least
    violation says they can hold (the failed result, with the Newton steps of all attempts,
    otherwise)."""
    budget = FIRST_CHUNKS if engine.rows_held(i) else FIRST_CHUNKS_AFTER_INFEASIBLE
    first = engine.solve(i, problem, eps, budget=budget, feasible=False)
    if first.infeasible or first.delta is not None:
        engine.note_rows(i, first.delta is not None)
        return first  # (solved, or proved infeasible by the first solver: the active-set method)
    if engine.chunks <= budget:
        return first  # (nothing left to resume)
    infeasible, steps = engine.rows_infeasible(i, problem, eps)
    engine.note_rows(i, not infeasible)
    first.iterations += steps
    if infeasible:
        first.note = not_converged_note(i, first.proxsuite_status, first.iterations)
        return first
    rest = engine.solve(i, problem, eps, resume=True)
    rest.iterations += first.iterations
    if rest.delta is None:
        rest.note = not_converged_note(i, rest.proxsuite_status, rest.iterations)
    return rest


def widened(
    engine: LevelEngine, problem: LevelProblem, failed: LevelResult, eps: float
) -> LevelResult:
    """Level 1 after a failed solve with rows (``failed``): the torque box and the joint rows
    may be incompatible; the box holds, the rows widen to the box point nearest 0, solved to
    ProxSuite's tolerance ``eps``."""
    near = np.zeros_like(problem.g)
    if problem.lb is not None and problem.ub is not None:
        near = np.clip(near, problem.lb, problem.ub)
    retry = engine.solve(0, problem.widened_to(near), eps)
    # (the next tick's warm start would start from the widened rows' answer, another QP's: on
    # rows still infeasible it fails after its whole budget, 125 Newton steps a tick at random
    # states of lateral.yaml, before the least violation decides again)
    engine.forget(0)
    if retry.delta is None or problem.C is None or problem.l is None or problem.u is None:
        return failed
    a = problem.C @ near
    excess = max(float(np.max(problem.l - a)), float(np.max(a - problem.u)), 0.0)
    retry.iterations += failed.iterations
    retry.status = LevelStatus.SATURATED
    retry.note = widened_note(excess)
    return retry
