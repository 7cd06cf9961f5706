"""The scenario's robot for a robot's own software: an MJCF for a simulator of the robot's
network protocol, and a URDF of the arm's links for the client library's dynamic model.

Both are written from the scenario's robot (``hqp.config.build.build_robot``), so the three
models of one run agree by construction: the controller's (Pinocchio), the simulator's (the
MJCF: the same links, tool and payload, with the plant's rotor armature, viscous and dry
joint friction) and the client library's (the URDF: the links alone, in the base frame, with
no armature and no payload; the payload reaches it through the robot's load setting, as on a
real arm). ``tests/test_franka_export.py`` holds the URDF's model to the controller's.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

from hqp.config.scenario import Scenario
from hqp.robots import RobotDescription, load_robot
from hqp.robots.contract import FLANGE_SITE
from hqp.sim.mujoco_plant import plant_coulomb_friction, plant_joint_damping

__all__ = ["PANDA_ACCELERATION_LIMITS", "arm_urdf", "simulator_mjcf"]

#: [rad/s²] the Panda's joint acceleration limits (Franka's FCI documentation, "Limits for
#: Panda"): libfranka reads a deceleration limit per joint from the URDF it is sent (its
#: position-based velocity limits, used by its rate limiters of motion generators, not by
#: torque control)
PANDA_ACCELERATION_LIMITS = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)


def simulator_mjcf(scenario: Scenario, robot: RobotDescription) -> str:
    """The MJCF of ``robot`` (the scenario's, with its tool, payload and armature) with the
    plant's joint friction written on its joints: viscous (``robot.joint_damping``) and dry
    (``simulation.plant.coulomb_friction``), as plain scalars any MuJoCo 3 or 4 reads."""
    root = ET.fromstring(robot.mjcf_xml)
    damping = plant_joint_damping(scenario, robot)
    friction = plant_coulomb_friction(scenario, robot)
    by_name = {j.get("name"): j for j in root.iter("joint")}
    for name, b, f, a in zip(robot.joint_names, damping, friction, robot.armature, strict=True):
        joint = by_name[name]
        joint.set("damping", repr(float(b)))
        joint.set("frictionloss", repr(float(f)))
        joint.set("armature", repr(float(a)))
    return ET.tostring(root, encoding="unicode")


def arm_urdf(
    robot: RobotDescription, deceleration: tuple[float, ...] = PANDA_ACCELERATION_LIMITS
) -> str:
    """A URDF of ``robot``'s arm in its base frame, as libfranka reads one: links ``link0`` ..
    ``link7`` with the model's inertias, revolute joints ``joint1`` .. ``joint7`` with its
    ranges, velocity and torque limits and a ``position_based_velocity_limits`` element (the
    ``deceleration`` limit [rad/s²] per joint, no velocity offset), and the flange as the
    fixed ``link8``; no tool, payload or armature."""
    bare = load_robot(robot.source, tool_length=robot.tool_length, armature=0.0)
    model = bare.pin_model
    root = ET.Element("robot", {"name": robot.name})
    ET.SubElement(root, "link", {"name": "link0"})
    for j in range(1, model.njoints):
        link = ET.SubElement(root, "link", {"name": f"link{j}"})
        _inertial(link, model.inertias[j])
        joint = ET.SubElement(root, "joint", {"name": f"joint{j}", "type": "revolute"})
        _origin(joint, model.jointPlacements[j])
        ET.SubElement(joint, "parent", {"link": f"link{model.parents[j]}"})
        ET.SubElement(joint, "child", {"link": f"link{j}"})
        ET.SubElement(joint, "axis", {"xyz": _fmt(_axis(model, j))})
        ET.SubElement(joint, "limit", {
            "lower": repr(float(model.lowerPositionLimit[j - 1])),
            "upper": repr(float(model.upperPositionLimit[j - 1])),
            "velocity": repr(float(model.velocityLimit[j - 1])),
            "effort": repr(float(model.effortLimit[j - 1])),
        })  # fmt: skip
        ET.SubElement(joint, "position_based_velocity_limits", {
            "deceleration_limit": repr(float(deceleration[j - 1])), "velocity_offset": "0.0"
        })  # fmt: skip
    flange = model.frames[model.getFrameId(FLANGE_SITE)]
    last = model.njoints
    ET.SubElement(root, "link", {"name": f"link{last}"})
    joint = ET.SubElement(root, "joint", {"name": f"joint{last}", "type": "fixed"})
    _origin(joint, flange.placement)
    ET.SubElement(joint, "parent", {"link": f"link{flange.parentJoint}"})
    ET.SubElement(joint, "child", {"link": f"link{last}"})
    ET.indent(root)
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _axis(model: pin.Model, j: int) -> np.ndarray:
    """The rotation axis of joint j in its own frame (a revolute joint of any of Pinocchio's
    kinds: its motion subspace's angular part)."""
    data = model.createData()
    q = pin.neutral(model)
    pin.computeJointJacobians(model, data, q)
    S = pin.getJointJacobian(model, data, j, pin.LOCAL)[3:, j - 1]
    return S / np.linalg.norm(S)


def _inertial(link: ET.Element, inertia: pin.Inertia) -> None:
    """URDF's <inertial>: mass, the centre of mass and the inertia about it, in the link's
    frame."""
    element = ET.SubElement(link, "inertial")
    ET.SubElement(element, "origin", {"xyz": _fmt(inertia.lever), "rpy": "0 0 0"})
    ET.SubElement(element, "mass", {"value": repr(float(inertia.mass))})
    I = inertia.inertia
    ET.SubElement(element, "inertia", {
        "ixx": repr(float(I[0, 0])), "ixy": repr(float(I[0, 1])), "ixz": repr(float(I[0, 2])),
        "iyy": repr(float(I[1, 1])), "iyz": repr(float(I[1, 2])), "izz": repr(float(I[2, 2])),
    })  # fmt: skip


def _origin(element: ET.Element, placement: pin.SE3) -> None:
    rpy = pin.rpy.matrixToRpy(placement.rotation)
    ET.SubElement(element, "origin", {"xyz": _fmt(placement.translation), "rpy": _fmt(rpy)})


def _fmt(values) -> str:
    return " ".join(repr(float(v)) for v in values)
