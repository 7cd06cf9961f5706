"""``hqp drive`` end to end against franka-sim: an independent implementation of the Franka's
network protocol (a MuJoCo server), driven through Franka's own client, pylibfranka.

franka-sim pins an older MuJoCo and NumPy than hqp's: it gets a virtual environment of its own
(``build/franka-sim-venv``, made once; ``HQP_FRANKA_SIM_PYTHON`` names a ready interpreter
instead). The server binds 127.0.0.1 only, runs under a timeout, enforces the robot's motion
and communication limits (a discontinuous torque or lost cycles end the motion, as on the
arm), and is stopped by its process id. libfranka's port is fixed: one server at a time.
Asserted: outcomes (every cycle ran, no error, the RCM, the tip, the joints), never timings.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hqp.apps.cli import main
from hqp.arms.export import arm_urdf, simulator_mjcf
from hqp.arms.preflight import FRANKA_PORT
from hqp.config.build import build_robot
from hqp.config.scenario import load_scenario

# slow, and real time: franka-sim runs the arm at 1 kHz against the wall clock, on port 1337,
# so these tests run alone, after the parallel ones (the README's test command)
pytestmark = [pytest.mark.slow, pytest.mark.realtime]

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "panda_franka.yaml"
SERVE = Path(__file__).resolve().parent / "franka_sim" / "serve.py"
#: the simulator's release these tests were written against (it pins MuJoCo 3.2, NumPy 1.26)
FRANKA_SIM = "franka-sim==1.1.7"
#: [s] the longest a server may live (the timeout it runs under)
SERVER_LIFETIME = 900


def _franka_sim_python() -> str:
    """An interpreter with franka-sim: ``HQP_FRANKA_SIM_PYTHON``, else build/franka-sim-venv
    (made here the first time, from the package index)."""
    given = os.environ.get("HQP_FRANKA_SIM_PYTHON")
    if given:
        return given
    venv = ROOT / "build" / "franka-sim-venv"
    python = venv / "bin" / "python"
    marker = venv / f"{FRANKA_SIM}.installed"
    if not marker.exists():
        subprocess.run([sys.executable, "-m", "venv", "--clear", str(venv)], check=True)
        subprocess.run([str(python), "-m", "pip", "install", "--quiet", FRANKA_SIM], check=True,
                       timeout=900)  # fmt: skip
        marker.write_text("")
    return str(python)


def _port_open(timeout: float = 0.2) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", FRANKA_PORT), timeout=timeout):
            return True
    except OSError:
        return False


class Server:
    """franka-sim on 127.0.0.1 (its own process group), started and stopped by its pid."""

    def __init__(self, python: str, folder: Path) -> None:
        self.python, self.folder, self.process = python, folder, None

    def start(self, protocol: int = 10) -> None:
        assert not _port_open(), f"port {FRANKA_PORT} is taken: another simulator or arm link"
        env = {**os.environ, "FRANKA_SIM_ENFORCE_MOTION_LIMITS": "1",
               "FRANKA_SIM_ENFORCE_COMM_CONSTRAINTS": "1"}  # fmt: skip
        log = open(self.folder / f"server_{protocol}.log", "w")
        self.process = subprocess.Popen(
            ["timeout", str(SERVER_LIFETIME), self.python, str(SERVE),
             str(self.folder / "sim.xml"), str(self.folder / "arm.urdf"), str(protocol)],
            stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True,
        )  # fmt: skip
        deadline = time.monotonic() + 120
        while not _port_open():
            if self.process.poll() is not None or time.monotonic() > deadline:
                self.stop()
                pytest.fail(f"franka-sim did not start: {(self.folder / log.name).read_text()}")
            time.sleep(0.2)

    def stop(self) -> None:
        if self.process is None:
            return
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGTERM)
            try:
                self.process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait()
        self.process = None


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    pytest.importorskip("pylibfranka") if os.environ.get("CI") != "true" else None
    import pylibfranka  # noqa: F401  (under CI=true its absence is a failure)

    folder = tmp_path_factory.mktemp("franka_sim")
    scenario = load_scenario(CONFIG)
    robot = build_robot(scenario.robot)
    (folder / "sim.xml").write_text(simulator_mjcf(scenario, robot))
    (folder / "arm.urdf").write_text(arm_urdf(robot))
    sim = Server(_franka_sim_python(), folder)
    sim.start()
    yield sim
    sim.stop()


def _drive(tmp_path: Path, *extra: str, config: Path = CONFIG) -> int:
    return main(["drive", str(config), "--host", "127.0.0.1", "--out", str(tmp_path),
                 "--no-figures", "--quiet", *extra])  # fmt: skip


def test_hqp_drive_runs_the_stack_on_franka_sim_three_times_over(server, tmp_path):
    """Insertion and a 2 cm lateral motion at depth, 10 s, after the motion to the start:
    every cycle ran, no libfranka error, D <= 0.5 mm and the tip within 2 mm (the measured q
    through the controller's model), every joint in its range and within its speed."""
    for run in range(3):
        out = tmp_path / f"run{run}"
        assert _drive(out, "--move-to-start") == 0
        summary = json.loads((out / "summary.json").read_text())
        assert summary["stop_reason"] == "completed" and summary["franka_error"] is None
        assert summary["franka_cycles"] == 10_000 == summary["ticks"]
        assert summary["rcm_distance_max_m"] <= 0.5e-3
        assert summary["tooltip_error_max_m"] <= 2e-3
        assert summary["joint_limit_excess_max_deg"] == 0.0
        assert summary["joint_velocity_ratio_max"] < 1.0
        assert summary["handover_rcm_distance_mm"] <= 0.5
        assert summary["model_check_mass_rel"] < 1e-6  # (the URDF is the controller's arm)


def test_a_scenario_of_another_robot_is_refused_in_one_line(server, tmp_path, capsys):
    assert _drive(tmp_path, config=ROOT / "configs" / "paper.yaml") == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "robot is 'iiwa7'" in err and "a Franka" in err


def test_an_arm_far_from_the_start_is_refused_unless_moved_there(server, tmp_path, capsys):
    """After a run the arm rests where the motion left it, or franka-sim's own start: either
    way away from the scenario's start posture by more than a degree in some joint."""
    assert _drive(tmp_path, "--start-tolerance-deg", "0.01") == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "from the scenario's start posture" in err


def test_another_protocol_version_and_a_closed_port_are_refused_in_one_line(server, tmp_path,
                                                                           capsys):  # fmt: skip
    server.stop()
    assert _drive(tmp_path) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "refused the connection on port 1337" in err
    server.start(protocol=5)
    try:
        assert _drive(tmp_path) == 2
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and "libfranka cannot connect to 127.0.0.1" in err
    finally:
        server.stop()
