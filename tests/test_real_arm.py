"""Real-arm conditions (``simulation.link``, ``simulation.plant``, ``robot.payload``): the
fieldbus delays and loses exactly what it says, Coulomb friction holds and slides with the set
magnitude, the payload is the same in both models and its error is the plant's alone, a
scenario with every new field at its default runs as before, bit for bit, and the improved
stacks keep D max within 0.5 mm and the tip within 2 mm under the condition they are tuned for."""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest
from conftest import CONFIGS, without_events

import hqp
from hqp.apps.cli import main as cli_main
from hqp.robots import PAYLOAD
from hqp.sim.link import (
    LOSS_CHUNK,
    burst_start_probability,
    lost_packets,
    max_packet_loss,
    mean_burst,
)
from hqp.sim.mujoco_plant import MujocoPlant
from hqp.sim.run import simulate

IMPROVED = CONFIGS / "paper_improved.yaml"
SHORT = 0.3  # [s]: before the collision (3 s), after the insertion has started
PAYLOAD_ENTRY = {"mass": 0.8, "com": [0.01, -0.02, 0.06]}


@pytest.fixture(scope="module")
def improved() -> hqp.Scenario:
    return hqp.load_scenario(IMPROVED)


@pytest.fixture(scope="module")
def bare(improved) -> hqp.Scenario:
    """paper_improved without its payload (the shipped file carries a 1 kg instrument)."""
    return _with(improved, robot={"payload": None})


def _with(scenario: hqp.Scenario, *, robot=None, **simulation) -> hqp.Scenario:
    """``scenario`` with entries of ``simulation`` (and ``robot``) replaced, validated."""
    data = scenario.model_dump()
    data["simulation"].update(simulation)
    data["robot"].update(robot or {})
    return hqp.parse_scenario(data, "real arm")


# -- the fieldbus: latency ------------------------------------------------------------------
def _recording_plant_steps(monkeypatch) -> list[np.ndarray]:
    """Copies of every torque ``MujocoPlant.apply`` is given, in order."""
    given: list[np.ndarray] = []
    original = MujocoPlant.apply

    def apply(self, tau_c):
        given.append(np.array(tau_c))
        original(self, tau_c)

    monkeypatch.setattr(MujocoPlant, "apply", apply)
    return given


@pytest.mark.parametrize("latency", [1, 3])
def test_a_delayed_command_acts_exactly_d_periods_late(improved, latency, monkeypatch):
    given = _recording_plant_steps(monkeypatch)
    run = simulate(_with(improved, link={"command_latency": latency}), duration=SHORT)
    assert run.stable, run.stop_reason
    tau_c, applied = run.log["tau_c"], run.log["tau_applied"]
    np.testing.assert_array_equal(np.array(given), applied)  # the log is what the plant got
    np.testing.assert_array_equal(applied[latency:], tau_c[:-latency])  # k + d, bit for bit
    np.testing.assert_array_equal(applied[:latency], np.repeat(tau_c[:1], latency, axis=0))
    assert np.abs(np.diff(tau_c, axis=0)).max() > 1e-3  # (the commands do change every tick)
    assert run.summary["command_latency_s"] == pytest.approx(latency * 1e-3)
    assert run.summary["packets_lost"] == 0


def test_without_latency_the_plant_gets_the_command_of_its_tick(improved, monkeypatch):
    given = _recording_plant_steps(monkeypatch)
    run = simulate(improved, duration=SHORT)
    np.testing.assert_array_equal(run.log["tau_applied"], run.log["tau_c"])
    np.testing.assert_array_equal(np.array(given), run.log["tau_c"])


