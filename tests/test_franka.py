"""The Franka link without an arm: the models it exports, its plant's cycle (against a fake of
pylibfranka's ActiveControl), the checks before motion. tests/test_franka_sim.py drives
franka-sim through the real client."""

from __future__ import annotations

import math
import socket
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from hqp.arms.drive import arm_scenario
from hqp.arms.export import arm_urdf, simulator_mjcf
from hqp.arms.franka_plant import RATE_LIMIT, FrankaPlant
from hqp.arms.preflight import check_model, check_robot, reach, refuse_start
from hqp.config.build import build_controller, build_robot, initial_state
from hqp.config.scenario import load_scenario
from hqp.core.errors import ArmError, ConfigError
from hqp.model.state import FLANGE, TOOL_TIP
from hqp.sim.run import run_plant

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "panda_franka.yaml"


@pytest.fixture(scope="module")
def setup():
    scenario = arm_scenario(load_scenario(CONFIG))
    robot = build_robot(scenario.robot)
    return scenario, robot


def _symmetric(M: np.ndarray) -> np.ndarray:
    return np.triu(M) + np.triu(M, 1).T


def _payload_inertia(robot) -> pin.Inertia:
    p = robot.payload
    return pin.Inertia(p.mass, np.array(p.com), np.eye(3) * p.inertia)


def test_the_urdf_is_the_arm_without_armature_and_with_the_payload_added_at_the_flange(setup):
    """libfranka's model of the arm (the URDF, plus the load at the flange, as libfranka adds
    it) is the controller's less its rotor armature, at random postures: M, g and C q̇."""
    _, robot = setup
    urdf = pin.buildModelFromXML(arm_urdf(robot))
    flange = urdf.frames[urdf.getFrameId("link8")].placement
    urdf.appendBodyToJoint(urdf.njoints - 1, _payload_inertia(robot), flange)
    ours = robot.pin_model
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(robot.q_lower, robot.q_upper)
        v = rng.uniform(-1, 1, robot.nq)
        a, b = urdf.createData(), ours.createData()
        M_urdf = _symmetric(pin.crba(urdf, a, q))
        M_ours = _symmetric(pin.crba(ours, b, q)) - np.diag(robot.armature)
        np.testing.assert_allclose(M_urdf, M_ours, atol=1e-12)
        np.testing.assert_allclose(pin.rnea(urdf, a, q, v, 0 * v), pin.rnea(ours, b, q, v, 0 * v),
                                   atol=1e-11)  # fmt: skip
    limits = [j.find("limit").attrib for j in ET.fromstring(arm_urdf(robot)).iter("joint")
              if j.get("type") == "revolute"]  # fmt: skip
    assert [float(x["effort"]) for x in limits] == list(robot.torque_limits)


def test_the_simulator_mjcf_has_the_plants_friction_and_the_controllers_dynamics(setup):
    """The MJCF franka-sim is given: the scenario's armature, viscous and dry friction on its
    joints, and MuJoCo's M of it equals the controller's (Pinocchio's) at random postures."""
    scenario, robot = setup
    model = mujoco.MjModel.from_xml_string(simulator_mjcf(scenario, robot))
    dofs = [model.joint(name).dofadr[0] for name in robot.joint_names]
    np.testing.assert_array_equal(model.dof_armature[dofs], robot.armature)
    np.testing.assert_array_equal(model.dof_frictionloss[dofs], [0.2] * 7)
    np.testing.assert_array_equal(model.dof_damping[dofs], [0.5] * 7)
    data, ours = mujoco.MjData(model), robot.pin_model
    for q in np.random.default_rng(4).uniform(robot.q_lower, robot.q_upper, (10, robot.nq)):
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        M = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, M)
        np.testing.assert_allclose(M, _symmetric(pin.crba(ours, ours.createData(), q)), atol=1e-9)


class _Time:
    def __init__(self, t: float) -> None:
        self.t = t

    def to_sec(self) -> float:
        return self.t


class _State:
    def __init__(self, q, t: float) -> None:
        self.q, self.dq, self.time = list(q), [0.0] * len(q), _Time(t)
        self.tau_ext_hat_filtered = [0.0] * len(q)
        self.control_command_success_rate = 1.0


