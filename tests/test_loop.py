"""The run loop (``hqp.sim.loop``) computes what a plain step-by-step loop computes, bit for bit.

The loop takes shortcuts for speed: the physics steps of a hold in one MuJoCo call where no
obstacle's control changes, the plant's state read straight into the log, a cheap test before
the exact divergence checks, derived columns filled in at the end. The reference here takes
none: fresh copies, the obstacles driven before every physics step, every column written on
every tick. The runs are short, with the collision moved early so that they cover the contact's
placement, ramps, hold and retreat.
"""

from __future__ import annotations

import math
import subprocess
import sys

import mujoco
import numpy as np
import pytest
from conftest import CONFIGS, ROOT, compiled_core

import hqp
from hqp.core.contract import LevelRecord, Solution
from hqp.runtime.controller import ControlOutput
from hqp.sim.loop import DIVERGENCE_VELOCITY_FACTOR, quick_state_check, state_divergence
from hqp.sim.mujoco_plant import MujocoPlant
from hqp.sim.run import simulate
from hqp.sim.runlog import RunLog, segment_distance, segment_distances
from hqp.tasks.base import TaskTerm

DURATION = 0.5  # [s]
#: the collision, moved into the short run: placed at 0.1 s, pressing 0.15-0.25 s, gone at 0.3 s
EARLY_CONTACT = {"t_start": 0.1, "t_end": 0.3, "ramp": 0.05}


def _shortened(name: str, **controller) -> hqp.Scenario:
    data = hqp.load_scenario(CONFIGS / name).model_dump()
    data["events"] = [{**event, **EARLY_CONTACT} for event in data["events"]]
    data["controller"].update(controller)
    return hqp.parse_scenario(data, name)


def reference_run(scenario: hqp.Scenario) -> dict[str, np.ndarray]:
    """The closed loop, one physics step at a time, every quantity copied when measured. An
    observer on the reported torque (``observer_torque: reported``) gets, with tick k's
    measurement, the torque the plant held over the period before it: without a link, tick
    k − 1's command (zeros at tick 0), as ``hqp.sim.loop.run_loop`` passes it."""
    sim = scenario.simulation
    robot = hqp.build_robot(scenario.robot)
    plant = MujocoPlant(scenario, robot)
    controller = hqp.build_controller(scenario, robot=robot)
    plant.reset(*hqp.initial_state(scenario))
    m, d = plant.model, plant.data
    flange = m.site("flange").id
    trocar = np.array(scenario.scene.trocar)
    noise = sim.noise
    rng = None if noise is None else np.random.default_rng(noise.seed)
    rows: dict[str, list] = {key: [] for key in ("q", "qdot", "tau_c", "tau", "tau_ext")}
    rows.update(tooltip=[], rcm_distance=[], clipped=[], iterations=[], solver_ok=[])
    for name in controller.task_names:
        rows[f"value_{name}"] = []
    external = controller.external
    reported = external is not None and external.needs_reported_torque
    held = np.zeros(robot.nq)  # [N m] what the drives applied over the last period
    for k in range(round(DURATION / sim.control_period)):
        t = k * sim.control_period
        q, v = d.qpos[plant.qpos_adr].copy(), d.qvel[plant.dof_adr].copy()
        tau_ext = np.zeros(robot.nq)
        wrench, jacp = np.zeros(6), np.zeros((3, m.nv))
        for i in range(d.ncon):  # (MujocoPlant.external_torque, written out)
            c = d.contact[i]
            b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
            if (b1 in plant.robot_bodies) == (b2 in plant.robot_bodies):
                continue
            mujoco.mj_contactForce(m, d, i, wrench)
            f_world = c.frame.reshape(3, 3).T @ wrench[:3]
            body, sign = (b1, -1.0) if b1 in plant.robot_bodies else (b2, 1.0)
            mujoco.mj_jac(m, d, jacp, None, c.pos, body)
            tau_ext += sign * jacp[:, plant.dof_adr].T @ f_world
        q_seen, v_seen = q, v
        if rng is not None:
            q_seen = q + rng.normal(0.0, math.radians(noise.q_std_deg), q.size)
            v_seen = v + rng.normal(0.0, math.radians(noise.qdot_std_deg_s), v.size)
        if reported:
            out = controller.compute(t, q_seen, v_seen, tau_ext, held.copy())
        else:
            out = controller.compute(t, q_seen, v_seen, tau_ext if external else None)
        tip, flange_position = d.site_xpos[plant.tool_tip_site].copy(), d.site_xpos[flange].copy()
        for key, value in (("q", q), ("qdot", v), ("tau_c", out.tau_c), ("tau", out.tau)):
            rows[key].append(np.array(value))
        rows["tau_ext"].append(tau_ext)
        rows["tooltip"].append(tip)
        rows["rcm_distance"].append(segment_distance(trocar, flange_position, tip))
        rows["clipped"].append(out.clipped)
        rows["iterations"].append(list(out.solution.iterations))
        rows["solver_ok"].append(out.solution.ok)
        for name, term in zip(controller.task_names, out.terms, strict=True):
            rows[f"value_{name}"].append(term.value.copy())
        d.ctrl[plant.robot_actuators] = out.tau_c
        held = np.array(out.tau_c)
        for j in range(sim.substeps):
            plant.drive_obstacles(t + j * sim.timestep)
            mujoco.mj_step(m, d)
    return {key: np.array(value) for key, value in rows.items()}


