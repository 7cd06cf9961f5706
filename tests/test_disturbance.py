"""The external-torque estimate (momentum observer) and its compensation of the top levels."""

from __future__ import annotations

import numpy as np

import hqp
from hqp.core.linalg import AugmentedJacobians
from hqp.model.state import RobotState
from hqp.runtime.disturbance import ExternalTorqueCompensation
from hqp.sim.mujoco_plant import MujocoPlant


def test_momentum_observer_recovers_a_constant_external_torque(paper_scenario):
    """The plant is pushed by a known joint torque; the observer, which sees only q̇, the
    model and the commanded torque, converges to it at the rate K_O."""
    robot = hqp.build_robot(paper_scenario.robot)
    plant = MujocoPlant(paper_scenario, robot)
    q0, v0 = hqp.initial_state(paper_scenario)
    plant.reset(q0, v0)
    state = RobotState(robot.pin_model, tool_length=robot.tool_length)
    period, substeps = 0.001, paper_scenario.simulation.substeps
    observer = ExternalTorqueCompensation(2, 200.0, period)
    tau_ext = np.array([0.0, 3.0, -2.0, 1.5, 0.0, 0.2, 0.0])
    plant.data.qfrc_applied[plant.dof_adr] = tau_ext
    damping = 0.5  # the plant's joint friction (paper.yaml), known to this model
    tau_c = None
    for _ in range(100):  # 0.1 s = 20 time constants
        st = state.update(plant.q, plant.qdot)
        h = st.h + damping * st.v
        estimate = observer.observe_momentum(st.M, st.v, h, tau_c)
        tau_c = h + 5.0 * (q0 - st.q) - 2.0 * st.v  # gravity compensation and a loose PD
        plant.step(tau_c, substeps, 0.0)
    np.testing.assert_allclose(estimate, tau_ext, atol=0.02)


def test_compensation_keeps_the_estimate_out_of_the_top_levels(paper_scenario):
    controller = hqp.build_controller(paper_scenario, backend="python")
    q0, v0 = hqp.initial_state(paper_scenario)
    out = controller.compute(2.5, q0 + 0.05, v0)
    st = controller.state
    comp = ExternalTorqueCompensation(2, 200.0, 0.001, estimator="sensor")
    tau_ext = np.random.default_rng(0).normal(scale=5.0, size=7)
    for _ in range(200):
        comp.observe(tau_ext)
    np.testing.assert_allclose(comp.estimate, tau_ext, rtol=1e-12)  # 200 steps of 1 - e^-0.2
    rows = AugmentedJacobians([term.J for term in out.terms], st.M_chol)
    tau_comp = comp.torque(rows, st.M_inv)
    J_A = np.vstack([out.terms[0].J, out.terms[1].J])
    assert np.linalg.norm(J_A @ st.M_inv @ (tau_ext + tau_comp)) < 1e-9 * np.linalg.norm(tau_ext)
    # the posture still feels the rest: the compensation is not the whole torque
    assert np.linalg.norm(tau_ext + tau_comp) > 0.1 * np.linalg.norm(tau_ext)


def test_known_joint_friction_is_compensated(paper_scenario):
    data = paper_scenario.model_dump()
    data["controller"]["compensation"]["joint_damping"] = [0.5, 0.5, 0.4, 0.4, 0.3, 0.2, 0.2]
    scenario = hqp.parse_scenario(data, "friction")
    q0, _ = hqp.initial_state(scenario)
    qdot = np.linspace(-0.3, 0.3, 7)
    plain = hqp.build_controller(paper_scenario).compute(1.0, q0, qdot)
    known = hqp.build_controller(scenario).compute(1.0, q0, qdot)
    b = np.array([0.5, 0.5, 0.4, 0.4, 0.3, 0.2, 0.2])
    np.testing.assert_allclose(known.h - plain.h, b * qdot, atol=1e-12)
