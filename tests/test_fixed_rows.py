"""Rows a level cannot move (hqp.runtime.fixed_rows): a joint_limit_avoidance row that the levels
above fix is dropped before the solvers see it; rows they leave free are kept."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from conftest import CONFIGS

import hqp
from hqp.core.linalg import AugmentedJacobians
from hqp.runtime.fixed_rows import row_independence


def _M_chol(q):
    robot = hqp.build_robot(hqp.load_scenario(CONFIGS / "paper.yaml").robot)
    M = pin.crba(robot.pin_model, robot.pin_model.createData(), q)
    M = np.triu(M) + np.triu(M, 1).T
    return np.linalg.cholesky(M)


def test_a_row_in_the_span_of_the_rows_above_has_no_independence():
    rng = np.random.default_rng(2)
    L = _M_chol(rng.uniform(-1.0, 1.0, 7))
    above = rng.normal(size=(3, 7))
    J = np.vstack(
        [above[0] + 2.0 * above[2], rng.normal(size=7), above[1] + 1e-4 * rng.normal(size=7)]
    )
    rows = AugmentedJacobians([above, J], L)
    independence = row_independence(J, rows, 1, L)
    assert independence[0] < 1e-12 and independence[1] > 0.3 and 1e-6 < independence[2] < 1e-3


def _lateral_at_the_paper_base(tolerance: float | None = None) -> hqp.Scenario:
    data = hqp.load_scenario(CONFIGS / "lateral.yaml").model_dump()
    data["robot"]["base"]["position"] = [0.0, 0.0, -0.34]
    data["robot"]["initial_tool"] = None
    data["robot"]["q0_deg"] = [15.2, 31.9, 50.5, 115.9, -127.3, 49.0, 0.0]
    data["controller"]["solver"] = "projector"
    if tolerance is not None:
        data["controller"]["stack"][2]["min_independence"] = tolerance
    return hqp.parse_scenario(data, "lateral at the paper's base")


def test_the_avoidance_row_of_a_joint_the_tool_pose_fixes_is_dropped():
    """lateral.yaml's stack at the paper's base and q0, halfway into the insertion (1 s): the
    RCM and tool-tip rows above all but fix A4 (the shoulder-wrist distance; its row 0.8 %
    independent), which is inside its avoidance zone: its row is dropped, so the level adds no
    torque, in both backends; without the drop the row is kept and pushes through that sliver."""
    from hqp.sim.run import simulate

    log = simulate(_lateral_at_the_paper_base(0.05), duration=1.0).log  # (A4 kept to 0.8 %)
    q, v = log["q"][-1], log["qdot"][-1]
    seen = {}
    for tolerance in (0.05, 0.0):
        scenario = _lateral_at_the_paper_base(tolerance)
        for backend in ("python", "compiled"):
            controller = hqp.build_controller(scenario, backend=backend)
            out = controller.compute(1.0, q, v, np.zeros(7), np.zeros(7))
            seen[tolerance, backend] = (out.terms[2].J.copy(), out.solution.deltas[2].copy())
    J, delta = seen[0.05, "python"]
    assert not J.any() and np.abs(delta).max() < 1e-9  # (A4 is the only joint in its zone)
    J0, delta0 = seen[0.0, "python"]
    assert J0[3, 3] == 1.0 and np.abs(delta0).max() > 1e-3
    for tolerance in (0.05, 0.0):
        np.testing.assert_array_equal(seen[tolerance, "compiled"][0], seen[tolerance, "python"][0])
        np.testing.assert_allclose(seen[tolerance, "compiled"][1], seen[tolerance, "python"][1],
                                   atol=1e-9)  # fmt: skip


def test_hqp_check_names_the_joint_the_tool_pose_fixes_inside_its_zone():
    from hqp.config.feasibility import fixed_joint_warnings

    scenario = _lateral_at_the_paper_base()
    warnings = fixed_joint_warnings(scenario, hqp.build_robot(scenario.robot))
    assert len(warnings) == 1 and warnings[0].startswith("A4 starts 4.1 deg from its limit")
    assert warnings[0].endswith("(joint_limits.projector: saturation holds it at its margin)")
    data = scenario.model_dump()
    data["controller"]["joint_limits"]["projector"] = "saturation"  # (then the task is not run)
    saturated = hqp.parse_scenario(data, "saturated")
    assert fixed_joint_warnings(saturated, hqp.build_robot(saturated.robot)) == []
    shipped = hqp.load_scenario(CONFIGS / "lateral.yaml")  # (A4 17 deg from its limit there)
    assert fixed_joint_warnings(shipped, hqp.build_robot(shipped.robot)) == []
