"""hqp: strict task hierarchies for torque-controlled surgical robot arms.

The Python API is as small as the CLI::

    import hqp
    scenario = hqp.load_scenario("configs/paper.yaml")
    controller = hqp.build_controller(scenario)            # or solver="cascade_qp"
    tau_c = controller(t, q, qdot)                           # joint torque [N m]
    controller.errors()                                      # each task's error t_d − t

The names below are imported on first use, so that ``import hqp.solvers.projector`` (or ``import
tasks``) loads neither the configuration, the robot loader nor MuJoCo.
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: public name → the module that defines it
_EXPORTS = {
    "build_controller": "hqp.config.build",
    "build_robot": "hqp.config.scenario",
    "initial_state": "hqp.config.build",
    "Scenario": "hqp.config.scenario",
    "load_scenario": "hqp.config.scenario",
    "parse_scenario": "hqp.config.scenario",
    "Controller": "hqp.runtime.controller",
    "ControlOutput": "hqp.runtime.controller",
    "SOLVERS": "hqp.solvers.registry",
    "LevelStatus": "hqp.core.contract",
    "Solution": "hqp.core.contract",
    "ConfigError": "hqp.core.errors",
    "ControllerError": "hqp.core.errors",
    "HqpError": "hqp.core.errors",
    "MeasurementError": "hqp.core.errors",
    "OutputError": "hqp.core.errors",
    "SolverError": "hqp.core.errors",
    "StateError": "hqp.core.errors",
    "TaskError": "hqp.core.errors",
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
    from hqp.config.build import build_controller, initial_state
    from hqp.config.scenario import Scenario, build_robot, load_scenario, parse_scenario
    from hqp.core.contract import LevelStatus, Solution
    from hqp.core.errors import (
        ConfigError,
        ControllerError,
        HqpError,
        MeasurementError,
        OutputError,
        SolverError,
        StateError,
        TaskError,
    )
    from hqp.runtime.controller import Controller, ControlOutput
    from hqp.solvers.registry import SOLVERS


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        if (
            importlib.util.find_spec(f"hqp.{name}") is not None
        ):  # a submodule: hqp.config.build, ...
            return importlib.import_module(f"hqp.{name}")
        raise AttributeError(f"module 'hqp' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])