CASES = {
    "paper, python": ("paper.yaml", {"backend": "python"}),
    "paper, compiled": ("paper.yaml", {"backend": "compiled"}),
    "improved (observer), compiled": ("paper_improved.yaml", {"backend": "compiled"}),
    "torque_limited (cascade)": ("torque_limited.yaml", {}),
}


@pytest.mark.parametrize("case", CASES, ids=list(CASES))
def test_the_run_loop_gives_the_step_by_step_trajectory_bit_for_bit(case):
    name, controller = CASES[case]
    if controller.get("backend") == "compiled":
        compiled_core()
    scenario = _shortened(name, **controller)
    run = simulate(scenario, duration=DURATION)
    assert run.stable, run.stop_reason
    reference = reference_run(scenario)
    assert run.log["q"].shape == reference["q"].shape
    assert np.abs(reference["tau_ext"]).max() > 1.0  # the contact was pressed and felt
    for key, expected in reference.items():
        np.testing.assert_array_equal(run.log[key], expected, err_msg=key)
    np.testing.assert_array_equal(run.log["t"], np.arange(len(reference["q"])) * 1e-3)
    assert run.summary["steps"] == len(reference["q"]) * scenario.simulation.substeps


def test_a_noisy_run_gives_the_step_by_step_trajectory_bit_for_bit():
    noise = {"q_std_deg": 0.01, "qdot_std_deg_s": 0.5, "seed": 3}
    data = _shortened("paper_improved.yaml").model_dump()
    data["simulation"]["noise"] = noise
    scenario = hqp.parse_scenario(data, "noisy")
    run = simulate(scenario, duration=DURATION)
    reference = reference_run(scenario)
    for key in ("q", "tau_c", "tau_ext", "tooltip"):
        np.testing.assert_array_equal(run.log[key], reference[key], err_msg=key)


def test_a_held_step_is_the_same_as_the_substeps_one_by_one():
    """MujocoPlant.step in one MuJoCo call (no obstacle moving) or step by step: the same state."""
    scenario = _shortened("paper.yaml")
    robot = hqp.build_robot(scenario.robot)
    plants = [MujocoPlant(scenario, robot) for _ in range(2)]
    controller = hqp.build_controller(scenario, robot=robot)
    q0, v0 = hqp.initial_state(scenario)
    for plant in plants:
        plant.reset(q0, v0)
    fast, slow = plants
    assert fast.contact_free_until_placed
    sim = scenario.simulation
    held = contact_free = 0
    for k in range(400):  # over the whole contact window, and after it
        t = k * sim.control_period
        tau = controller(t, fast.q, fast.qdot)
        controls = fast._held_controls(t, sim.substeps)
        held += controls is not None
        contact_free += controls is fast._no_controls and fast._none_placed()
        fast.step(tau, sim.substeps, t)
        slow.data.ctrl[slow.robot_actuators] = tau
        for j in range(sim.substeps):
            slow.drive_obstacles(t + j * sim.timestep)
            mujoco.mj_step(slow.model, slow.data)
        for field in ("qpos", "qvel", "ctrl", "qacc", "site_xpos", "mocap_pos", "mocap_quat"):
            np.testing.assert_array_equal(getattr(fast.data, field), getattr(slow.data, field))
        assert fast.data.time == slow.data.time
    assert 100 < held < 400  # both paths were taken: held before and after the window
    assert contact_free == 100  # before the obstacle is placed at 0.1 s, without collisions


