"""The projector's saturation of the joint limits (``controller.joint_limits.projector:
saturation``, hqp.solvers.projector.saturate): each joint whose q̈ would leave its box is held at
it as a level above all, and the hierarchy is solved again in its null space."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import CONFIGS, random_arm_problem

import hqp
from hqp.core.contract import AccelerationBounds, Dynamics, LevelStatus
from hqp.solvers.cascade import CascadeQPSolver
from hqp.solvers.projector import ProjectorSolver

DIMS = [3, 2, 7]


@pytest.fixture(scope="module")
def lateral():
    scenario = hqp.load_scenario(CONFIGS / "lateral.yaml")
    robot = hqp.build_robot(scenario.robot)
    return robot, hqp.config.build.joint_limits(scenario, robot)


def _acceleration(dyn: Dynamics, tau: np.ndarray) -> np.ndarray:
    assert dyn.acceleration_bounds is not None
    return dyn.M_inv @ tau + dyn.acceleration_bounds.drift


def _problems(lateral, count: int, seed: int):
    robot, limits = lateral
    rng = np.random.default_rng(seed)
    for _ in range(count):
        _, _, terms, dyn, box = random_arm_problem(rng, robot, limits)
        yield terms, dyn, box


def test_where_no_joint_leaves_its_box_nothing_changes(lateral):
    for terms, dyn, box in _problems(lateral, 30, seed=20):
        assert dyn.acceleration_bounds is not None
        drift = dyn.acceleration_bounds.drift
        wide = AccelerationBounds(np.full(7, -1e9), np.full(7, 1e9), drift)
        dyn = Dynamics(dyn.M, dyn.M_chol, dyn.M_inv, dyn.h, wide)
        plain = ProjectorSolver(DIMS).solve(terms, dyn, limits=box)
        kept = ProjectorSolver(DIMS, saturation=True).solve(terms, dyn, limits=box)
        np.testing.assert_array_equal(kept.tau, plain.tau)
        assert kept.statuses == (LevelStatus.SOLVED,) * 3 and not kept.message


def test_every_joint_ends_in_its_box_and_a_saturated_one_at_its_bound(lateral):
    """The joints the plain projector takes beyond their box end exactly at its bound."""
    saturated = 0
    for terms, dyn, box in _problems(lateral, 150, seed=21):
        b = dyn.acceleration_bounds
        assert b is not None
        plain = _acceleration(dyn, ProjectorSolver(DIMS).solve(terms, dyn).tau)
        kept = ProjectorSolver(DIMS, saturation=True).solve(terms, dyn, limits=box)
        qdd = _acceleration(dyn, kept.tau)
        scale = max(1.0, np.abs(b.lower).max(), np.abs(b.upper).max())
        assert np.all(qdd >= b.lower - 1e-9 * scale) and np.all(qdd <= b.upper + 1e-9 * scale)
        above, below = plain > b.upper, plain < b.lower
        np.testing.assert_allclose(qdd[above], b.upper[above], rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(qdd[below], b.lower[below], rtol=0, atol=1e-9 * scale)
        if (above | below).any():
            saturated += 1
            assert LevelStatus.SATURATED in kept.statuses
            assert kept.message.startswith("level ")
    assert saturated >= 100, saturated


def test_the_levels_below_move_neither_the_levels_above_nor_a_saturated_joint(lateral):
    """Strict priority with the saturated joints as the top level: level i ≥ 2's torque gives
    no acceleration to the tasks above it, nor to a joint held at its bound."""
    for terms, dyn, box in _problems(lateral, 60, seed=22):
        b = dyn.acceleration_bounds
        assert b is not None
        plain = _acceleration(dyn, ProjectorSolver(DIMS).solve(terms, dyn).tau)
        held = (plain > b.upper) | (plain < b.lower)
        kept = ProjectorSolver(DIMS, saturation=True).solve(terms, dyn, limits=box)
        qdd = _acceleration(dyn, kept.tau)
        held |= np.isclose(qdd, b.upper, rtol=0, atol=1e-9)
        held |= np.isclose(qdd, b.lower, rtol=0, atol=1e-9)
        for i in (1, 2):
            a = dyn.M_inv @ kept.deltas[i]
            rows = np.vstack([t.J for t in terms[:i]])
            scale = max(1.0, float(np.linalg.norm(a)))
            assert np.linalg.norm(rows @ a) <= 1e-8 * scale
            assert np.abs(a[held]).max(initial=0.0) <= 1e-8 * scale


def test_one_level_with_one_joint_saturated_is_the_cascade_s_solution(lateral):
    """One level, one joint held: the saturation is the cascade's level QP (the torque nearest
    the level's own in the M⁻¹ metric, the joint's row active), an independent oracle."""
    compared = 0
    for terms, dyn, box in _problems(lateral, 200, seed=23):
        b = dyn.acceleration_bounds
        assert b is not None
        one = terms[:1]
        kept = ProjectorSolver([3], saturation=True).solve(one, dyn, limits=box)
        qdd = _acceleration(dyn, kept.tau)
        scale = max(1.0, np.abs(b.lower).max(), np.abs(b.upper).max())
        at_bound = np.isclose(qdd, b.upper, atol=1e-9 * scale) | np.isclose(
            qdd, b.lower, atol=1e-9 * scale
        )
        if at_bound.sum() != 1 or kept.statuses == (LevelStatus.SOLVED,):
            continue
        cascade = CascadeQPSolver([3]).solve(one, dyn, limits=box)
        assert cascade.solved, cascade.message
        np.testing.assert_allclose(kept.tau, cascade.tau, rtol=1e-7, atol=1e-7)
        compared += 1
    assert compared >= 20, compared


def _lateral(projector: str) -> hqp.Scenario:
    data = hqp.load_scenario(CONFIGS / "lateral.yaml").model_dump()
    data["controller"]["joint_limits"]["projector"] = projector
    return hqp.parse_scenario(data, f"lateral.yaml, projector: {projector}")


def test_the_saturating_projector_runs_the_stack_without_the_avoidance_task():
    """As the cascade does: the task only stands in for the limits the solver now keeps."""
    names = {}
    for projector in ("task", "saturation"):
        controller = hqp.build_controller(_lateral(projector), solver="projector")
        names[projector] = [task.name for task in controller.tasks]
        assert controller.solver.keeps_joint_limits == (projector == "saturation")
    cascade = hqp.build_controller(_lateral("task"), solver="cascade_qp")
    assert "joint_limits" in names["task"]
    assert names["saturation"] == [task.name for task in cascade.tasks]
    assert "joint_limits" not in names["saturation"]


def test_a_placement_the_avoidance_task_lost_is_kept_in_range():
    """Sweep run 11 of lateral_redundancy.yaml (``hqp sweep --elbow``, seed 0): a collision on
    link 6 while the circle needs A4 at its limit. With the avoidance task below the tip (its A4
    row dropped: the tool's pose fixes A4) A4 went 0.8° beyond its range; saturated, A4 stays
    at its margin and the tip gives way, as with the cascade."""
    from hqp.apps.sweep.perturbations import Perturbations
    from hqp.apps.sweep.variants import make_variants
    from hqp.sim.run import simulate

    scenario = hqp.load_scenario(CONFIGS / "lateral_redundancy.yaml")
    variant = make_variants(scenario, 12, 0, Perturbations(elbow=True))[11].scenario
    summaries = {}
    for solver in ("projector", "cascade_qp"):
        result = simulate(variant, solver=solver)
        assert result.stable, result.stop_reason
        summaries[solver] = s = result.summary
        assert s["joint_limit_excess_max_deg"] == 0.0 and s["joint_velocity_ratio_max"] < 1.0
        assert s["rcm_distance_max_m"] <= 0.5e-3
        assert s["joint_limit_margin_min_deg"] == pytest.approx(2.0, abs=0.05)  # A4 held there
    tips = [s["tooltip_error_max_m"] for s in summaries.values()]
    assert min(tips) > 5e-3 and max(tips) - min(tips) < 1e-3  # the circle given up alike
    data = variant.model_dump()
    data["controller"]["joint_limits"]["projector"] = "task"
    data["controller"]["stack"].insert(2, AVOIDANCE)
    avoidance = simulate(hqp.parse_scenario(data, "run 11, avoidance"), solver="projector")
    assert avoidance.summary["joint_limit_excess_max_deg"] > 0.5


#: lateral.yaml's avoidance task, below the tip
AVOIDANCE = {
    "name": "joint_limits", "type": "joint_limit_avoidance", "margin_deg": 2.0, "zone_deg": 5.0,
    "stiffness": 200.0, "damping_ratio": 20.0,
}  # fmt: skip