@pytest.mark.parametrize("backend", ["compiled", "python"])
def test_a_measurement_latency_shifts_what_the_controller_saw(improved, backend):
    """The posture task's value is the q the controller received: the plant's of m ticks
    before (tick 0's over the first m), bit for bit."""
    m = 4
    scenario = _with(improved, link={"measurement_latency": m})
    controller = scenario.controller.model_copy(update={"backend": backend})
    run = simulate(scenario.model_copy(update={"controller": controller}), duration=SHORT)
    q, seen = run.log["q"], run.log["value_posture"]
    np.testing.assert_array_equal(seen[m:], q[:-m])
    np.testing.assert_array_equal(seen[:m], np.repeat(q[:1], m, axis=0))
    assert np.abs(q[m:] - q[:-m]).max() > 1e-6  # (the arm moves: the shift is visible)
    plain = simulate(improved, duration=SHORT)
    np.testing.assert_array_equal(plain.log["value_posture"], plain.log["q"])


# -- the fieldbus: lost packets ---------------------------------------------------------------
def test_a_lost_packet_holds_the_last_torque(improved, monkeypatch):
    link = {"command_latency": 2, "packet_loss": 0.2, "max_burst": 3, "seed": 5}
    given = _recording_plant_steps(monkeypatch)
    run = simulate(_with(improved, link=link), duration=SHORT)
    assert run.stable, run.stop_reason
    tau_c, applied = run.log["tau_c"], run.log["tau_applied"]
    np.testing.assert_array_equal(np.array(given), applied)
    lost = lost_packets(0.2, 3, 5, len(tau_c))
    assert run.summary["packets_lost"] == int(lost.sum()) > 20
    assert not lost[0]
    for k in range(1, len(tau_c)):
        if lost[k]:  # the drive keeps what it applied at the tick before
            np.testing.assert_array_equal(applied[k], applied[k - 1])
        else:  # the packet that arrives: tick k - 2's command
            np.testing.assert_array_equal(applied[k], tau_c[max(k - 2, 0)])
    held = [k for k in range(1, len(tau_c)) if lost[k]]
    assert any(np.any(applied[k] != tau_c[k - 2]) for k in held)  # (holding is not arriving)


def _runs(lost: np.ndarray) -> np.ndarray:
    """The lengths of the runs of consecutive lost ticks."""
    edges = np.diff(np.concatenate([[0], lost.astype(np.int8), [0]]))
    return np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)


@pytest.mark.parametrize(("loss", "max_burst"), [(0.01, 3), (0.01, 1), (0.2, 1), (0.3, 5)])
def test_the_long_run_lost_fraction_is_packet_loss(loss, max_burst):
    """Over N ticks the lost fraction is within 4 sigma of ``loss``: by the renewal-reward
    theorem a cycle (G delivered, then L lost) gives sigma^2 = Var((1 - f) L - f G) / (N E[C])
    = ((1 - f)^2 Var L + f^2 Var G) / (N E[C]), E[C] = 1/s + E[L], Var G = (1 - s)/s^2,
    Var L = (B^2 - 1)/12 (for 1 % in bursts of up to 3 over 10^6 ticks: sigma = 1.5e-4)."""
    ticks = 1_000_000
    lost = lost_packets(loss, max_burst, 0, ticks)
    s = burst_start_probability(loss, max_burst)
    cycle = 1.0 / s + mean_burst(max_burst)
    variance = (1 - loss) ** 2 * (max_burst**2 - 1) / 12 + loss**2 * (1 - s) / s**2
    sigma = math.sqrt(variance / (ticks * cycle))
    assert abs(lost.mean() - loss) <= 4 * sigma, (lost.mean(), loss, sigma)
    runs = _runs(lost)
    assert runs.max() <= max_burst  # bursts never exceed max_burst, nor merge
    shares = np.bincount(runs, minlength=max_burst + 1)[1:] / runs.size
    np.testing.assert_allclose(shares, 1.0 / max_burst, atol=0.05)  # uniform in 1 ... B


