"""Write a new task type in a few lines, put it in a stack and run it.

``ElbowHeight`` holds a frame of the arm (the elbow, ``link_4``) a few centimetres above where it
starts. A task is its kinematics and its reference: the base class ``hqp.tasks.Task`` owns the
impedance law; ``Config`` is the schema of its YAML entry; an entry in ``TASK_TYPES`` registers
it (as ``tasks/__init__.py`` lists the project's). The stack is paper_improved.yaml's with the
task above the posture. It has no C++ twin, so the stack runs in Python (one line on stderr).

    python examples/custom_task.py --duration 0.5                 # (default 3 s)
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Literal

import numpy as np
import yaml

import hqp
from hqp.tasks import TASK_TYPES
from hqp.tasks.base import Problem, Target, Task, TaskConfig, frame_problems

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "paper_improved.yaml"
#: the new task's entry in the stack, as a scenario file writes it (YAML)
ENTRY = "{name: elbow, type: elbow_height, raise_by: 0.03, stiffness: 200.0, damping: 40.0}"


class ElbowHeightConfig(TaskConfig):  # strict, as every entry: unknown keys are errors
    type: Literal["elbow_height"]
    frame: str = "link_4"
    raise_by: float  # [m] above the frame's height at q0
    stiffness: float  # [N/m]
    damping: float  # [N s/m]


class ElbowHeight(Task):
    Config = ElbowHeightConfig
    python_only = "has no C++ twin (it is the example's own)"  # (the notice's reason)

    def __init__(self, config: ElbowHeightConfig, initial) -> None:
        super().__init__(config, initial)  # ``initial``: the state at q0
        self.frame, self.frames = config.frame, (config.frame,)  # (the frames it reads)
        self.quantity = f"{config.frame}.height"  # (what t is, for the log)
        self.K, self.D = config.stiffness, config.damping
        height = initial.frame_position(config.frame)[2] + config.raise_by
        self._target = Target(np.array([height]), np.zeros(1))

    @classmethod
    def check(cls, config: ElbowHeightConfig, robot) -> list[Problem]:  # when a file loads
        return frame_problems(config.frame, robot)

    @property
    def dim(self) -> int:
        return 1

    def kinematics(self, state):  # (t, J): the frame's height and its row of the Jacobian
        return state.frame_position(self.frame)[2:3], state.frame_jacobian(self.frame)[2:3]

    def target(self, state, t: float) -> Target:  # (t_d, dt_d): held
        return self._target


# registered before the first scenario loads: the stack's schema is built from TASK_TYPES when
# hqp.config is first imported (by hqp.load_scenario, hqp.parse_scenario or hqp.sim.run)
TASK_TYPES["elbow_height"] = ElbowHeight


def main(duration: float) -> None:
    from hqp.sim.run import simulate  # (imports hqp.config: after the registration)

    data = yaml.safe_load(CONFIG.read_text())
    data["controller"]["stack"].insert(2, yaml.safe_load(ENTRY))  # rcm > tip > elbow > posture
    scenario = hqp.parse_scenario(data, "paper_improved + elbow", CONFIG.parent)
    result = simulate(scenario, duration=duration)
    s, z, z_d = result.summary, result.log["value_elbow"], result.log["reference_elbow"]
    print(f"{' > '.join(result.task_names)}: {result.stop_reason}, the tick in {s['backend']}")
    print(f"elbow {z[0, 0]:.4f} m -> {z[-1, 0]:.4f} m (asked {z_d[-1, 0]:.4f} m), D max "
          f"{1e3 * s['rcm_distance_max_m']:.3f} mm, tip error max "
          f"{1e3 * s['tooltip_error_max_m']:.3f} mm")  # fmt: skip


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3.0, help="simulated time [s]")
    main(parser.parse_args().duration)
