"""One interface for a level's QP (``hqp.core.contract.LevelSolver``): ProxSuite, the dual
active-set method, a qpsolvers backend and the cascade's engine answer the same ``LevelQP``
through the same call, and agree on it; the cascade takes any of them as its first solver."""

from __future__ import annotations

import numpy as np
import pytest
from test_cascade import STACKS, binding_limits, random_problem

from hqp.core.contract import AccelerationBounds, Dynamics, LevelSolver
from hqp.solvers.active_set import ActiveSetLevels
from hqp.solvers.cascade import CascadeQPSolver
from hqp.solvers.engine import LevelEngine, first_solver
from hqp.solvers.projector import ProjectorSolver
from hqp.solvers.proxsuite_levels import ProxSuiteLevels
from hqp.solvers.qpsolvers_levels import QpsolversLevels


def _captured_levels(seed: int, count: int):
    """(level, LevelProblem) of the QPs the cascade solved at random states where limits bind,
    every other one with joint-acceleration rows (inequality rows C in each level's QP)."""
    rng = np.random.default_rng(seed)
    captured = []
    for p in range(count):
        dims = STACKS[p % len(STACKS)]
        terms, dyn = random_problem(rng, dims, force=30.0)
        limits = binding_limits(rng, ProjectorSolver(dims).solve(terms, dyn).tau + dyn.h)
        if p % 2:
            n = dyn.M.shape[0]
            a = rng.uniform(5.0, 60.0, n)  # [rad/s²]
            bounds = AccelerationBounds(-a, a, dyn.M_inv @ rng.normal(0.0, 2.0, n))
            dyn = Dynamics(dyn.M, dyn.M_chol, dyn.M_inv, dyn.h, bounds)
        cascade = CascadeQPSolver(dims, qp_engine="active_set")
        cascade.recorder = lambda i, problem, delta: captured.append((i, problem))
        cascade.solve(terms, dyn, limits=limits)
    return [(i, p) for i, p in captured if not p.free_is_feasible()]


SOLVERS = {
    "proxsuite": lambda: ProxSuiteLevels(),
    "active_set": lambda: ActiveSetLevels(),
    "daqp": lambda: QpsolversLevels("daqp"),
    "engine": lambda: LevelEngine(3, 100, first_solver("active_set")).solver,
}


@pytest.mark.parametrize("name", sorted(SOLVERS))
def test_every_level_solver_answers_the_same_qps_through_one_call(name):
    """Each solver, called as ``LevelSolver.solve``, on 150 binding level QPs: the δ of the
    active-set method (exact) within 1e-9 of the torque scale, wherever both solved."""
    solver: LevelSolver = SOLVERS[name]()
    reference = ActiveSetLevels()
    levels = _captured_levels(812, 150)
    assert len(levels) > 100 and sum(p.C is not None for _, p in levels) > 40
    compared = solved = infeasible = 0
    for i, problem in levels:
        qp, eps = problem.qp(), 1e-10 * problem.scale
        ref = reference.solve(i, qp, problem.rank, eps, feasible=i > 0)
        got = solver.solve(i, qp, problem.rank, eps, feasible=i > 0)
        if ref.infeasible:  # (level 1's joint rows against the box): nobody solves them
            infeasible += 1
            assert got.x is None, (name, i)
            continue
        solved += ref.x is not None
        if ref.x is None or got.x is None:
            continue
        compared += 1
        scale = max(1.0, problem.scale)
        assert np.abs(got.x - ref.x).max() <= 1e-9 * scale, (name, i)
    assert infeasible > 5 and compared >= 0.95 * solved, (infeasible, compared, solved)


def test_the_cascade_takes_a_qpsolvers_backend_as_its_first_solver():
    rng = np.random.default_rng(5)
    for p in range(40):
        dims = STACKS[p % len(STACKS)]
        terms, dyn = random_problem(rng, dims, force=30.0)
        limits = binding_limits(rng, ProjectorSolver(dims).solve(terms, dyn).tau + dyn.h)
        ours = CascadeQPSolver(dims).solve(terms, dyn, limits=limits)
        daqp = CascadeQPSolver(dims, level_solver=QpsolversLevels("daqp"))
        assert daqp.qp_engine == "daqp"
        theirs = daqp.solve(terms, dyn, limits=limits)
        assert ours.statuses == theirs.statuses
        scale = max(1.0, float(np.abs(ours.tau).max()))
        assert np.abs(ours.tau - theirs.tau).max() <= 1e-8 * scale


def test_an_absent_qpsolvers_backend_is_named_with_those_installed():
    with pytest.raises(ValueError, match=r"'nosuchsolver' is not installed; installed: .*daqp"):
        QpsolversLevels("nosuchsolver")