def test_the_losses_are_seeded_and_a_shorter_run_has_the_first_ones():
    a = lost_packets(0.05, 3, 11, 3 * LOSS_CHUNK * 40)
    np.testing.assert_array_equal(a, lost_packets(0.05, 3, 11, a.size))
    np.testing.assert_array_equal(lost_packets(0.05, 3, 11, 1234), a[:1234])
    assert not np.array_equal(lost_packets(0.05, 3, 12, a.size), a)
    assert not lost_packets(0.0, 3, 11, 100).any()


def test_the_largest_loss_is_a_burst_after_every_delivered_packet():
    assert max_packet_loss(1) == 0.5 and max_packet_loss(3) == pytest.approx(2 / 3)
    lost = lost_packets(max_packet_loss(3), 3, 0, 100_000)
    assert _runs(~lost).max() == 1  # one delivered packet between two bursts, every time


@pytest.mark.parametrize(
    ("link", "key", "words"),
    [
        ({"packet_loss": 1.0}, "simulation.link.packet_loss", "must be a fraction in [0, 1)"),
        ({"packet_loss": -0.01}, "simulation.link.packet_loss", "must be a fraction in [0, 1)"),
        ({"packet_loss": 0.6}, "simulation.link", "at most 0.5 (raise max_burst)"),
        ({"packet_loss": 0.7, "max_burst": 3}, "simulation.link", "at most 0.6667"),
        ({"command_latency": -1}, "simulation.link.command_latency", "greater than or equal"),
        ({"command_latency": 1.5}, "simulation.link.command_latency", "integer"),
        ({"max_burst": 0}, "simulation.link.max_burst", "greater than or equal to 1"),
        ({"latency": 1}, "simulation.link.latency", "unknown key"),
    ],
)
def test_a_bad_link_is_one_clear_message(improved, link, key, words):
    with pytest.raises(hqp.ConfigError) as info:
        _with(improved, link=link)
    (problem,) = info.value.problems
    assert problem[0] == key and words in problem[1], problem


# -- Coulomb friction -------------------------------------------------------------------------
FRICTION = [0.5, 1.0, 1.0, 1.0, 1.0, 1.0, 1.5]  # [N m] per joint


@pytest.fixture(scope="module")
def frictional(improved):
    """paper_improved's robot with dry friction only (no viscous friction, no gravity)."""
    scenario = _with(improved, robot={"joint_damping": 0.0}, plant={"coulomb_friction": FRICTION})
    plant = MujocoPlant(scenario, hqp.build_robot(scenario.robot))
    plant.model.opt.gravity[:] = 0.0
    return scenario, plant


def _creep(plant: MujocoPlant, joint: int, torque: float) -> float:
    """[rad/s] how fast MuJoCo's soft friction constraint lets a joint creep under ``torque``
    below its friction: v = R τ / b with the constraint's regulariser R = A (1 − d)/d (A: the
    approximate inverse inertia MuJoCo takes for the row, ``dof_invweight0``; d: the impedance,
    solimp's d0) and b = 2/(d τ_c) (τ_c: solref's time constant)."""
    m = plant.model
    dof = plant.dof_adr[joint]
    impedance, time_constant = m.dof_solimp[dof, 0], m.dof_solref[dof, 0]
    regulariser = m.dof_invweight0[dof] * (1.0 - impedance) / impedance
    return float(regulariser * torque / (2.0 / (impedance * time_constant)))


