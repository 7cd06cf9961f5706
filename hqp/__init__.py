"""hqp: strict task hierarchies for torque-controlled surgical robot arms.

The Python API is as small as the CLI::

    import hqp
    scenario = hqp.load_scenario("configs/paper.yaml")
    controller = hqp.build_controller(scenario)            # or solver="cascade_qp"
    tau_c = controller(t, q, qdot)                           # joint torque [N m]
    controller.errors()                                      # each task's error t_d − t

The names below are imported on first use, so that ``import hqp.projector`` (or ``import
tasks``) loads neither the configuration, the robot loader nor MuJoCo.
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: public name → the module that defines it
_EXPORTS = {
    "build_controller": "hqp.build",
    "build_robot": "hqp.config",
    "initial_state": "hqp.build",
    "Scenario": "hqp.config",
    "load_scenario": "hqp.config",
    "parse_scenario": "hqp.config",
    "Controller": "hqp.controller",
    "ControlOutput": "hqp.controller",
    "SOLVERS": "hqp.solver",
    "LevelStatus": "hqp.solver",
    "Solution": "hqp.solver",
    "ConfigError": "hqp.errors",
    "ControllerError": "hqp.errors",
    "HqpError": "hqp.errors",
    "MeasurementError": "hqp.errors",
    "OutputError": "hqp.errors",
    "SolverError": "hqp.errors",
    "StateError": "hqp.errors",
    "TaskError": "hqp.errors",
}

__all__ = [
    "SOLVERS",
    "ConfigError",
    "ControlOutput",
    "Controller",
    "ControllerError",
    "HqpError",
    "LevelStatus",
    "MeasurementError",
    "OutputError",
    "Scenario",
    "Solution",
    "SolverError",
    "StateError",
    "TaskError",
    "build_controller",
    "build_robot",
    "initial_state",
    "load_scenario",
    "parse_scenario",
]

if TYPE_CHECKING:
    from .build import build_controller, initial_state
    from .config import Scenario, build_robot, load_scenario, parse_scenario
    from .controller import Controller, ControlOutput
    from .errors import (
        ConfigError,
        ControllerError,
        HqpError,
        MeasurementError,
        OutputError,
        SolverError,
        StateError,
        TaskError,
    )
    from .solver import SOLVERS, LevelStatus, Solution


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        if importlib.util.find_spec(f"hqp.{name}") is not None:  # a submodule: hqp.build, ...
            return importlib.import_module(f"hqp.{name}")
        raise AttributeError(f"module 'hqp' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])
