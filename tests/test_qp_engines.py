"""The cascade's two QP engines (``controller.qp.engine``): ProxSuite, the default, runs without
the dual active-set method; the two agree with each other level by level, and every shipped
scenario gives the same summary with either (tests/test_cascade.py holds each to daqp)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from test_cascade import STACKS, binding_limits, random_problem

import hqp
import hqp.solvers.active_set as active_set_module
from hqp.apps.cli_commands import with_overrides
from hqp.core.errors import SolverError
from hqp.sim.run import simulate
from hqp.solvers.cascade import QP_ENGINES, CascadeQPSolver
from hqp.solvers.projector import ProjectorSolver

CONFIGS = sorted((Path(__file__).resolve().parents[1] / "configs").glob("*.yaml"))


def test_the_default_engine_is_proxsuite_everywhere(paper_scenario):
    assert QP_ENGINES[0] == "proxsuite" and paper_scenario.controller.qp.engine == "proxsuite"
    assert CascadeQPSolver([3]).qp_engine == "proxsuite"
    scenario = with_overrides(paper_scenario, None, None)
    controller = hqp.build_controller(scenario, "cascade_qp", backend="python")
    assert controller.solver.qp_engine == "proxsuite" and not controller.solver.active_set
    other = with_overrides(paper_scenario, None, "active_set")
    assert hqp.build_controller(other, "cascade_qp", backend="python").solver.active_set
    with pytest.raises(SolverError, match="unknown QP engine 'qpoases'"):
        CascadeQPSolver([3], qp_engine="qpoases")


def _binding_solves(engine: str, rng_seed: int, count: int):
    rng = np.random.default_rng(rng_seed)
    for p in range(count):
        dims = STACKS[p % len(STACKS)]
        terms, dyn = random_problem(rng, dims, force=30.0)
        ref = ProjectorSolver(dims).solve(terms, dyn)
        limits = binding_limits(rng, ref.tau + dyn.h)
        yield CascadeQPSolver(dims, qp_engine=engine).solve(terms, dyn, limits=limits)


def test_proxsuite_solves_every_level_without_the_active_set_method(monkeypatch):
    """With the default engine the hand-written method is never called (it would raise here),
    on random states where limits bind, the rows' least violation (ProxSuite's) included."""

    def refuse(*args, **kwargs):
        raise AssertionError("the active-set method was called")

    monkeypatch.setattr(active_set_module, "dual_active_set", refuse)
    solved = [sol.solved for sol in _binding_solves("proxsuite", 310, 100)]
    assert sum(solved) >= 95, sum(solved)


def test_the_two_engines_agree_level_by_level():
    """On the same binding random levels, each level's δ of either engine within 1e-9 of the
    torque scale of the other's, wherever both solved it."""
    pairs = zip(_binding_solves("proxsuite", 311, 200), _binding_solves("active_set", 311, 200),
                strict=True)  # fmt: skip
    compared = worst = 0.0
    for a, b in pairs:
        for da, db in zip(a.deltas, b.deltas, strict=True):
            if da is None or db is None:
                continue
            scale = max(1.0, float(np.abs(db).max()))
            worst = max(worst, float(np.abs(da - db).max()) / scale)
            compared += 1
    assert compared >= 500 and worst <= 1e-9, (compared, worst)


@pytest.mark.slow
@pytest.mark.parametrize("config", CONFIGS, ids=[c.stem for c in CONFIGS])
def test_every_shipped_scenario_gives_the_same_summary_with_either_engine(config):
    """The cascade in closed loop (compiled), once per engine: every number of the summary
    within 1e-6 relative (the wall time and the engine's own name apart)."""
    scenario = hqp.load_scenario(config)
    runs = {e: simulate(with_overrides(scenario, None, e), solver="cascade_qp").summary
            for e in QP_ENGINES}  # fmt: skip
    a, b = runs["proxsuite"], runs["active_set"]
    assert a["qp_engine"] == "proxsuite" and b["qp_engine"] == "active_set"
    skip = {"wall_time_s", "real_time_factor", "qp_engine"}
    for key in sorted(set(a) - skip):
        _close(key, a[key], b[key])


def _close(key: str, x, y) -> None:
    if isinstance(x, dict):
        for k in x:
            _close(f"{key}.{k}", x[k], y[k])
    elif isinstance(x, list):
        assert len(x) == len(y), key
        for i, (u, v) in enumerate(zip(x, y, strict=True)):
            _close(f"{key}[{i}]", u, v)
    elif isinstance(x, float) and isinstance(y, float):
        assert math.isclose(x, y, rel_tol=1e-6, abs_tol=1e-12), (key, x, y)
    else:
        assert x == y, (key, x, y)
