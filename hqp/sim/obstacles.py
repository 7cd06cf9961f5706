"""The collisions of a scenario (``events``) in the MuJoCo plant: obstacles that press into a link.

Collisions are physical: a sphere of the operating room on a slide joint, driven by a position
actuator — a spring of stiffness k [N/m] whose rest point moves along the approach direction —
presses into the link through MuJoCo's (stiff) contact and retreats. The paper gives the
environment's stiffness about the joints, k_e [N m/rad]; a push at lever arm r about the first
joint's axis (the vertical base axis: A1 of the iiwa, joint1 of the Panda) maps it to
k = k_e / r², so that the torque about that axis per radian of its rotation is k r² = k_e. r is
measured when the obstacle is placed (at the event's start, touching the link's capsule at its
middle).

Until its event places it an obstacle waits at ``PARKED``, out of reach: where the model's only
collidable pairs are an obstacle against something else (``contacts_need_a_placed_obstacle``),
no contact is possible before the first obstacle is placed.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from hqp.config.scenario import CollisionEvent
from hqp.robots import RobotDescription

OBSTACLE_MASS = 0.5  # [kg], the moving part of the environment
OBSTACLE_RGBA = (0.2, 0.8, 0.2, 0.6)  # how pictures show it (``hqp.viz.render``)
APPROACH_GAP = 0.0005  # [m], clearance between obstacle and link when the obstacle is placed
RETREAT = 0.05  # [m], how far the obstacle withdraws after the contact
#: [m] where an obstacle waits until its event places it, out of the robot's reach
PARKED = (0.0, 0.0, -10.0)
#: [m] slack on a parked obstacle's position (its slide joint is at rest there)
PARKED_SLACK = 1.0
#: [m] a push whose line of action passes closer to the first joint's axis than this (link 1,
#: say) is mapped with this lever arm, so that k = k_e / r² stays finite
MIN_LEVER_ARM = 0.05
_TURNING = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_BALL))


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


def add_obstacle(spec: mujoco.MjSpec, name: str, event: CollisionEvent) -> None:
    """Add the event's obstacle to ``spec``, parked: a mocap base ``<name>_base``, the sphere
    ``<name>`` on its slide joint ``<name>_slide``, and the spring ``<name>_spring``."""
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


def find_obstacle(m: mujoco.MjModel, name: str, event: CollisionEvent, robot) -> Obstacle:
    """The obstacle ``add_obstacle`` added as ``name``, in the compiled model ``m``."""
    return Obstacle(
        event=event,
        mocap=m.body_mocapid[m.body(f"{name}_base").id],
        actuator=m.actuator(f"{name}_spring").id,
        geom=m.geom(f"{name}_geom").id,
        link_geom=m.geom(robot.collision_geoms[event.link]).id,
    )


def place(m: mujoco.MjModel, d: mujoco.MjData, ob: Obstacle, robot: RobotDescription) -> None:
    """Put the obstacle next to the link, at rest, aimed along its approach direction."""
    g = ob.link_geom
    link_radius, half_length = m.geom_size[g][:2]
    axis = d.geom_xmat[g].reshape(3, 3)[:, 2]
    centre = d.geom_xpos[g] + (2.0 * ob.event.at - 1.0) * half_length * axis
    a1 = d.xanchor[m.joint(robot.joint_names[0]).id]
    a1_axis = d.xaxis[m.joint(robot.joint_names[0]).id]
    radial = centre - a1 - a1_axis * ((centre - a1) @ a1_axis)
    if ob.event.direction is not None:
        direction = np.asarray(ob.event.direction, dtype=float)
    else:
        direction = _default_direction(m, d, ob, robot, (axis, a1_axis, radial))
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


def _default_direction(m, d, ob: Obstacle, robot: RobotDescription, frame) -> np.ndarray:
    """Normal to the plane of the link and the next link (a push from the side that does not
    wedge the obstacle between them), turned so that it rotates the arm about the first joint
    (A1) in the positive sense; tangential about it when the two links are aligned (or the next
    link has no collision geometry). ``frame``: the link's axis, A1's axis, the radial offset."""
    axis, a1_axis, radial = frame
    names = list(robot.link_names)
    index = names.index(ob.event.link)
    tangential = np.cross(a1_axis, radial)
    child_geom = robot.collision_geoms.get(names[index + 1]) if index + 1 < len(names) else None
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


def held_controls(
    obstacles: list[Obstacle], t: float, last: float, first_start: float, none: list[float]
) -> list[float] | None:
    """Each obstacle's control, if driving them would set the same one at every step of a hold
    from time t [s] to its last step's time ``last`` [s] and place none; else None. (``none``
    itself where the hold ends before every obstacle's window, ``first_start`` [s].)

    That is so for an obstacle whose start is after the hold's last step (its target before
    the start is 0, placed or not; it is not placed before it), and for one placed whose
    window ended by t (its target is then the constant retreat); during the window its rest
    point moves, and it is driven step by step."""
    if not obstacles or last < first_start:  # (none, or before every window)
        return none
    values = []
    for ob in obstacles:
        e = ob.event
        if last < e.t_start:
            values.append(0.0)
        elif ob.placed and t >= e.t_end:  # (t_end > t_start: the target is the retreat)
            values.append(ob.target(t))
        else:
            return None
    return values


def contacts_need_a_placed_obstacle(m: mujoco.MjModel, obstacles: list[Obstacle]) -> bool:
    """Whether no contact is possible while every obstacle waits at ``PARKED``: then the
    collision detection of those steps finds none, and may be skipped.

    So when (1) every geom pair the contact filter (contype, conaffinity) lets through, and
    every explicit pair, has exactly one obstacle geom, and (2) a parked obstacle's geom lies
    farther from the world's origin than any other geom can reach (``_reach``)."""
    mine = {ob.geom for ob in obstacles}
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
    reach = _reach(m, mine, ours)
    if reach is None:
        return False
    for g in mine:
        body = m.geom_bodyid[g]
        base = m.body_parentid[body]
        extent = np.linalg.norm(m.body_pos[body]) + np.linalg.norm(m.geom_pos[g])
        extent += m.geom_rbound[g] + m.geom_margin[g] + PARKED_SLACK
        if np.linalg.norm(m.body_pos[base]) - extent <= reach:
            return False
    return True


def _reach(m: mujoco.MjModel, mine: set[int], ours: np.ndarray) -> float | None:
    """A static bound on how far from the world's origin a geom other than the obstacles'
    (``mine``) can reach [m]: the sum of every other body's offset from its parent (plus twice
    each hinge's or ball's anchor offset, about which it turns), plus the largest of a geom's
    offset, bounding radius and margin; None where slide, free or mocap bodies (other than the
    obstacles') leave it unbounded."""
    obstacle_bodies = {int(m.geom_bodyid[g]) for g in mine}
    obstacle_bodies |= {int(m.body_parentid[b]) for b in obstacle_bodies}  # (the bases)
    reach = 0.0
    for b in range(1, m.nbody):
        if b in obstacle_bodies:
            continue
        if m.body_mocapid[b] >= 0:
            return None
        reach += float(np.linalg.norm(m.body_pos[b]))
        for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
            if m.jnt_type[j] not in _TURNING:
                return None
            reach += 2.0 * float(np.linalg.norm(m.jnt_pos[j]))
    others = [g for g in range(m.ngeom) if not ours[g]]
    return reach + max(
        (np.linalg.norm(m.geom_pos[g]) + m.geom_rbound[g] + m.geom_margin[g] for g in others),
        default=0.0,
    )
