"""A posture held at a joint's position margin (the cascade with joint limits, and the projector
saturating them; A5 pushed into its lower margin by the posture's spring, the tool at rest at
the trocar): each level's status
changes at most once over 2 s, the torque settles to a steady one (tick to tick within 1e-6 N m
over the second second), and the compiled and Python closed loops agree within 1e-8 rad."""

from __future__ import annotations

import itertools

import numpy as np
import pinocchio as pin
import pytest
from conftest import CONFIGS

import hqp
from hqp.core.contract import LevelStatus
from hqp.runtime import controller as controller_module
from hqp.sim.run import simulate

JOINT, PUSH_DEG = 4, 1.0  # A5, pulled 1 deg beyond its lower margin by the posture


def _margin_hold(backend: str, solver: str = "cascade_qp") -> hqp.Scenario:
    data = hqp.load_scenario(CONFIGS / "paper_improved.yaml").model_dump()
    data["controller"].update(
        solver=solver, backend=backend,
        joint_limits={"position_margin_deg": 2.0, "velocity_margin": 0.1,
                      "deceleration_deg_s2": 500.0, "projector": "saturation"},
    )  # fmt: skip
    data["events"] = []
    robot = hqp.build_robot(hqp.parse_scenario(data, "margin hold").robot)
    q0 = list(data["robot"]["q0_deg"])
    q0[JOINT] = float(np.rad2deg(robot.q_lower[JOINT]) + 2.0)  # at the margin
    data["robot"]["q0_deg"] = q0
    model = robot.pin_model
    d = model.createData()
    pin.framesForwardKinematics(model, d, np.deg2rad(q0))
    tip = [float(x) for x in d.oMf[model.getFrameId("tool_tip")].translation]
    data["scene"]["trocar"] = tip
    stack = data["controller"]["stack"]
    stack[1]["reference"] = {"type": "constant", "point": tip}
    q_d = list(q0)
    q_d[JOINT] -= PUSH_DEG
    stack[2]["reference"] = {"type": "fixed", "q_deg": q_d}
    data["simulation"]["duration"] = 2.0
    return hqp.parse_scenario(data, "margin hold")


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["cascade_qp", "projector"])
def test_a_posture_held_at_a_margin_is_steady_in_both_backends(monkeypatch, solver):
    seen = {}
    original = controller_module.Controller.compute
    for backend in ("compiled", "python"):
        ticks: list = []

        def compute(self, *args, ticks=ticks, **kwargs):
            out = original(self, *args, **kwargs)
            ticks.append((out.solution.statuses, out.tau_c.copy()))
            return out

        monkeypatch.setattr(controller_module.Controller, "compute", compute)
        run = simulate(_margin_hold(backend, solver))
        monkeypatch.setattr(controller_module.Controller, "compute", original)
        statuses = [s for s, _ in ticks]
        changes = [sum(a[i] != b[i] for a, b in itertools.pairwise(statuses))
                   for i in range(len(statuses[0]))]  # fmt: skip
        assert max(changes) <= 1, changes
        assert LevelStatus.SATURATED in statuses[-1]  # the margin holds the posture back
        tau = np.array([t for _, t in ticks])
        assert np.abs(np.diff(tau[len(tau) // 2 :], axis=0)).max() < 1e-6
        assert run.summary["joint_limit_excess_max_deg"] == 0.0
        seen[backend] = run.log["q"]
    assert np.abs(seen["compiled"] - seen["python"]).max() < 1e-8