class _Torques:
    def __init__(self, values) -> None:
        self.tau_J, self.motion_finished = list(values), False


class FakeControl:
    """pylibfranka's ActiveControl at a posture that does not move: readOnce gives the state,
    writeOnce keeps the commands; ``fail_at``: the cycle whose read raises libfranka's error,
    ``nan_at``: the cycle whose state is not finite."""

    def __init__(self, q, fail_at: int | None = None, nan_at: int | None = None) -> None:
        self.q, self.k, self.sent = np.array(q, float), 0, []
        self.fail_at, self.nan_at = fail_at, nan_at

    def readOnce(self):
        self.k += 1
        if self.k == self.fail_at:
            raise RuntimeError('libfranka: Move command aborted: motion aborted by reflex! '
                               '["joint_velocity_violation"]')  # fmt: skip
        q = self.q.copy()
        if self.k == self.nan_at:
            q[2] = np.nan
        return _State(q, 100.0 + 1e-3 * self.k), None

    def writeOnce(self, command) -> None:
        self.sent.append(command)


def _plant(setup, control, ticks=50):
    scenario, robot = setup
    controller = build_controller(scenario, robot=robot)
    model = controller.state.model
    frames = (model.getFrameId(FLANGE), model.getFrameId(TOOL_TIP))
    return controller, FrankaPlant(control, _Torques, model, frames, robot.torque_limits, ticks)


def test_the_plant_sends_tau_c_less_gravity_rate_limited_and_logs_what_the_joints_hold(setup):
    """τ_c − g within the limits and 0.99 N m a cycle of the last command; the torque held over
    a period (logged, and what the observer integrates) is the command sent a cycle before."""
    scenario, robot = setup
    q0, _ = initial_state(scenario)
    q0[1] += math.radians(0.5)  # (the tip 4 mm off its reference: a torque the limit shapes)
    control = FakeControl(q0)
    controller, plant = _plant(setup, control)
    result = run_plant(plant, controller, scenario, robot, duration=0.05)
    assert result.stop_reason == "completed" and plant.cycles == 50
    sent = np.array([c.tau_J for c in control.sent[:50]])
    g = pin.computeGeneralizedGravity(plant.model, plant.model.createData(), q0)
    wanted = np.clip(result.log["tau_c"] - g, -robot.torque_limits, robot.torque_limits)
    expected, last, limited = [], np.zeros(7), 0
    for w in wanted:  # (each change within RATE_LIMIT of the last command)
        last = np.clip(w, last - RATE_LIMIT, last + RATE_LIMIT)
        expected.append(last)
        limited += not np.array_equal(last, w)
    np.testing.assert_allclose(sent, expected, rtol=0, atol=1e-12)
    assert plant.limited == limited and 0 < limited < 50  # (from zero torque: it binds at first)
    before = np.vstack([np.zeros(7), sent[:-1]])  # (a command acts from the next cycle on)
    np.testing.assert_allclose(result.log["tau_applied"], before + g, rtol=0, atol=1e-12)
    np.testing.assert_allclose(result.log["t"], 1e-3 * np.arange(50), atol=1e-9)  # robot time
    assert control.sent[-1].motion_finished  # (close ended the motion)


@pytest.mark.parametrize(
    ("fault", "words"),
    [({"fail_at": 21}, 'motion aborted by reflex! ["joint_velocity_violation"]'),
     ({"nan_at": 21}, "the arm sent a non-finite joint state")],
)  # fmt: skip
def test_a_reflex_or_a_non_finite_state_stops_the_run_with_one_line(setup, fault, words):
    scenario, robot = setup
    q0, _ = initial_state(scenario)
    control = FakeControl(q0, **fault)
    controller, plant = _plant(setup, control)
    result = run_plant(plant, controller, scenario, robot, duration=0.05)
    assert result.stop_reason == f"stopped at t = 0.020 s: {words}" or (
        words.startswith("motion") and result.stop_reason.endswith(words)
    )
    assert "\n" not in result.stop_reason and not result.stable
    assert result.summary["franka_error"].endswith(words) and len(result.log["t"]) == 20
    if "nan_at" in fault:  # (still connected: the motion is ended, its torque held)
        assert control.sent[-1].motion_finished
        np.testing.assert_array_equal(control.sent[-1].tau_J, control.sent[-2].tau_J)