@pytest.mark.parametrize("joint", [0, 6])
def test_a_joint_sticks_below_its_coulomb_friction_and_breaks_away_above(frictional, joint):
    """A torque ramped at 0.5 N m/s on one joint. Up to 0.95 of the friction the joint only
    creeps, as MuJoCo's soft friction constraint allows (``_creep``: at most 1.4e-4 rad/s here,
    on A7, whose inverse inertia is the largest; 1,000 times that with MuJoCo's default
    impedance d = 0.9): its speed stays within 1.2 times that creep and it moves less than that
    creep over the ramp's time. It moves (|q̇| > v_m = 1e-3 rad/s) once the torque exceeds the
    friction: from there the excess r s (r the ramp's rate, s the time since it passed F)
    accelerates it at r s / I, so that |q̇| = r s² / (2 I) reaches v_m at an excess of
    sqrt(2 I r v_m), I the joint's own inertia M_jj (the other joints stick): 0.0279 N m on A1
    (I = 0.78 kg m² with paper_improved's 1 kg payload at the flange; 0.61 without it), 0.0032
    N m on A7. The excess measured is within 85 % of that and one step of the ramp above it
    (the joint already creeps when the torque passes F)."""
    scenario, plant = frictional
    m = plant.model
    plant.reset(*hqp.initial_state(scenario))
    q0 = plant.q
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_forward(m, plant.data)
    mujoco.mj_fullM(m, plant.data, M)
    inertia = M[plant.dof_adr[joint], plant.dof_adr[joint]]  # [kg m²] (armature included)
    F, rate, dt = FRICTION[joint], 0.5, m.opt.timestep
    creep = _creep(plant, joint, 0.95 * F)
    assert creep < 2e-4
    torque, speed, moved = [], [], []
    for i in range(int(2.2 * F / rate / dt)):
        tau = np.zeros(7)
        tau[joint] = rate * i * dt
        plant.step(tau, 1, i * dt)
        torque.append(tau[joint])
        speed.append(abs(plant.qdot[joint]))
        moved.append(np.abs(plant.q - q0).max())
    torque, speed, moved = np.array(torque), np.array(speed), np.array(moved)
    below = torque <= 0.95 * F
    assert speed[below].max() <= 1.2 * creep, (speed[below].max(), creep)
    assert moved[below].max() <= creep * 0.95 * F / rate
    moving = 1e-3  # [rad/s]
    breakaway = torque[np.argmax(speed > moving)]
    excess = math.sqrt(2.0 * inertia * rate * moving)  # [N m]
    assert F + 0.85 * excess <= breakaway <= F + excess + rate * dt, (breakaway, F, excess)


@pytest.mark.parametrize(("joint", "direction"), [(0, 1.0), (0, -1.0), (6, 1.0)])
def test_sliding_at_a_constant_slow_speed_takes_the_coulomb_friction(frictional, joint, direction):
    """A PI speed servo holds one joint at 0.05 rad/s (the others stay stuck: the coupling
    torques at this speed are ~1e-4 N m, far below their friction): over the last second the
    torque it needs is the friction, within 1 % (the rest is the servo's ripple)."""
    scenario, plant = frictional
    plant.reset(*hqp.initial_state(scenario))
    dt, v_ref = plant.model.opt.timestep, 0.05 * direction
    kp, ki, integral = 20.0, 2000.0, 0.0
    torques, speeds = [], []
    steps = int(3.0 / dt)
    for i in range(steps):
        error = v_ref - plant.qdot[joint]
        integral += error * dt
        tau = np.zeros(7)
        tau[joint] = kp * error + ki * integral
        plant.step(tau, 1, i * dt)
        if i >= steps - int(1.0 / dt):
            torques.append(tau[joint])
            speeds.append(plant.qdot[joint])
    assert np.mean(speeds) == pytest.approx(v_ref, rel=1e-3)
    assert np.mean(torques) == pytest.approx(direction * FRICTION[joint], rel=1e-2)


def test_coulomb_friction_is_the_plants_only(improved):
    scenario = _with(improved, plant={"coulomb_friction": 1.0})
    plant = MujocoPlant(scenario, hqp.build_robot(scenario.robot))
    dofs = plant.dof_adr
    np.testing.assert_array_equal(plant.model.dof_frictionloss[dofs], np.ones(7))
    a = hqp.build_controller(scenario, backend="python")
    b = hqp.build_controller(improved, backend="python")
    q, v = hqp.initial_state(improved)
    v = v + 0.1
    zeros = np.zeros(7)  # (tau_applied at the first tick)
    np.testing.assert_array_equal(
        a.compute(0.0, q, v, None, zeros).tau_c, b.compute(0.0, q, v, None, zeros).tau_c
    )
    run = simulate(scenario, duration=0.05)
    assert run.summary["plant_coulomb_friction_nm"] == [1.0] * 7
    assert run.summary["plant_coulomb_friction_from"] == "scenario"


