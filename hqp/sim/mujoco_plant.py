"""Closed-loop simulation in MuJoCo: the plant is MuJoCo's robot, the controller Pinocchio's.

``MujocoPlant`` implements the plant protocol (``hqp.sim.plant.Plant``). Timing: the controller
runs every ``control_period`` (1 ms) on the measured (q, q̇) and its torque is held (zero-order
hold) over the ``substeps = control_period / timestep`` physics steps in between, as on a real
robot's fieldbus; the plant's clock is its count of periods times ``control_period``. Where no
obstacle's control changes over a hold (no collision under way), the substeps are one
``mj_step(model, data, substeps)`` call: the same steps, without a return to Python between
them. Until the first obstacle is placed no contact is possible (the model's only collidable
pairs are an obstacle against something else, and an obstacle waits at ``PARKED``, out of
reach; ``hqp.sim.obstacles`` checks both), and those steps skip MuJoCo's collision detection,
which would find nothing: the same physics, ~2.5 µs of ~20 µs cheaper a tick.

Collisions (``events``) are physical obstacles (``hqp.sim.obstacles``). The external joint
torque the contact produces, τ_ext = Σ J_cᵀ f_c over the robot's contacts, is what the plant
measures.

What the plant has beyond the controller's model (``simulation.plant``): the joints' dry
(Coulomb) friction, MuJoCo's ``frictionloss`` (a friction constraint of MuJoCo's solver: the
joint sticks until the torque on it exceeds the friction, then slides against it), the viscous
friction of ``robot.joint_damping``, and a payload that differs from the one both models were
built with (``robot.payload``) by ``payload_error``.

MuJoCo's friction constraint is soft: below the friction a joint creeps at v = A τ (1 − d)/(d b)
(A: the joint's inverse inertia, d: the constraint's impedance, b = 2/(d τ_c) from its time
constant τ_c, ``solref``). With MuJoCo's default impedance (d = 0.9) that is 0.02 rad/s at half
the friction on the iiwa's A1: a joint that should stick drifts a degree a second. The joints
whose friction the scenario sets get ``FRICTION_SOLIMP`` instead (d = 0.9999, the default time
constant of 20 ms): 1/1,000 of that creep (2e-5 rad/s at 0.95 of the friction), and the
friction force of a sliding joint is the set magnitude.
"""

from __future__ import annotations

import mujoco
import numpy as np

from hqp.config.scenario import Scenario
from hqp.robots import Payload, RobotDescription, mount_payload
from hqp.sim.obstacles import (
    OBSTACLE_RGBA,
    PARKED,
    Obstacle,
    add_obstacle,
    contacts_need_a_placed_obstacle,
    find_obstacle,
    held_controls,
    place,
)
from hqp.sim.plant import Measurement

__all__ = [
    "FRICTION_SOLIMP",
    "INTEGRATORS",
    "OBSTACLE_RGBA",
    "PARKED",
    "MujocoPlant",
    "plant_coulomb_friction",
    "plant_joint_damping",
    "plant_payload",
]

#: the impedance (MuJoCo's solimp: d0, d_width, width, midpoint, power) of the friction
#: constraint of a joint whose dry friction the scenario sets: d = 0.9999 keeps a joint below
#: its friction stuck to ~2e-5 rad/s (see the module's docstring)
FRICTION_SOLIMP = (0.9999, 0.9999, 0.001, 0.5, 2.0)
_NO_CONTACT = int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
#: MuJoCo's warnings after which it has reset the simulation to its initial state (a NaN or a
#: huge value in qpos, qvel or qacc): the run has diverged, whatever the state looks like now
RESET_WARNINGS = {
    "qpos": int(mujoco.mjtWarning.mjWARN_BADQPOS),
    "qvel": int(mujoco.mjtWarning.mjWARN_BADQVEL),
    "qacc": int(mujoco.mjtWarning.mjWARN_BADQACC),
}
INTEGRATORS = {
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
}


def _index(addresses: np.ndarray) -> slice | np.ndarray:
    """A slice for consecutive addresses (indexing with it gives a view, not a gather copy),
    else the addresses themselves."""
    first = int(addresses[0]) if addresses.size else 0
    if np.array_equal(addresses, np.arange(first, first + addresses.size)):
        return slice(first, first + addresses.size)
    return addresses


def plant_joint_damping(scenario: Scenario, robot: RobotDescription) -> np.ndarray:
    """[N m s/rad] (n,): ``robot.joint_damping`` where the scenario gives it, else the robot
    model's own viscous joint friction."""
    given = scenario.robot.joint_damping
    if given is None:
        return np.array(robot.joint_damping, dtype=float)
    return np.broadcast_to(np.asarray(given, float), (robot.nq,)).copy()