def test_the_steps_skip_collision_detection_only_where_no_contact_is_possible(paper_scenario):
    robot = hqp.build_robot(paper_scenario.robot)
    plant = MujocoPlant(paper_scenario, robot)
    m = plant.model
    assert plant.contact_free_until_placed  # obstacle against robot only, parked 10 m down
    (ob,) = plant.obstacles
    base = m.body_parentid[m.geom_bodyid[ob.geom]]
    m.body_pos[base] = [0.0, 0.0, -2.0]  # parked within what the arm could reach
    assert not plant._contacts_need_a_placed_obstacle()
    m.body_pos[base] = [0.0, 0.0, -10.0]
    assert plant._contacts_need_a_placed_obstacle()
    link = m.geom("link_2_collision").id
    m.geom_conaffinity[link] = 1  # the arm's links could touch each other
    assert not plant._contacts_need_a_placed_obstacle()
    data = paper_scenario.model_dump()
    data["events"] = [data["events"][0], {**data["events"][0], "link": "link_5"}]
    plant = MujocoPlant(hqp.parse_scenario(data, "two obstacles"), robot)
    assert plant.contact_free_until_placed
    plant.model.geom_contype[plant.obstacles[0].geom] = 1  # the two, parked at one point, touch
    assert not plant._contacts_need_a_placed_obstacle()


def test_the_batched_segment_distances_are_the_scalar_ones_to_the_last_bit():
    rng = np.random.default_rng(0)
    p = np.array([0.0, 0.5, 0.1])
    a = p + rng.normal(0.0, 0.1, (2000, 3))
    b = p + rng.normal(0.0, 0.1, (2000, 3))
    b[:5] = a[:5]  # zero-length segments: NaN in both
    b[5:10] = a[5:10] + 1e-9
    with np.errstate(invalid="ignore"):  # (0/0 for the zero-length ones)
        expected = [segment_distance(p, x, y) for x, y in zip(a, b, strict=True)]
        np.testing.assert_array_equal(segment_distances(p, a, b), expected)


def test_the_quick_state_check_passes_only_states_that_have_not_diverged(paper_scenario):
    robot = hqp.build_robot(paper_scenario.robot)
    plant = MujocoPlant(paper_scenario, robot)
    plant.reset(*hqp.initial_state(paper_scenario))
    bound = DIVERGENCE_VELOCITY_FACTOR * robot.velocity_limits
    check = quick_state_check(bound)
    rng = np.random.default_rng(1)
    passed = 0
    for i in range(500):
        q = rng.uniform(robot.q_lower, robot.q_upper)
        v = rng.uniform(-1.2, 1.2) * bound * rng.uniform(0.0, 1.0, robot.nq) ** 4
        if i % 10 == 0:
            (q if i % 20 else v)[rng.integers(robot.nq)] = [np.nan, np.inf, -np.inf][i % 3]
        plant.data.qpos[plant.qpos_adr], plant.data.qvel[plant.dof_adr] = q, v
        with np.errstate(all="raise"):  # (and it warns of nothing, NaN and inf included)
            quick = check(q, v)
        if quick:
            passed += 1
            assert state_divergence(plant.q, plant.qdot, 0.0, bound, robot.joint_names) is None
    assert passed > 100


def test_a_log_of_terms_that_are_views_of_one_buffer_is_the_log_of_their_copies(paper_scenario):
    """What a compiled tick hands out (the same terms each tick, views of one buffer) is
    logged from one copy of the buffer a tick: the same columns as three copies per task."""
    tasks = hqp.build_controller(paper_scenario).tasks
    n, ticks = 7, 50
    buffer = np.zeros(4 + sum(4 * task.dim for task in tasks))
    terms, k = [], 4
    for task in tasks:
        m = task.dim
        views = [buffer[k + i * m : k + (i + 1) * m] for i in range(4)]  # F, error, ref, value
        terms.append(TaskTerm(np.zeros((m, n)), *views))
        k += 4 * m
    fast, slow = (RunLog(ticks, n, tasks, None) for _ in "ab")
    rng = np.random.default_rng(2)
    solution = Solution(np.zeros(n), tuple(LevelRecord(np.zeros(n)) for _ in range(3)))
    for k in range(ticks - 5):  # (not every tick: the rest stays as preallocated)
        buffer[:] = rng.normal(size=buffer.size)
        out = ControlOutput(
            rng.normal(size=n), rng.normal(size=n), np.zeros(n), terms, solution, False
        )
        fast.record_output(k, k * 1e-3, out)
        copies = [
            TaskTerm(t.J, t.F, t.error.copy(), t.reference.copy(), t.value.copy()) for t in terms
        ]
        slow.record_output(
            k, k * 1e-3, ControlOutput(out.tau_c, out.tau, out.h, copies, solution, False)
        )
        fast.done = slow.done = k + 1
    assert fast._buffer is not None and slow._buffer is None
    a, b = fast.arrays(), slow.arrays()
    for key in b:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    t = terms[1]  # the list now holds a term that is not a view of the buffer: refused
    terms[1] = TaskTerm(t.J, t.F, t.error, t.reference, t.value.copy())
    with pytest.raises(RuntimeError, match="replaced its terms"):
        fast.arrays()


