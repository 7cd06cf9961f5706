"""Closed-loop simulation in MuJoCo: the plant is MuJoCo's robot, the controller Pinocchio's.

Timing: the controller runs every ``control_period`` (1 ms) on the measured (q, q̇) and its
torque is held (zero-order hold) over the ``substeps = control_period / timestep`` physics
steps in between, as on a real robot's fieldbus. Where no obstacle's control changes over a
hold (no collision under way), the substeps are one ``mj_step(model, data, substeps)`` call:
the same steps, without a return to Python between them. Until the first obstacle is placed
no contact is possible (the model's only collidable pairs are an obstacle against something
else, and an obstacle waits at ``PARKED``, out of reach; ``Plant`` checks both), and those
steps skip MuJoCo's collision detection, which would find nothing: the same physics, ~2.5 µs
of ~20 µs cheaper a tick.

Collisions (``events``) are physical: a sphere of the operating room on a slide joint, driven
by a position actuator — a spring of stiffness k [N/m] whose rest point moves along the approach
direction — presses into the link through MuJoCo's (stiff) contact and retreats. The paper gives
the environment's stiffness about the joints, k_e [N m/rad]; a push at lever arm r about the
first joint's axis (the vertical base axis: A1 of the iiwa, joint1 of the Panda) maps it to
k = k_e / r², so that the torque about that axis per radian of its rotation is k r² = k_e. r is
measured when the obstacle is placed (at the event's start, touching the link's capsule at its
middle). The external joint torque the contact produces, τ_ext = Σ J_cᵀ f_c over the robot's
contacts, is logged.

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

from dataclasses import dataclass

import mujoco
import numpy as np

from hqp.config.scenario import CollisionEvent, Scenario
from hqp.robots import Payload, RobotDescription, mount_payload

OBSTACLE_MASS = 0.5  # [kg], the moving part of the environment
OBSTACLE_RGBA = (0.2, 0.8, 0.2, 0.6)  # how pictures show it (``hqp.viz.render``)
APPROACH_GAP = 0.0005  # [m], clearance between obstacle and link when the obstacle is placed
RETREAT = 0.05  # [m], how far the obstacle withdraws after the contact
#: [m] where an obstacle waits until its event places it, out of the robot's reach
PARKED = (0.0, 0.0, -10.0)
#: [m] slack on a parked obstacle's position (its slide joint is at rest there)
PARKED_SLACK = 1.0
#: the impedance (MuJoCo's solimp: d0, d_width, width, midpoint, power) of the friction
#: constraint of a joint whose dry friction the scenario sets: d = 0.9999 keeps a joint below
#: its friction stuck to ~2e-5 rad/s (see the module's docstring)
FRICTION_SOLIMP = (0.9999, 0.9999, 0.001, 0.5, 2.0)
#: [m] a push whose line of action passes closer to the first joint's axis than this (link 1,
#: say) is mapped with this lever arm, so that k = k_e / r² stays finite
MIN_LEVER_ARM = 0.05
_NO_CONTACT = int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
_TURNING = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_BALL))
INTEGRATORS = {
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
}


@dataclass
class Obstacle:
    """A collision event's bodies in the MuJoCo model and its motion, set when it is placed."""

    event: CollisionEvent
    mocap: int  # mocap index of the obstacle's base
    actuator: int  # the spring's actuator
    geom: int
    link_geom: int
    placed: bool = False
    travel: float = 0.0  # [m] the spring's rest point at full advance
    lever_arm: float = 0.0  # [m]
    stiffness: float = 0.0  # [N/m]

    def target(self, t: float) -> float:
        """Rest point of the spring along the approach direction [m] at time t [s]."""
        e = self.event
        if t <= e.t_start:
            return 0.0
        if t >= e.t_end:
            return -RETREAT
        rise = min((t - e.t_start) / e.ramp, 1.0) if e.ramp > 0 else 1.0
        fall = min((e.t_end - t) / e.ramp, 1.0) if e.ramp > 0 else 1.0
        s = min(rise, fall)
        s = s * s * (3.0 - 2.0 * s)  # smooth step
        if t < e.t_end - e.ramp:
            return s * self.travel  # pressing in: rest point from contact to ``depth`` beyond
        return -RETREAT + s * (self.travel + RETREAT)  # letting go: back past the contact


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


