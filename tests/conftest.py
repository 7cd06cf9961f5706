"""Shared fixtures: the paper's scenario and robot, seeded random states."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

import hqp
from hqp.core.contract import AccelerationBounds, Dynamics, TorqueLimits

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


def documentation() -> str:
    """The README and every page of the documentation site (docs/), one text."""
    pages = sorted((ROOT / "docs").rglob("*.md"))
    return "\n".join(p.read_text() for p in [ROOT / "README.md", *pages])


def compiled_core():
    """hqp._core, or a skip where it is not built; with CI=true a failure (the install builds
    it there, so its absence would leave the compiled tick untested)."""
    from hqp.runtime.compiled import load_core

    core = load_core()
    if core is None:
        if os.environ.get("CI") == "true":
            pytest.fail("hqp._core is not built (CI=true): the compiled tick is untested")
        pytest.skip("hqp._core is not built (pip install -e . builds it)")
    return core


def without_events(config: Path, folder: Path) -> Path:
    """A copy of the scenario file ``config`` in ``folder`` without its collisions: what a test
    of the command line runs for less than a collision's start (the CLI refuses a --duration
    that ends before one starts, as a file's simulation.duration)."""
    data = yaml.safe_load(config.read_text())
    data["events"] = []
    path = folder / f"{config.stem}_no_events.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def reported_torque(controller: hqp.Controller) -> np.ndarray | None:
    """The ``tau_applied`` that ``hqp.sim.run``'s loop passes ``controller`` without a link, for a
    tick called by hand: the torque the drives held over the last period, which is its previous
    command (zeros before its first tick, or after a reset), where its momentum observer
    integrates the torque the drives report (``observer_torque: reported``); else None. With it
    such an observer computes what the commanded one does (tests/test_observer_torque.py)."""
    external = controller.external
    if external is None or not external.needs_reported_torque:
        return None
    last = controller.last
    return np.zeros(controller.state.n) if last is None else last.tau_c.copy()


def interrupt_plant_at(monkeypatch, step_number: int) -> None:
    """Make the plant's ``step_number``-th period (``advance``) raise KeyboardInterrupt (as
    Ctrl-C would)."""
    from hqp.sim.mujoco_plant import MujocoPlant

    original, calls = MujocoPlant.advance, {"n": 0}

    def advance(self):
        calls["n"] += 1
        if calls["n"] == step_number:
            raise KeyboardInterrupt
        original(self)

    monkeypatch.setattr(MujocoPlant, "advance", advance)


@pytest.fixture(scope="session")
def paper_scenario() -> hqp.Scenario:
    return hqp.load_scenario(CONFIGS / "paper.yaml")


@pytest.fixture(scope="session")
def paper_robot(paper_scenario):
    return hqp.build_robot(paper_scenario.robot)


#: every robot of robots/, with the shipped scenario that places it
ROBOT_SCENARIOS = {"iiwa7": "paper.yaml", "panda": "panda_rcm.yaml"}


@pytest.fixture(scope="session", params=list(ROBOT_SCENARIOS))
def arm_scenario(request) -> hqp.Scenario:
    """Each robot's shipped scenario (the tests that hold for every robot take this or ``arm``)."""
    return hqp.load_scenario(CONFIGS / ROBOT_SCENARIOS[request.param])


@pytest.fixture(scope="session")
def arm(arm_scenario):
    """Each robot, placed as its shipped scenario places it."""
    return hqp.build_robot(arm_scenario.robot)


def random_configuration(robot, rng: np.random.Generator, margin: float = 0.05) -> np.ndarray:
    """Uniform within the joint limits, ``margin`` rad inside them."""
    return rng.uniform(robot.q_lower + margin, robot.q_upper - margin)


def random_arm_problem(rng, robot, limits, wide=True):
    """Random q near the limits, q̇, dynamics of the paper's robot, three random levels."""
    q = rng.uniform(robot.q_lower + 0.05, robot.q_upper - 0.05)
    near = rng.random(q.size) < 0.5
    q[near] = np.where(rng.random(near.sum()) < 0.5, limits.q_lower[near], limits.q_upper[near])
    q += rng.normal(0.0, 0.02, q.size)
    qdot = rng.uniform(-0.9, 0.9, q.size) * limits.velocity
    model = robot.pin_model
    M = pin.crba(model, model.createData(), np.clip(q, robot.q_lower, robot.q_upper))
    M = np.triu(M) + np.triu(M, 1).T
    L = np.linalg.cholesky(M)
    M_inv = np.linalg.inv(M)
    M_inv = 0.5 * (M_inv + M_inv.T)
    lower, upper = limits.acceleration_bounds(q, qdot)
    drift = M_inv @ rng.normal(0.0, 1.0, q.size)
    bounds = AccelerationBounds(lower, upper, drift)
    dyn = Dynamics(M, L, M_inv, rng.normal(0.0, 5.0, q.size), bounds)
    terms = [
        StubTerm(rng.normal(size=(m, q.size)), rng.normal(0.0, 30.0, m)) for m in (3, 2, q.size)
    ]
    mag = np.full(q.size, 1e4 if wide else 30.0)
    return q, qdot, terms, dyn, TorqueLimits(-mag, mag)


class StubTerm:
    """A term of the solvers' contract: J and F only."""

    def __init__(self, J, F):
        self.J, self.F, self.acceleration, self.bound = J, F, None, None
