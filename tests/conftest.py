"""Shared fixtures: the paper's scenario and robot, seeded random states."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import hqp

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


@pytest.fixture(scope="session")
def paper_scenario() -> hqp.Scenario:
    return hqp.load_scenario(CONFIGS / "paper.yaml")


@pytest.fixture(scope="session")
def paper_robot(paper_scenario):
    return hqp.build_robot(paper_scenario.robot)


def random_configuration(robot, rng: np.random.Generator, margin: float = 0.05) -> np.ndarray:
    """Uniform within the joint limits, ``margin`` rad inside them."""
    return rng.uniform(robot.q_lower + margin, robot.q_upper - margin)
