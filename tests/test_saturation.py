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
        held |= np.isclose(qdd, b.upper, rtol=0, atol=1e-9) | np.isclose(qdd, b.lower, atol=1e-9)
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