def test_a_reflex_at_the_first_reading_stops_with_one_line_and_no_compute_times(setup):
    """No command was sent: the run's log is empty and its summary says so (no statistics)."""
    scenario, robot = setup
    q0, _ = initial_state(scenario)
    controller, plant = _plant(setup, FakeControl(q0, fail_at=1))
    result = run_plant(plant, controller, scenario, robot, duration=0.05)
    assert result.stop_reason.startswith("stopped at t = 0.000 s: libfranka: Move command")
    assert len(result.log["t"]) == 0 and result.summary["franka_cycles"] == 0
    assert result.summary["franka_compute_us"] is None


def test_the_checks_before_motion_refuse_in_one_line(setup):
    scenario, robot = setup
    with pytest.raises(ArmError, match=r"^the scenario's robot is 'iiwa7', but the arm at h "):
        check_robot("iiwa7", "h")
    check_robot("panda", "h")
    q0, _ = initial_state(scenario)
    off = q0.copy()
    off[3] += math.radians(5.0)
    with pytest.raises(ArmError, match=r"5\.0 deg from the scenario's start posture at joint4"):
        refuse_start(off, q0, robot.joint_names, math.radians(2.0))
    refuse_start(q0 + math.radians(1.0), q0, robot.joint_names, math.radians(2.0))
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(ArmError, match=r"^127\.0\.0\.1 refused the connection on port \d+: "):
        reach("127.0.0.1", port=port)
    with pytest.raises(ArmError, match=r"^(192\.0\.2\.1 (did not answer|refused)|cannot reach)"):
        reach("192.0.2.1", timeout=0.2)  # (TEST-NET-1: routed nowhere; a network may refuse)
    with pytest.raises(ConfigError, match="a Franka runs its torque control at 1 kHz"):
        sim = scenario.simulation.model_copy(update={"control_period": 0.002})
        arm_scenario(scenario.model_copy(update={"simulation": sim}))


class _LibModel:
    """libfranka's Model of a URDF (Pinocchio's, with the load at the flange)."""

    def __init__(self, robot, mass: float) -> None:
        self.model = pin.buildModelFromXML(arm_urdf(robot))
        inertia = _payload_inertia(robot)
        flange = self.model.frames[self.model.getFrameId("link8")].placement
        self.model.appendBodyToJoint(self.model.njoints - 1, pin.Inertia(
            mass, inertia.lever, inertia.inertia * mass / robot.payload.mass), flange)  # fmt: skip

    def mass(self, state):
        M = _symmetric(pin.crba(self.model, self.model.createData(), np.array(state.q)))
        return M.flatten(order="F").tolist()

    def coriolis(self, state):
        q, v = np.array(state.q), np.array(state.dq)
        data = self.model.createData()
        return (pin.rnea(self.model, data, q, v, 0 * v)
                - pin.computeGeneralizedGravity(self.model, data, q)).tolist()  # fmt: skip

    def gravity(self, state):
        return [0.0] * 7  # (as franka-sim: no gravity sent)


def test_the_model_check_holds_the_controller_to_libfrankas_model(setup):
    scenario, robot = setup
    q0, _ = initial_state(scenario)
    model = build_controller(scenario, robot=robot).state.model
    check = check_model(_LibModel(robot, 1.0), _State(q0, 0.0), model, robot.armature, 0.05)
    assert check.passed and check.mass < 1e-12 and check.coriolis < 1e-12 and check.gravity is None
    with pytest.raises(ArmError, match=r"^the controller's model is not the arm's .*mass matrix"):
        check_model(_LibModel(robot, 4.0), _State(q0, 0.0), model, robot.armature, 0.05)


