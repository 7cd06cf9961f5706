"""hqp: strict task hierarchies for torque-controlled surgical robot arms.

The Python API is as small as the CLI::

    import hqp
    scenario = hqp.load_scenario("configs/paper.yaml")
    controller = hqp.build_controller(scenario)            # or solver="cascade_qp"
    tau_c = controller(t, q, qdot)                           # joint torque [N m]
    controller.errors()                                      # each task's error t_d − t
"""

from .build import build_controller, build_robot, initial_state
from .config import Scenario, load_scenario, parse_scenario
from .controller import SOLVERS, Controller, ControlOutput
from .errors import ConfigError, ControllerError, HqpError

__all__ = [
    "SOLVERS",
    "ConfigError",
    "ControlOutput",
    "Controller",
    "ControllerError",
    "HqpError",
    "Scenario",
    "build_controller",
    "build_robot",
    "initial_state",
    "load_scenario",
    "parse_scenario",
]