def plant_coulomb_friction(scenario: Scenario, robot: RobotDescription) -> np.ndarray:
    """[N m] (n,): ``simulation.plant.coulomb_friction`` where the scenario gives it, else the
    robot model's own dry joint friction (MuJoCo's frictionloss)."""
    given = scenario.simulation.plant.coulomb_friction
    if given is None:
        return np.array(robot.joint_frictionloss, dtype=float)
    return np.broadcast_to(np.asarray(given, float), (robot.nq,)).copy()


def plant_payload(scenario: Scenario) -> Payload | None:
    """The plant's payload: ``robot.payload`` with ``simulation.plant.payload_error`` added to
    its mass [kg] and centre [m] (the same radius); None where there is neither."""
    nominal, error = scenario.robot.payload, scenario.simulation.plant.payload_error
    if nominal is None and error.zero:
        return None
    base = Payload(0.0) if nominal is None else nominal.payload()
    com = np.add(base.com, error.com)
    return Payload(base.mass + error.mass, (float(com[0]), float(com[1]), float(com[2])),
                   base.radius)  # fmt: skip


def _scene_spec(scenario: Scenario, robot: RobotDescription, plant: MujocoPlant) -> mujoco.MjSpec:
    """The robot's MJCF spec with the plant's friction and payload (``simulation.plant``,
    ``robot.joint_damping``), the integrator, the trocar marker and the parked obstacles."""
    spec = robot.make_spec()
    if scenario.robot.joint_damping is not None:
        for name, b in zip(robot.joint_names, plant.joint_damping, strict=True):
            # viscous friction; MuJoCo 4 takes three coefficients
            spec.joint(name).damping = [float(b), 0.0, 0.0]
    if scenario.simulation.plant.coulomb_friction is not None:
        for name, f in zip(robot.joint_names, plant.coulomb_friction, strict=True):
            joint = spec.joint(name)
            joint.frictionloss = float(f)
            joint.solimp_friction = list(FRICTION_SOLIMP)
    if plant.payload is not None and plant.payload != robot.payload:
        mount_payload(spec, robot.flange_body, plant.payload)
    sim = scenario.simulation
    spec.option.timestep = sim.timestep
    spec.option.integrator = INTEGRATORS[sim.integrator]
    if scenario.scene.trocar is not None:
        spec.worldbody.add_site(
            name="trocar", pos=scenario.scene.trocar, size=[0.006, 0, 0], rgba=[0, 0.6, 1, 1]
        )
    for i, event in enumerate(scenario.events):
        add_obstacle(spec, f"{event.name}_{i}", event)
    return spec


