"""The MuJoCo plant: contact torque, the collision's stiffness mapping, zero-order hold."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import hqp
from hqp.sim.mujoco_plant import MujocoPlant


@pytest.fixture(scope="module")
def pressed_plant(paper_scenario):
    """The paper's robot, held by its controller, with the obstacle pressing on link 3."""
    robot = hqp.build_robot(paper_scenario.robot)
    plant = MujocoPlant(paper_scenario, robot)
    controller = hqp.build_controller(paper_scenario, robot=robot)
    q0, v0 = hqp.initial_state(paper_scenario)
    plant.reset(q0, v0)
    sim = paper_scenario.simulation
    event = paper_scenario.events[0]
    t = 0.0
    while t < event.t_end - event.ramp - 0.05:  # late in the contact: the arm has settled
        tau = controller(t, plant.q, plant.qdot)
        plant.step(tau, sim.substeps, t)
        t += sim.control_period
    return plant


def test_external_torque_is_the_contact_part_of_the_constraint_force(pressed_plant):
    plant = pressed_plant
    d = plant.data
    assert d.ncon >= 1
    limits_active = [
        i for i in range(d.nefc) if d.efc_type[i] == mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT
    ]
    assert not limits_active
    tau_ext = plant.external_torque()
    np.testing.assert_allclose(tau_ext, d.qfrc_constraint[plant.dof_adr], atol=1e-9)
    assert np.abs(tau_ext).max() > 1.0  # the contact really loads the arm


def test_collision_stiffness_maps_the_papers_rotational_stiffness(pressed_plant, paper_scenario):
    """k = k_e / r²; quasi-statically the contact force equals the spring's force."""
    plant = pressed_plant
    m, d = plant.model, plant.data
    (ob,) = plant.obstacles
    assert ob.stiffness == pytest.approx(paper_scenario.events[0].stiffness / ob.lever_arm**2)
    spring = -d.actuator_force[ob.actuator]  # the spring pushes the obstacle along +direction
    wrench = np.zeros(6)
    normal = 0.0
    for i in range(d.ncon):
        if ob.geom in (d.contact[i].geom1, d.contact[i].geom2):
            mujoco.mj_contactForce(m, d, i, wrench)
            normal += wrench[0]
    assert normal > 1.0
    assert normal == pytest.approx(abs(spring), rel=0.05)
    # the spring is compressed by less than the commanded depth: the arm yields
    joint = m.actuator_trnid[ob.actuator, 0]
    compression = ob.travel - d.qpos[m.jnt_qposadr[joint]]
    assert abs(spring) == pytest.approx(ob.stiffness * compression, rel=0.05)
    assert 0.0 < compression < ob.travel


def test_zero_order_hold_keeps_the_torque_over_the_substeps(paper_scenario):
    robot = hqp.build_robot(paper_scenario.robot)
    plant = MujocoPlant(paper_scenario, robot)
    plant.reset(*hqp.initial_state(paper_scenario))
    tau = np.linspace(-1.0, 1.0, 7)
    steps = paper_scenario.simulation.substeps
    assert steps == 4
    plant.step(tau, steps, 0.0)
    np.testing.assert_allclose(plant.data.ctrl[plant.robot_actuators], tau)
    assert plant.data.time == pytest.approx(steps * paper_scenario.simulation.timestep)


def test_model_error_changes_the_controllers_model_only(paper_scenario):
    data = paper_scenario.model_dump()
    data["controller"]["model_error"] = {"mass_scale": 1.1, "inertia_scale": 1.0}
    scenario = hqp.parse_scenario(data, "perturbed")
    robot = hqp.build_robot(scenario.robot)
    q0, v0 = hqp.initial_state(scenario)
    nominal = hqp.build_controller(paper_scenario).compute(0.0, q0, v0)
    perturbed = hqp.build_controller(scenario).compute(0.0, q0, v0)
    np.testing.assert_allclose(perturbed.h, 1.1 * nominal.h, rtol=1e-9, atol=1e-9)
    assert robot.pin_model.inertias[3].mass == pytest.approx(3.394011)  # the plant's robot
