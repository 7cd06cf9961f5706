"""Task types of the stack. A new task is one module here plus one line in ``TASK_TYPES``."""

from .base import Task, TaskConfig, TaskTerm
from .cartesian_impedance import CartesianImpedance
from .fixtures import InequalityTask, PlaneFixture, RcmTolerance, SphereFixture
from .joint_compliance import JointCompliance
from .joint_limit_avoidance import JointLimitAvoidance
from .rcm import Rcm
from .redundancy import Redundancy
from .tool_roll import ToolRoll

#: YAML ``type:`` name → task class (its ``Config`` is the schema of that entry).
TASK_TYPES: dict[str, type[Task]] = {
    "cartesian_impedance": CartesianImpedance,
    "rcm": Rcm,
    "joint_compliance": JointCompliance,
    "joint_limit_avoidance": JointLimitAvoidance,
    "plane_fixture": PlaneFixture,
    "sphere_fixture": SphereFixture,
    "rcm_tolerance": RcmTolerance,
    "tool_roll": ToolRoll,
    "redundancy": Redundancy,
}

__all__ = [
    "TASK_TYPES",
    "CartesianImpedance",
    "InequalityTask",
    "JointCompliance",
    "JointLimitAvoidance",
    "PlaneFixture",
    "Rcm",
    "RcmTolerance",
    "Redundancy",
    "SphereFixture",
    "Task",
    "TaskConfig",
    "TaskTerm",
    "ToolRoll",
]