class MujocoPlant:
    """The MuJoCo model of a scenario: robot, trocar marker, collision obstacles; the plant's
    own joint friction and payload (``simulation.plant``). A ``hqp.sim.plant.Plant``: its clock
    counts control periods from ``reset``."""

    def __init__(self, scenario: Scenario, robot: RobotDescription) -> None:
        self.robot = robot
        sim = scenario.simulation
        #: [s] the control period, and the physics steps each holds a torque over
        self.period, self.substeps = sim.control_period, sim.substeps
        self.tick = 0  #: the control periods since ``reset`` (the plant's time: tick · period)
        self.held: np.ndarray | None = None  #: (the drives hold τ_c as given: ``Plant.held``)
        #: [N m s/rad] the plant's viscous joint friction: the scenario's, else the model's own
        self.joint_damping = plant_joint_damping(scenario, robot)
        #: [N m] the plant's dry joint friction: the scenario's, else the model's own
        self.coulomb_friction = plant_coulomb_friction(scenario, robot)
        #: the plant's payload (None: none); where it is not the robot's, the body is changed
        self.payload = plant_payload(scenario)
        self._sources = {  # where the friction comes from, for the summary
            "damping": "scenario" if scenario.robot.joint_damping is not None else "robot model",
            "coulomb": ("scenario" if sim.plant.coulomb_friction is not None else "robot model"),
        }
        self.model = _scene_spec(scenario, robot, self).compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.nq = robot.nq
        self.qpos_adr = np.array([m.joint(j).qposadr[0] for j in robot.joint_names])
        self.dof_adr = np.array([m.joint(j).dofadr[0] for j in robot.joint_names])
        self.robot_actuators = np.array([m.actuator(a).id for a in robot.actuator_names])
        self._qpos_index = _index(self.qpos_adr)
        self._qvel_index = _index(self.dof_adr)
        self._ctrl_index = _index(self.robot_actuators)
        # the robot's qpos, qvel and ctrl as views where their addresses are consecutive
        # (MjData's arrays stay where they are for its lifetime), else None: indexed each time
        self._qpos = self._view(self.data.qpos, self._qpos_index)
        self._qvel = self._view(self.data.qvel, self._qvel_index)
        self._ctrl = self._view(self.data.ctrl, self._ctrl_index)
        self.robot_bodies = {m.body(b).id for b in robot.link_names}
        self.tool_tip_site = m.site("tool_tip").id
        self._flange_site = flange = m.site("flange").id
        # the flange's and the tool tip's positions as one (2, 3) view where they are adjacent
        tip = self.tool_tip_site
        self._points = self.data.site_xpos[flange : tip + 1] if tip == flange + 1 else None
        self._warnings = self.data.warning.number  # (a view: MuJoCo's counters as it counts)
        self._reset_warnings = tuple(RESET_WARNINGS.values())
        self.obstacles: list[Obstacle] = [
            find_obstacle(m, f"{event.name}_{i}", event, robot)
            for i, event in enumerate(scenario.events)
        ]
        self._jacp = np.zeros((3, m.nv))
        self._first_start = min((ob.event.t_start for ob in self.obstacles), default=np.inf)
        self._no_controls = [0.0] * len(self.obstacles)
        #: whether the steps before any obstacle is placed may skip collision detection
        self.contact_free_until_placed = self._contacts_need_a_placed_obstacle()

    # -- state --------------------------------------------------------------------------------
    def reset(self, q0: np.ndarray, v0: np.ndarray) -> None:
        """Back to time 0 at the joint state (q0 [rad], v0 [rad/s]), the obstacles parked."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self.qpos_adr] = q0
        self.data.qvel[self.dof_adr] = v0
        for ob in self.obstacles:
            ob.placed = False
        self.tick = 0
        mujoco.mj_forward(self.model, self.data)

    @property
    def q(self) -> np.ndarray:
        return self.data.qpos[self._qpos_index].copy()

    @property
    def qdot(self) -> np.ndarray:
        return self.data.qvel[self._qvel_index].copy()

    def read_state(self, q: np.ndarray, qdot: np.ndarray) -> None:
        """Write the robot's joint positions [rad] and velocities [rad/s] into q and qdot
        (arrays of shape (nq,)): ``q`` and ``qdot`` without allocating."""
        if self._qpos is not None and self._qvel is not None:
            q[:] = self._qpos
            qdot[:] = self._qvel
        else:
            q[:] = self.data.qpos[self._qpos_index]
            qdot[:] = self.data.qvel[self._qvel_index]

    @staticmethod
    def _view(array: np.ndarray, index: slice | np.ndarray) -> np.ndarray | None:
        return array[index] if isinstance(index, slice) else None

    def tool_tip(self) -> np.ndarray:
        return self.data.site_xpos[self.tool_tip_site].copy()

    # -- the plant protocol (hqp.sim.plant.Plant) ---------------------------------------------
    def fault(self) -> str | None:
        """Whether MuJoCo has reset the simulation (a bad qpos, qvel or qacc): then the run has
        diverged, at the plant's time, whatever the state looks like now."""
        warnings, (w_qpos, w_qvel, w_qacc) = self._warnings, self._reset_warnings
        if not (warnings[w_qpos] or warnings[w_qvel] or warnings[w_qacc]):
            return None
        key = next(key for key, w in RESET_WARNINGS.items() if warnings[w])
        t = self.tick * self.period  # (MuJoCo has reset the state: the next tick would be at q0)
        return f"diverged at t = {t:.3f} s: MuJoCo found a bad {key} and reset the simulation"

    def read(self, into: Measurement) -> None:
        """The robot's joint state, the contacts' τ_ext (``external_torque``), the flange and
        the tool tip (sites ``flange``, ``tool_tip``), at the plant's time."""
        into.t = self.tick * self.period
        if self._qpos is not None and self._qvel is not None:
            into.q[:] = self._qpos
            into.qdot[:] = self._qvel
        else:
            self.read_state(into.q, into.qdot)
        if self.data.ncon:
            into.tau_ext[:] = self.external_torque()
        else:
            into.tau_ext.fill(0.0)
        if self._points is not None:
            into.points[:] = self._points
        else:
            sites = self.data.site_xpos
            into.points[0], into.points[1] = sites[self._flange_site], sites[self.tool_tip_site]

    def apply(self, tau_c: np.ndarray) -> None:
        """Set the robot's actuators to tau_c [N m], held until the next ``apply``."""
        if self._ctrl is not None:
            self._ctrl[:] = tau_c
        else:
            self.data.ctrl[self._ctrl_index] = tau_c

    def advance(self) -> None:
        """Step over one control period (``substeps`` physics steps) from the plant's time."""
        self._hold(self.substeps, self.tick * self.period)
        self.tick += 1

    def facts(self) -> dict:
        """The obstacles placed (``collision_record``), the plant's viscous and dry joint
        friction and where they come from (the scenario, or the robot's model), the payload
        (mass [kg], centre [m] in the flange frame) the models were built with and the plant's."""

        def payload(p: Payload | None) -> dict | None:
            if p is None:
                return None
            return {"mass_kg": float(p.mass), "com_m": [float(x) for x in p.com]}

        return {
            "collisions": self.collision_record(),
            "plant_joint_damping": [float(b) for b in self.joint_damping],
            "plant_joint_damping_from": self._sources["damping"],
            "plant_coulomb_friction_nm": [float(f) for f in self.coulomb_friction],
            "plant_coulomb_friction_from": self._sources["coulomb"],
            "payload": payload(self.robot.payload),
            "plant_payload": payload(self.payload),
        }

    def close(self) -> None:
        """Nothing to release: the model and data live as long as the plant."""

    # -- stepping -----------------------------------------------------------------------------
    def step(self, tau_c: np.ndarray, substeps: int, t: float) -> None:
        """Hold tau_c [N m] for ``substeps`` physics steps (zero-order hold), from time t [s]
        (``apply`` and ``advance`` at a chosen time and hold; the plant's clock stays)."""
        self.apply(tau_c)
        self._hold(substeps, t)

    def _hold(self, substeps: int, t: float) -> None:
        """Take ``substeps`` physics steps from time t [s] with the actuators as set.

        The obstacles are driven before each step, at t + k·dt; where that gives every
        obstacle the same control at all the steps (``_held_controls``), the control is set
        once and MuJoCo takes the steps in one call, which is the same computation; before
        every obstacle's window, with none placed, without collision detection (see the
        module's docstring)."""
        held = self._held_controls(t, substeps)
        if held is None:
            dt = self.model.opt.timestep
            for k in range(substeps):
                self.drive_obstacles(t + k * dt)
                mujoco.mj_step(self.model, self.data)
            return
        for ob, value in zip(self.obstacles, held, strict=True):
            self.data.ctrl[ob.actuator] = value
        if held is self._no_controls and self.contact_free_until_placed and self._none_placed():
            opt = self.model.opt
            flags = opt.disableflags
            opt.disableflags = flags | _NO_CONTACT
            try:
                mujoco.mj_step(self.model, self.data, substeps)
            finally:
                opt.disableflags = flags
        else:
            mujoco.mj_step(self.model, self.data, substeps)

    # -- collisions ---------------------------------------------------------------------------
    def drive_obstacles(self, t: float) -> None:
        """Each obstacle's spring at time t [s], placing those whose event starts by then."""
        for ob in self.obstacles:
            if not ob.placed and t >= ob.event.t_start:
                mujoco.mj_forward(self.model, self.data)
                place(self.model, self.data, ob, self.robot)
            self.data.ctrl[ob.actuator] = ob.target(t) if ob.placed else 0.0

    def _held_controls(self, t: float, substeps: int) -> list[float] | None:
        """``hqp.sim.obstacles.held_controls`` for a hold of ``substeps`` steps from t [s]."""
        if not self.obstacles:
            return self._no_controls
        last = t + (substeps - 1) * self.model.opt.timestep  # (the loop's last step time)
        return held_controls(self.obstacles, t, last, self._first_start, self._no_controls)

    def _none_placed(self) -> bool:
        for ob in self.obstacles:
            if ob.placed:
                return False
        return True

    def _contacts_need_a_placed_obstacle(self) -> bool:
        """``hqp.sim.obstacles.contacts_need_a_placed_obstacle`` of this plant's model."""
        return contacts_need_a_placed_obstacle(self.model, self.obstacles)

    def external_torque(self) -> np.ndarray:
        """τ_ext [N m]: the joint torque the contacts with the scene exert on the robot (zero
        without contacts: ``data.ncon`` is 0)."""
        m, d = self.model, self.data
        tau = np.zeros(self.nq)
        if not d.ncon:
            return tau
        wrench = np.zeros(6)
        for i in range(d.ncon):
            c = d.contact[i]
            b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
            if (b1 in self.robot_bodies) == (b2 in self.robot_bodies):
                continue
            mujoco.mj_contactForce(m, d, i, wrench)
            # contact frame rows: normal (from geom1 to geom2), then two tangents;
            # the force is the one geom1 exerts on geom2 ... on geom1 it is the opposite
            f_world = c.frame.reshape(3, 3).T @ wrench[:3]
            robot_body, sign = (b1, -1.0) if b1 in self.robot_bodies else (b2, 1.0)
            mujoco.mj_jac(m, d, self._jacp, None, c.pos, robot_body)
            tau += sign * self._jacp[:, self.dof_adr].T @ f_world
        return tau

    def collision_record(self) -> list[dict]:
        """How each obstacle placed so far was placed: link, lever arm [m], stiffness [N/m]."""
        return [
            {
                "link": ob.event.link,
                "lever_arm_m": float(ob.lever_arm),
                "stiffness_n_per_m": float(ob.stiffness),
            }
            for ob in self.obstacles
            if ob.placed
        ]