class MassArm(FakeControl):
    """An arm of decoupled joints (q̈ = τ / I, ``inertia`` I [kg m²] per joint, unit by
    default), gravity compensated by the robot, integrated over each 1 ms cycle; ``stuck``: a
    joint that does not move."""

    def __init__(self, q, stuck: int | None = None, inertia=1.0) -> None:
        super().__init__(q)
        self.v, self.stuck, self.fastest = np.zeros_like(self.q), stuck, 0.0
        self.inertia = np.broadcast_to(np.asarray(inertia, float), self.q.shape)

    def readOnce(self):
        state, _ = super().readOnce()
        state.dq = self.v.tolist()
        return state, None

    def writeOnce(self, command) -> None:
        super().writeOnce(command)
        self.v += 1e-3 * np.array(command.tau_J) / self.inertia
        if self.stuck is not None:
            self.v[self.stuck] = 0.0
        self.q += 1e-3 * self.v
        self.fastest = max(self.fastest, float(np.abs(self.v).max()))


def test_the_motion_to_the_start_arrives_at_the_stated_speed_and_checks_the_hand_over(setup):
    from hqp.arms.approach import Approach, approach

    scenario, _ = setup
    q0, _ = initial_state(scenario)
    start = q0 + np.radians([5.0, -3.0, 2.0, 4.0, -2.0, 3.0, 1.0])
    arm = MassArm(start)
    _, plant = _plant(setup, arm)
    settings = Approach(speed=math.radians(10.0))
    handover = approach(plant, q0, settings, lambda q: 0.0)
    assert handover.duration == pytest.approx(1.875 * 5.0 / 10.0 + settings.hold, abs=2e-3)
    assert handover.joint_error <= settings.joint_tolerance
    assert math.radians(9.0) < arm.fastest < math.radians(11.0)  # (the PD lags a little)
    speeds = np.abs(np.diff(np.array([c.tau_J for c in arm.sent]), axis=0))
    assert speeds.max() <= RATE_LIMIT + 1e-12  # (the commands' own rate limit)
    stuck = MassArm(start, stuck=3)
    _, plant = _plant(setup, stuck)
    with pytest.raises(ArmError, match=r"^the hand-over is refused: .* 4\.000 deg from it"):
        approach(plant, q0, settings, lambda q: 0.0)


def test_ctrl_c_brings_the_arm_to_rest_and_ends_the_motion(setup):
    """An interrupt mid-run: the run ends "interrupted", then the joints are damped to rest and
    the motion is ended, every command within the rate limit of the one before."""
    scenario, robot = setup
    q0, _ = initial_state(scenario)
    arm = MassArm(q0, inertia=[1.7, 2.9, 1.6, 1.2, 0.25, 0.27, 0.2])  # (the Panda's, about)
    arm.v[:] = np.radians([6.0, -4.0, 5.0, 3.0, -6.0, 4.0, 8.0])  # (moving when interrupted)
    controller, plant = _plant(setup, arm, ticks=100)
    compute, ticks = controller.compute, []

    def interrupted(t, *args):
        ticks.append(t)
        if len(ticks) > 20:  # (tick 20)
            raise KeyboardInterrupt
        return compute(t, *args)

    controller.compute = interrupted
    result = run_plant(plant, controller, scenario, robot, duration=0.1)
    assert result.stop_reason == "interrupted at t = 0.020 s" and result.interrupted
    assert arm.sent[-1].motion_finished and plant.error is None
    assert np.abs(arm.v).max() < plant.stop_settings.rest_speed
    commands = np.array([c.tau_J for c in arm.sent])
    assert np.abs(np.diff(commands, axis=0)).max() <= RATE_LIMIT + 1e-12
    np.testing.assert_array_equal(commands[-1], 0.0)  # (the damping ramped down to nothing)


def test_without_pylibfranka_hqp_drive_says_so_in_one_line(monkeypatch, capsys):
    from hqp.apps.cli import main

    monkeypatch.setitem(sys.modules, "pylibfranka", None)  # (an import of it fails)
    assert main(["drive", str(CONFIG), "--host", "127.0.0.1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == ('hqp drive: pylibfranka is not installed: pip install -e ".[franka]" '
                   "(Franka's client library)")  # fmt: skip
