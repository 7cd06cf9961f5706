"""Build a controller from a scenario file and step it against the MuJoCo plant by hand.

This is the loop that ``hqp run`` runs (``hqp.sim.run.simulate``, which adds the log, the
fieldbus model and the divergence checks), written out: read the plant's state, compute the
torque, apply it, let one control period pass. At the end it prints the RCM distance D (the
distance of the tool's shaft from the trocar) and the tool tip's error to its reference.

    python examples/step_by_hand.py                                  # configs/paper.yaml, 2 s
    python examples/step_by_hand.py configs/panda_rcm.yaml --duration 0.5
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import hqp
from hqp.sim.mujoco_plant import MujocoPlant
from hqp.sim.plant import Measurement
from hqp.sim.run import segment_distance

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def main(config: Path, duration: float) -> None:
    scenario = hqp.load_scenario(config)
    robot = hqp.build_robot(scenario.robot)
    controller = hqp.build_controller(scenario, robot=robot)  # the file's solver and backend
    plant = MujocoPlant(scenario, robot)
    plant.reset(*hqp.initial_state(scenario))
    n, trocar = robot.nq, np.array(scenario.scene.trocar)
    tip = controller.task_names.index("tool_tip")  # the stack's tool-tip task
    # what the plant writes at each reading: t, q, q̇, τ_ext and the flange's and tip's positions
    reading = Measurement(0.0, np.zeros(n), np.zeros(n), np.zeros(n), np.zeros((2, 3)))
    applied = np.zeros(n)  # what the drives held over the last period (observer_torque: reported)
    D_max = error_max = 0.0
    for _ in range(round(duration / scenario.simulation.control_period)):
        plant.read(reading)  # 1. read: the plant's state at the start of the period
        # 2. compute: the torque for it (τ_ext and the applied torque: where the file needs them)
        out = controller.compute(reading.t, reading.q, reading.qdot, reading.tau_ext, applied)
        plant.apply(out.tau_c)  # 3. apply: the torque [N m], held over the period
        plant.advance()  # 4. advance: the period passes (MuJoCo steps)
        applied = out.tau_c
        flange, tool_tip = reading.points
        D = segment_distance(trocar, flange, tool_tip)  # the shaft is the flange-to-tip segment
        error = float(np.linalg.norm(out.terms[tip].reference - tool_tip))
        D_max, error_max = max(D_max, D), max(error_max, error)
    print(
        f"{scenario.name}: {controller.solver.name} ({controller.backend}), t = {reading.t:.3f} s"
    )
    print(f"RCM distance D:  {1e3 * D:.4f} mm (max {1e3 * D_max:.4f} mm)")
    print(f"tool tip error:  {1e3 * error:.4f} mm (max {1e3 * error_max:.4f} mm)")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config", nargs="?", type=Path, default=CONFIGS / "paper.yaml")
    parser.add_argument("--duration", type=float, default=2.0, help="simulated time [s]")
    args = parser.parse_args()
    main(args.config, args.duration)