# -- the payload ------------------------------------------------------------------------------
def _payload_gravity(plant: MujocoPlant, q: np.ndarray, mass: float, com) -> np.ndarray:
    """m g (a_j × (p − o_j))·ẑ per joint [N m]: the gravity torque of a point mass ``mass`` at
    ``com`` (flange frame) on each joint (axis a_j through o_j), the plant posed at q."""
    m, d = plant.model, plant.data
    d.qpos[plant.qpos_adr], d.qvel[:] = q, 0.0
    mujoco.mj_forward(m, d)
    flange = m.site("flange").id
    p = d.site_xpos[flange] + d.site_xmat[flange].reshape(3, 3) @ np.asarray(com)
    g = -m.opt.gravity[2]
    joints = [m.joint(name).id for name in plant.robot.joint_names]
    return np.array([mass * g * np.cross(d.xaxis[j], p - d.xanchor[j])[2] for j in joints])


def _bias(plant: MujocoPlant, q: np.ndarray) -> np.ndarray:
    """MuJoCo's C q̇ + g of the plant's arm at q, at rest: its gravity torque [N m]."""
    d = plant.data
    d.qpos[plant.qpos_adr], d.qvel[:] = q, 0.0
    mujoco.mj_forward(plant.model, d)
    return d.qfrc_bias[plant.dof_adr].copy()


def test_a_payload_error_changes_the_plants_gravity_by_m_g_lever_arm(improved, bare):
    nominal = _with(improved, robot={"payload": PAYLOAD_ENTRY})
    error = _with(nominal, plant={"payload_error": {"mass": 0.16, "com": [0.0, 0.0, 0.0]}})
    robot = hqp.build_robot(nominal.robot)
    known, heavier = MujocoPlant(nominal, robot), MujocoPlant(error, robot)
    assert heavier.model.body(PAYLOAD).mass[0] == pytest.approx(0.96)
    q = np.deg2rad([20.0, 40.0, -30.0, 70.0, 10.0, -50.0, 30.0])
    expected = _payload_gravity(known, q, 0.16, PAYLOAD_ENTRY["com"])
    assert np.abs(expected).max() > 0.1  # [N m] (a posture with lever arms)
    np.testing.assert_allclose(_bias(heavier, q) - _bias(known, q), expected, rtol=0, atol=1e-12)
    # the whole payload is m g lever arm too, and the plant without one carries none
    none = MujocoPlant(bare, hqp.build_robot(bare.robot))
    np.testing.assert_allclose(
        _bias(known, q) - _bias(none, q), _payload_gravity(known, q, 0.8, PAYLOAD_ENTRY["com"]),
        rtol=0, atol=1e-12,
    )  # fmt: skip


def test_the_controller_knows_the_nominal_payload_on_both_backends(improved, bare):
    """ĥ (gravity compensation) holds robot.payload's gravity, in the Python and the compiled
    tick alike, and not the plant's error."""
    nominal = _with(improved, robot={"payload": PAYLOAD_ENTRY})
    error = _with(nominal, plant={"payload_error": {"mass": 0.5}})
    q, v = hqp.initial_state(improved)
    h = {}
    for name, scenario in (("bare", bare), ("nominal", nominal), ("error", error)):
        for backend in ("python", "compiled"):
            controller = hqp.build_controller(scenario, backend=backend)
            out = controller.compute(0.0, q, v, None, np.zeros(7))  # (tau_applied: tick 0)
            h[name, backend] = out.h.copy()
    none = MujocoPlant(bare, hqp.build_robot(bare.robot))
    added = _payload_gravity(none, q, 0.8, PAYLOAD_ENTRY["com"])
    for backend in ("python", "compiled"):
        np.testing.assert_allclose(h["nominal", backend] - h["bare", backend], added, atol=1e-9)
        np.testing.assert_array_equal(h["error", backend], h["nominal", backend])
    np.testing.assert_allclose(h["nominal", "compiled"], h["nominal", "python"], atol=1e-10)


