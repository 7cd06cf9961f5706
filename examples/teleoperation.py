"""Drive the tool tip online from a signal, as a teleoperation device would.

Each tick the user's code gives the tool tip's reference (position and velocity) with
``Controller.set_reference``, in place of the trajectory in the scenario file (until
``Controller.reset``); the rest of the stack (the RCM above the tip, the posture below) and the
file's collision on link 3 at 3-4 s run as the file says. The "hand" here is a script: it
pushes the tool 4 cm along its shaft through the trocar over 2 s, then sways it 5 mm to one
side of the shaft and back, once every 2 s. Every half second it prints the hand's reference,
the plant's tool tip, the error between them and the RCM distance D.

    python examples/teleoperation.py                   # configs/paper_improved.yaml, 5 s
    python examples/teleoperation.py --duration 0.5
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

import hqp
from hqp.sim.mujoco_plant import MujocoPlant
from hqp.sim.plant import Measurement
from hqp.sim.run import segment_distance

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "paper_improved.yaml"
DEPTH, INSERTION, SWAY, PERIOD = 0.04, 2.0, 0.005, 2.0  # [m], [s], [m], [s]


def hand(t: float, start: np.ndarray, shaft: np.ndarray, side: np.ndarray):
    """The device's tip position [m] and velocity [m/s] at t [s], starting and ending at rest."""
    s, w, after = min(t / INSERTION, 1.0), 2 * math.pi / PERIOD, max(t - INSERTION, 0.0)
    depth = DEPTH * (1 - math.cos(math.pi * s)) / 2
    depth_rate = DEPTH * math.pi / (2 * INSERTION) * math.sin(math.pi * s)
    sway, sway_rate = SWAY * (1 - math.cos(w * after)) / 2, SWAY * w / 2 * math.sin(w * after)
    return start + depth * shaft + sway * side, depth_rate * shaft + sway_rate * side


def mm(x: np.ndarray) -> str:
    return " ".join(f"{1e3 * v:7.2f}" for v in x)


def main(duration: float) -> None:
    scenario = hqp.load_scenario(CONFIG)
    robot = hqp.build_robot(scenario.robot)
    controller = hqp.build_controller(scenario, robot=robot)
    plant = MujocoPlant(scenario, robot)
    plant.reset(*hqp.initial_state(scenario))
    n, trocar = robot.nq, np.array(scenario.scene.trocar)
    period = scenario.simulation.control_period
    ticks, every = round(duration / period), round(0.5 / period)
    reading = Measurement(0.0, np.zeros(n), np.zeros(n), np.zeros(n), np.zeros((2, 3)))
    plant.read(reading)
    flange, start = reading.points.copy()  # the device takes over where the tip is at q0
    shaft = (start - flange) / np.linalg.norm(start - flange)
    side = np.cross(shaft, [0.0, 0.0, 1.0])  # horizontal, across the shaft
    side /= np.linalg.norm(side)
    applied = np.zeros(n)  # the torque the drives held over the last period (the observer's)
    print("   t [s]   reference [mm]           tip [mm]                 error [mm]  D [mm]")
    for k in range(ticks):
        plant.read(reading)
        x_d, v_d = hand(reading.t, start, shaft, side)
        controller.set_reference("tool_tip", x_d, v_d)  # this tick's command from the device
        out = controller.compute(reading.t, reading.q, reading.qdot, reading.tau_ext, applied)
        plant.apply(out.tau_c)
        plant.advance()
        applied = out.tau_c
        if k % every == 0 or k == ticks - 1:
            tip, D = reading.points[1], segment_distance(trocar, *reading.points)
            error = 1e3 * np.linalg.norm(x_d - tip)
            print(f"{reading.t:8.3f}  {mm(x_d)}  {mm(tip)}  {error:9.3f}  {1e3 * D:6.3f}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=5.0, help="simulated time [s]")
    main(parser.parse_args().duration)