class Plant:
    """The MuJoCo model of a scenario: robot, trocar marker, collision obstacles; the plant's
    own joint friction and payload (``simulation.plant``)."""

    def __init__(self, scenario: Scenario, robot: RobotDescription) -> None:
        self.robot = robot
        spec = robot.make_spec()
        #: [N m s/rad] the plant's viscous joint friction: the scenario's, else the model's own
        self.joint_damping = plant_joint_damping(scenario, robot)
        if scenario.robot.joint_damping is not None:
            for name, b in zip(robot.joint_names, self.joint_damping, strict=True):
                # viscous friction; MuJoCo 4 takes three coefficients
                spec.joint(name).damping = [float(b), 0.0, 0.0]
        #: [N m] the plant's dry joint friction: the scenario's, else the model's own
        self.coulomb_friction = plant_coulomb_friction(scenario, robot)
        if scenario.simulation.plant.coulomb_friction is not None:
            for name, f in zip(robot.joint_names, self.coulomb_friction, strict=True):
                joint = spec.joint(name)
                joint.frictionloss = float(f)
                joint.solimp_friction = list(FRICTION_SOLIMP)
        #: the plant's payload (None: none); where it is not the robot's, the body is changed
        self.payload = plant_payload(scenario)
        if self.payload is not None and self.payload != robot.payload:
            mount_payload(spec, robot.flange_body, self.payload)
        sim = scenario.simulation
        spec.option.timestep = sim.timestep
        spec.option.integrator = INTEGRATORS[sim.integrator]
        if scenario.scene.trocar is not None:
            spec.worldbody.add_site(
                name="trocar", pos=scenario.scene.trocar, size=[0.006, 0, 0], rgba=[0, 0.6, 1, 1]
            )
        names = []
        for i, event in enumerate(scenario.events):
            name = f"{event.name}_{i}"
            names.append(name)
            base = spec.worldbody.add_body(name=f"{name}_base", mocap=True, pos=PARKED)
            body = base.add_body(name=name, gravcomp=1.0)
            body.add_joint(name=f"{name}_slide", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1])
            body.add_geom(
                name=f"{name}_geom",
                type=mujoco.mjtGeom.mjGEOM_SPHERE,
                size=[event.radius, 0, 0],
                mass=OBSTACLE_MASS,
                contype=0,
                conaffinity=1,
                rgba=list(OBSTACLE_RGBA),
            )
            act = spec.add_actuator(name=f"{name}_spring", target=f"{name}_slide")
            act.trntype = mujoco.mjtTrn.mjTRN_JOINT
            act.dyntype = mujoco.mjtDyn.mjDYN_NONE
            act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
            act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        self.model = spec.compile()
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
        self.obstacles = [
            Obstacle(
                event=event,
                mocap=m.body_mocapid[m.body(f"{name}_base").id],
                actuator=m.actuator(f"{name}_spring").id,
                geom=m.geom(f"{name}_geom").id,
                link_geom=m.geom(robot.collision_geoms[event.link]).id,
            )
            for name, event in zip(names, scenario.events, strict=True)
        ]
        self._jacp = np.zeros((3, m.nv))
        self._first_start = min((ob.event.t_start for ob in self.obstacles), default=np.inf)
        self._no_controls = [0.0] * len(self.obstacles)
        #: whether the steps before any obstacle is placed may skip collision detection
        self.contact_free_until_placed = self._contacts_need_a_placed_obstacle()

    # -- state --------------------------------------------------------------------------------
    def reset(self, q0: np.ndarray, v0: np.ndarray) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self.qpos_adr] = q0
        self.data.qvel[self.dof_adr] = v0
        for ob in self.obstacles:
            ob.placed = False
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

    # -- collisions ---------------------------------------------------------------------------
    def _place(self, ob: Obstacle) -> None:
        """Put the obstacle next to the link, at rest, aimed along its approach direction."""
        m, d = self.model, self.data
        g = ob.link_geom
        link_radius, half_length = m.geom_size[g][:2]
        axis = d.geom_xmat[g].reshape(3, 3)[:, 2]
        centre = d.geom_xpos[g] + (2.0 * ob.event.at - 1.0) * half_length * axis
        a1 = d.xanchor[m.joint(self.robot.joint_names[0]).id]
        a1_axis = d.xaxis[m.joint(self.robot.joint_names[0]).id]
        radial = centre - a1 - a1_axis * ((centre - a1) @ a1_axis)
        if ob.event.direction is not None:
            direction = np.asarray(ob.event.direction, dtype=float)
        else:
            direction = self._default_direction(ob, axis, a1_axis, radial)
        direction /= np.linalg.norm(direction)
        # lever arm of this push about the first joint (A1): its line of action's distance from
        # the axis
        moment = np.cross(radial, direction) @ a1_axis
        ob.lever_arm = max(abs(moment), MIN_LEVER_ARM)
        ob.stiffness = ob.event.stiffness / ob.lever_arm**2
        start = centre - direction * (link_radius + ob.event.radius + APPROACH_GAP)
        quat = np.zeros(4)
        mujoco.mju_quatZ2Vec(quat, direction)  # the slide joint's axis (body z) → direction
        d.mocap_pos[ob.mocap] = start
        d.mocap_quat[ob.mocap] = quat
        ob.travel = APPROACH_GAP + ob.event.depth
        b = 2.0 * ob.event.damping_ratio * np.sqrt(ob.stiffness * OBSTACLE_MASS)
        a = ob.actuator
        m.actuator_gainprm[a, 0] = ob.stiffness
        m.actuator_biasprm[a, :3] = [0.0, -ob.stiffness, -b]
        joint = m.actuator_trnid[a, 0]
        d.qpos[m.jnt_qposadr[joint]] = 0.0
        d.qvel[m.jnt_dofadr[joint]] = 0.0
        ob.placed = True

    def _default_direction(self, ob, axis, a1_axis, radial) -> np.ndarray:
        """Normal to the plane of the link and the next link (a push from the side that does
        not wedge the obstacle between them), turned so that it rotates the arm about the first
        joint (A1) in the positive sense; tangential about it when the two links are aligned (or
        the next link has no collision geometry)."""
        m, d = self.model, self.data
        names = list(self.robot.link_names)
        index = names.index(ob.event.link)
        tangential = np.cross(a1_axis, radial)
        child_geom = (
            self.robot.collision_geoms.get(names[index + 1]) if index + 1 < len(names) else None
        )
        if child_geom is not None:
            child = m.geom(child_geom).id
            normal = np.cross(axis, d.geom_xmat[child].reshape(3, 3)[:, 2])
            if np.linalg.norm(normal) > 1e-3:
                return normal if normal @ tangential >= 0 else -normal
        # the links are aligned: push tangentially about the first joint, but square to the link,
        # so that the obstacle meets the link's side and not the next link's end
        side = tangential - (tangential @ axis) * axis
        if np.linalg.norm(side) < 1e-6:
            side = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
        return side

    def drive_obstacles(self, t: float) -> None:
        for ob in self.obstacles:
            if not ob.placed and t >= ob.event.t_start:
                mujoco.mj_forward(self.model, self.data)
                self._place(ob)
            self.data.ctrl[ob.actuator] = ob.target(t) if ob.placed else 0.0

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

    def step(self, tau_c: np.ndarray, substeps: int, t: float) -> None:
        """Hold tau_c [N m] for ``substeps`` physics steps (zero-order hold), from time t [s].

        The obstacles are driven before each step, at t + k·dt; where that gives every
        obstacle the same control at all the steps (``_held_controls``), the control is set
        once and MuJoCo takes the steps in one call, which is the same computation; before
        every obstacle's window, with none placed, without collision detection (see the
        module's docstring)."""
        if self._ctrl is not None:
            self._ctrl[:] = tau_c
        else:
            self.data.ctrl[self._ctrl_index] = tau_c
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

    def _held_controls(self, t: float, substeps: int) -> list[float] | None:
        """Each obstacle's control, if ``drive_obstacles`` would set the same one at every
        step of a hold from time t [s] and place none; else None. (``_no_controls`` itself
        where the hold ends before every obstacle's window.)

        That is so for an obstacle whose start is after the hold's last step (its target
        before the start is 0, placed or not; it is not placed before it), and for one placed
        whose window ended by t (its target is then the constant retreat); during the window
        its rest point moves, and it is driven step by step."""
        if not self.obstacles:
            return self._no_controls
        last = t + (substeps - 1) * self.model.opt.timestep  # (the loop's last step time)
        if last < self._first_start:  # before every window
            return self._no_controls
        values = []
        for ob in self.obstacles:
            e = ob.event
            if last < e.t_start:
                values.append(0.0)
            elif ob.placed and t >= e.t_end:  # (t_end > t_start: the target is the retreat)
                values.append(ob.target(t))
            else:
                return None
        return values

    def _none_placed(self) -> bool:
        for ob in self.obstacles:
            if ob.placed:
                return False
        return True

    def _contacts_need_a_placed_obstacle(self) -> bool:
        """Whether no contact is possible while every obstacle waits at ``PARKED``: then the
        collision detection of those steps finds none, and may be skipped.

        So when (1) every geom pair the contact filter (contype, conaffinity) lets through,
        and every explicit pair, has exactly one obstacle geom, and (2) a parked obstacle's
        geom lies farther from the world's origin than any other geom can reach. (2) is a
        static bound: the sum of every other body's offset from its parent (plus twice each
        hinge's or ball's anchor offset, about which it turns), plus the largest of a geom's
        offset, bounding radius and margin; slide, free or mocap bodies (other than the
        obstacles') or flexes make it False."""
        m = self.model
        mine = {ob.geom for ob in self.obstacles}
        ours = np.array([g in mine for g in range(m.ngeom)])
        contype, conaffinity = m.geom_contype, m.geom_conaffinity
        collide = ((contype[:, None] & conaffinity[None, :]) != 0) | (
            (contype[None, :] & conaffinity[:, None]) != 0
        )
        np.fill_diagonal(collide, False)  # (a geom does not touch itself)
        if np.any(collide & (ours[:, None] == ours[None, :])):  # a pair with none, or two
            return False
        if any(ours[m.pair_geom1[i]] == ours[m.pair_geom2[i]] for i in range(m.npair)):
            return False
        if m.nflex:
            return False
        obstacle_bodies = {int(m.geom_bodyid[g]) for g in mine}
        obstacle_bodies |= {int(m.body_parentid[b]) for b in obstacle_bodies}  # (the bases)
        reach = 0.0
        for b in range(1, m.nbody):
            if b in obstacle_bodies:
                continue
            if m.body_mocapid[b] >= 0:
                return False
            reach += float(np.linalg.norm(m.body_pos[b]))
            for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
                if m.jnt_type[j] not in _TURNING:
                    return False
                reach += 2.0 * float(np.linalg.norm(m.jnt_pos[j]))
        others = [g for g in range(m.ngeom) if not ours[g]]
        reach += max(
            (np.linalg.norm(m.geom_pos[g]) + m.geom_rbound[g] + m.geom_margin[g] for g in others),
            default=0.0,
        )
        for g in mine:
            body = m.geom_bodyid[g]
            base = m.body_parentid[body]
            extent = np.linalg.norm(m.body_pos[body]) + np.linalg.norm(m.geom_pos[g])
            extent += m.geom_rbound[g] + m.geom_margin[g] + PARKED_SLACK
            if np.linalg.norm(m.body_pos[base]) - extent <= reach:
                return False
        return True

    def tool_tip(self) -> np.ndarray:
        return self.data.site_xpos[self.tool_tip_site].copy()