def test_a_payload_the_controller_does_not_know_and_a_negative_mass(improved, bare):
    unknown = _with(bare, plant={"payload_error": {"mass": 0.3, "com": [0.0, 0.0, 0.05]}})
    plant = MujocoPlant(unknown, hqp.build_robot(unknown.robot))
    assert plant.model.body(PAYLOAD).mass[0] == pytest.approx(0.3)
    assert hqp.build_robot(unknown.robot).payload is None
    with pytest.raises(hqp.ConfigError) as info:
        _with(bare, plant={"payload_error": {"mass": -0.1}})
    (problem,) = info.value.problems
    assert problem[0] == "simulation.plant.payload_error.mass"
    assert "negative mass: no robot.payload + -0.1 kg = -0.1 kg" in problem[1]
    # the shipped file's 1 kg: lighter by up to all of it, not more
    lighter = _with(improved, plant={"payload_error": {"mass": -1.0}})
    assert MujocoPlant(lighter, hqp.build_robot(lighter.robot)).model.body(PAYLOAD).mass[0] == 0.0
    with pytest.raises(hqp.ConfigError) as info:
        _with(improved, plant={"payload_error": {"mass": -1.1}})
    (problem,) = info.value.problems
    assert "negative mass: robot.payload.mass 1 kg + -1.1 kg = -0.1 kg" in problem[1]
    with pytest.raises(hqp.ConfigError, match=r"robot\.payload\.mass: Input should be greater"):
        _with(improved, robot={"payload": {"mass": -1.0}})


# -- the defaults -----------------------------------------------------------------------------
DEFAULTS = {
    "link": {"command_latency": 0, "measurement_latency": 0, "packet_loss": 0.0,
             "max_burst": 1, "seed": 0},
    "plant": {"coulomb_friction": 0.0, "payload_error": {"mass": 0.0, "com": [0.0, 0.0, 0.0]}},
}  # fmt: skip


@pytest.mark.parametrize("config", ["paper_improved.yaml", "torque_limited.yaml"])
def test_the_new_fields_at_their_defaults_leave_a_run_bit_identical(config):
    """A run through the collision (moved early), with the new fields given explicitly at
    their defaults (and the friction at 0 by the scenario rather than by the model)."""
    data = hqp.load_scenario(CONFIGS / config).model_dump()
    data["events"] = [{**e, "t_start": 0.1, "t_end": 0.3, "ramp": 0.05} for e in data["events"]]
    plain = hqp.parse_scenario(data, config)
    data["simulation"].update(DEFAULTS)
    explicit = hqp.parse_scenario(data, config)
    a, b = simulate(plain, duration=0.4), simulate(explicit, duration=0.4)
    assert np.abs(a.log["tau_ext"]).max() > 1.0  # (the contact was pressed)
    assert a.log.keys() == b.log.keys()
    for key in a.log:
        np.testing.assert_array_equal(a.log[key], b.log[key], err_msg=key)
    timing = ("wall_time_s", "real_time_factor", "plant_coulomb_friction_from")
    for key in a.summary:
        if key not in timing:
            assert a.summary[key] == b.summary[key], key