class FrozenArm:
    """A plant without MuJoCo (``hqp.sim.plant.Plant``): the arm holds still at q0 whatever it
    is given, on its own clock, with a fixed flange and tool tip; it faults at ``fault_at``."""

    def __init__(self, q0: np.ndarray, period: float, fault_at: int | None = None) -> None:
        self.q0, self.period, self.fault_at = q0, period, fault_at
        self.tick, self.given, self.closed = 0, [], False
        self.held = None  # (it holds what it is given)
        self.points = np.array([[0.0, 0.5, 0.6], [0.0, 0.5, 0.3]])  # [m] flange, tool tip

    def fault(self) -> str | None:
        if self.tick == self.fault_at:
            return f"stopped by the robot at t = {self.tick * self.period:.3f} s: a reflex"
        return None

    def read(self, into) -> None:
        into.t = self.tick * self.period
        into.q[:], into.qdot[:], into.tau_ext[:] = self.q0, 0.0, 0.0
        into.points[:] = self.points

    def apply(self, tau_c: np.ndarray) -> None:
        self.given.append(np.array(tau_c))

    def advance(self) -> None:
        self.tick += 1

    def facts(self) -> dict:
        return {"plant": "frozen arm"}

    def close(self) -> None:
        self.closed = True


@pytest.mark.parametrize("fault_at", [None, 7])
def test_the_loop_runs_a_plant_without_mujoco_and_logs_and_summarises_it(paper_scenario, fault_at):
    from hqp.sim.run import run_plant

    robot = hqp.build_robot(paper_scenario.robot)
    controller = hqp.build_controller(paper_scenario, robot=robot)
    q0, _ = hqp.initial_state(paper_scenario)
    period = paper_scenario.simulation.control_period
    plant = FrozenArm(np.array(q0), period, fault_at)
    run = run_plant(plant, controller, paper_scenario, robot, duration=0.02)
    ticks = 20 if fault_at is None else fault_at
    assert plant.closed and len(plant.given) == ticks
    assert run.stop_reason == (
        "completed" if fault_at is None else "stopped by the robot at t = 0.007 s: a reflex"
    )
    assert run.summary["ticks"] == ticks and run.summary["stable"] is (fault_at is None)
    assert run.summary["plant"] == "frozen arm"  # the plant's facts
    log = run.log
    np.testing.assert_array_equal(log["t"], np.arange(ticks) * period)  # the plant's clock
    np.testing.assert_array_equal(log["q"], np.repeat(plant.q0[None], ticks, axis=0))
    np.testing.assert_array_equal(log["tau_c"], np.array(plant.given))  # what it was given
    np.testing.assert_array_equal(log["tau_applied"], log["tau_c"])
    np.testing.assert_array_equal(log["tooltip"], np.repeat(plant.points[1:], ticks, axis=0))
    trocar = np.array(paper_scenario.scene.trocar)
    D = segment_distance(trocar, *plant.points)
    np.testing.assert_array_equal(log["rcm_distance"], np.full(ticks, D))
    assert run.summary["rcm_distance_max_m"] == D
    assert np.abs(log["tau_c"]).max() > 1.0  # (the controller did act: gravity, at least)


def test_the_loop_its_log_and_summary_do_not_import_mujoco():
    code = (
        "import sys, hqp.sim.loop, hqp.sim.plant, hqp.sim.runlog, hqp.sim.summary; "
        "assert 'mujoco' not in sys.modules, 'mujoco imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)
    source = (ROOT / "hqp" / "sim" / "run.py").read_text() + (
        ROOT / "hqp" / "sim" / "loop.py"
    ).read_text()
    assert "import mujoco" not in source