# -- the command line -------------------------------------------------------------------------
def test_check_lists_and_run_uses_the_real_arm_settings(tmp_path, capsys):
    import yaml

    config = without_events(IMPROVED, tmp_path)
    data = yaml.safe_load(config.read_text())
    data["robot"]["payload"] = PAYLOAD_ENTRY
    data["simulation"].update(
        link={"command_latency": 2, "packet_loss": 0.05, "max_burst": 3, "seed": 1},
        plant={"coulomb_friction": 0.5, "payload_error": {"mass": 0.16}},
    )
    config.write_text(yaml.safe_dump(data))
    assert cli_main(["check", str(config)]) == 0
    out = capsys.readouterr().out
    assert (
        "real arm: payload 0.8 kg at [0.01, -0.02, 0.06] m, command latency 2 ms (2 periods), "
        "packet loss 5 % in bursts of up to 3 (seed 1), plant Coulomb friction 0.5 N m, plant "
        "payload error +0.16 kg"
    ) in out
    assert cli_main(["check", str(IMPROVED)]) == 0  # (as shipped: its payload, nothing else)
    assert capsys.readouterr().out.endswith("; real arm: payload 1 kg at [0, 0, 0.05] m\n")
    assert cli_main(["check", str(CONFIGS / "paper.yaml")]) == 0
    assert "real arm" not in capsys.readouterr().out
    run = ["run", str(config), "--duration", "0.2", "--out", str(tmp_path / "run"), "--quiet"]
    assert cli_main([*run, "--no-figures"]) == 0
    log = np.load(tmp_path / "run" / "log.npz")
    assert not np.array_equal(log["tau_applied"], log["tau_c"])
    lost = json.loads((tmp_path / "run" / "summary.json").read_text())["packets_lost"]
    row = ["packet", "loss", "5", "%", f"({lost}", "packets", "lost)"]  # (the table's row)
    assert row in [line.split() for line in capsys.readouterr().out.splitlines()]


# -- the improved stacks under the real-arm condition ---------------------------------------
# The condition the improved stacks are tuned for (README, "Retuned for a real link"): 3 ms of
# command latency, 1 % of the packets lost in bursts of up to 3, Coulomb friction 1 N m on every
# joint, the payload 0.2 kg (20 %) heavier or lighter than the controller knows.
CONDITION_D_MAX, CONDITION_TIP_MAX = 0.5e-3, 2.0e-3  # [m]


def _allowed_tip_error(run, scenario: hqp.Scenario) -> float:
    """The tip's largest distance from its reference, the reference moved onto each plane
    fixture where it lies beyond it (what the fixture allows) [m]."""
    ref = run.log["tooltip_ref"].copy()
    for task in scenario.controller.stack:
        if task.type == "plane_fixture":
            n = np.asarray(task.normal, dtype=float)
            n /= np.linalg.norm(n)
            h = (ref - np.asarray(task.point, dtype=float)) @ n
            ref -= np.minimum(h, 0.0)[:, None] * n
    return float(np.linalg.norm(ref - run.log["tooltip"], axis=1).max())


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("heavier", [True, False], ids=["heavier", "lighter"])
@pytest.mark.parametrize(
    "config", ["paper_improved", "lateral", "lateral_paper", "virtual_fixture"]
)
def test_the_improved_stacks_keep_the_rcm_and_the_tip_under_the_real_arm_condition(
    config, heavier, seed
):
    scenario = hqp.load_scenario(CONFIGS / f"{config}.yaml")
    link = {"command_latency": 3, "packet_loss": 0.01, "max_burst": 3, "seed": seed}
    error = {"mass": 0.2 if heavier else -0.2, "com": [0.0, 0.0, 0.0]}
    run = simulate(
        _with(scenario, link=link, plant={"coulomb_friction": 1.0, "payload_error": error})
    )
    s = run.summary
    assert s["stable"], s["stop_reason"]
    assert s["packets_lost"] > 0  # (the condition's losses happen)
    assert s["rcm_distance_max_m"] <= CONDITION_D_MAX
    assert _allowed_tip_error(run, scenario) <= CONDITION_TIP_MAX
