"""Faults at run time: bad measurements are refused, singular configurations stay finite, a
failed QP is reported, and a run that stops early keeps its log and says why."""

from __future__ import annotations

import copy
import json
import math
import re
import subprocess
import sys
import warnings

import mujoco
import numpy as np
import pytest
import yaml
from conftest import CONFIGS, ROOT, interrupt_plant_at, reported_torque

import hqp
from hqp.apps.cli import main as cli_main
from hqp.model.state import StateError
from hqp.runtime.controller import Q_RANGE_TOLERANCE, VELOCITY_RANGE_FACTOR, MeasurementError
from hqp.sim.mujoco_plant import MujocoPlant
from hqp.sim.run import simulate

PAPER = yaml.safe_load((CONFIGS / "paper.yaml").read_text())
IMPROVED = yaml.safe_load((CONFIGS / "paper_improved.yaml").read_text())
SOLVERS = ["projector", "cascade_qp"]


def scenario(base: dict, **changes) -> hqp.Scenario:
    """``base`` with entries replaced: keys are dotted paths, ``stack[2]`` indexes lists."""
    data = copy.deepcopy(base)
    for path, value in changes.items():
        keys: list = []
        for part in path.split("__"):
            name, *indices = part.replace("]", "").split("[")
            keys.append(name)
            keys.extend(int(i) for i in indices)
        node = data
        for key in keys[:-1]:
            node = node[key]
        node[keys[-1]] = value
    return hqp.parse_scenario(data, "test.yaml")


@pytest.fixture(scope="module")
def controller(paper_scenario):
    return hqp.build_controller(paper_scenario)


# -- measurements ---------------------------------------------------------------------------
def test_q_beyond_a_joint_limit_is_refused_naming_the_joint(controller, paper_robot):
    q = np.deg2rad(PAPER["robot"]["q0_deg"])
    q[3] = paper_robot.q_upper[3] + Q_RANGE_TOLERANCE + math.radians(0.5)  # A4, 2.5 deg beyond
    controller.last = None
    with pytest.raises(hqp.ControllerError) as info:
        controller(1.0, q, np.zeros(7))
    assert isinstance(info.value, MeasurementError)
    assert (info.value.quantity, info.value.joint) == ("q", "A4")
    assert info.value.value == pytest.approx(q[3])
    message = str(info.value)
    assert "joint A4 = 122.50 deg" in message and "[-120, 120]" in message
    assert controller.last is None  # no torque was produced


def test_q_within_the_tolerance_of_a_limit_is_accepted(controller, paper_robot):
    q = np.deg2rad(PAPER["robot"]["q0_deg"])
    q[4] = paper_robot.q_lower[4] - 0.5 * Q_RANGE_TOLERANCE  # A5 just past its (soft) limit
    assert np.all(np.isfinite(controller(1.0, q, np.zeros(7))))


def test_qdot_beyond_a_multiple_of_the_velocity_limit_is_refused(controller, paper_robot):
    q = np.deg2rad(PAPER["robot"]["q0_deg"])
    v = np.zeros(7)
    v[6] = -1.01 * VELOCITY_RANGE_FACTOR * paper_robot.velocity_limits[6]
    with pytest.raises(MeasurementError) as info:
        controller(1.0, q, v)
    assert (info.value.quantity, info.value.joint) == ("qdot", "A7")
    assert "joint A7 = -363.6 deg/s" in str(info.value) and "180 deg/s" in str(info.value)
    v[6] = -0.99 * VELOCITY_RANGE_FACTOR * paper_robot.velocity_limits[6]
    assert np.all(np.isfinite(controller(1.0, q, v)))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("quantity", ["q", "qdot"])
def test_non_finite_measurements_are_refused_naming_the_joint(controller, quantity, bad):
    q = np.deg2rad(PAPER["robot"]["q0_deg"])
    v = np.zeros(7)
    (q if quantity == "q" else v)[2] = bad
    with pytest.raises(MeasurementError, match=f"non-finite measurement: {quantity} of joint A3"):
        controller(1.0, q, v)


def test_a_controller_without_ranges_still_refuses_non_finite_values(paper_scenario):
    bare = hqp.build_controller(paper_scenario)
    bare.ranges = None
    q = np.deg2rad(PAPER["robot"]["q0_deg"])
    with pytest.raises(StateError, match="non-finite"):
        bare(1.0, q, np.full(7, np.nan))
    with pytest.raises(StateError, match="shape"):
        bare(1.0, q[:6], np.zeros(6))


def test_a_refused_tick_leaves_the_controller_as_it_was(paper_scenario):
    """After a refusal the next good tick gives what a fresh controller gives (the latch of the
    posture reference, the state, nothing was touched by the bad measurement)."""
    used, fresh = hqp.build_controller(paper_scenario), hqp.build_controller(paper_scenario)
    q = np.deg2rad(PAPER["robot"]["q0_deg"])
    v = np.full(7, 0.1)
    with pytest.raises(MeasurementError):
        used(3.0, q + 1.0, v)  # after t_latch: a latch on this q would be wrong
    np.testing.assert_array_equal(used(3.0, q, v), fresh(3.0, q, v))


def test_external_torque_controller_needs_a_finite_measured_torque():
    """With the ``sensor`` estimate the controller needs τ_ext; the observer does not (on the
    reported torque it needs that instead: tests/test_observer_torque.py)."""
    q = np.deg2rad(IMPROVED["robot"]["q0_deg"])
    commanded = scenario(IMPROVED, controller__external_torque__observer_torque="commanded")
    observer = hqp.build_controller(commanded)
    assert np.all(np.isfinite(observer(0.0, q, np.zeros(7))))
    reported = hqp.build_controller(scenario(IMPROVED))  # (as shipped)
    assert reported.external is not None and reported.external.needs_reported_torque
    assert np.all(np.isfinite(reported(0.0, q, np.zeros(7), None, np.zeros(7))))
    c = hqp.build_controller(scenario(IMPROVED, controller__external_torque__estimator="sensor"))
    with pytest.raises(hqp.ControllerError, match="pass tau_ext"):
        c(0.0, q, np.zeros(7))
    with pytest.raises(hqp.ControllerError, match="tau_ext must be 7 finite values"):
        c(0.0, q, np.zeros(7), np.full(7, np.nan))


@pytest.mark.parametrize("backend", ["python", "compiled"])
@pytest.mark.parametrize("solver", SOLVERS)
def test_inputs_of_the_wrong_kind_are_refused_saying_what_to_pass(paper_scenario, solver, backend):
    """The input contract (hqp/model/inputs.py; tests/test_fuzz.py drives it with random garbage):
    the same StateError from either backend and solver, whatever the values."""
    c = hqp.build_controller(paper_scenario, solver, backend=backend)
    q, v = hqp.initial_state(paper_scenario)
    cases = [
        ((math.nan, q, v), "t must be a finite number of seconds, got nan"),
        ((math.inf, q, v), "t must be a finite number of seconds, got inf"),
        ((10**400, q, v), "t must be a finite number of seconds, got an int beyond the floats"),
        ((True, q, v), "t must be a finite real number of seconds"),
        (("0.1", q, v), "t must be a finite real number of seconds (int or float), got '0.1'"),
        ((0.1, q + 0j, v), "q must be an array of 7 real numbers (joint positions [rad]): got "
                           "an array of complex numbers"),
        ((0.1, q, v.astype(bool)), "qdot must be an array of 7 real numbers (joint velocities "
                                    "[rad/s]): got an array of bools"),
        ((0.1, np.ma.masked_array(q, mask=[0, 1, 0, 0, 0, 0, 1]), v),
         "got a masked array with 2 masked entries (missing measurements)"),
        ((0.1, {"q": q}, v), "got a dict"),
        ((0.1, None, v), "got None"),
        ((0.1, [10**400] * 7, v), "got a list of Python objects"),
        ((0.1, q.reshape(7, 1), v), "got shape (7, 1); pass a flat array of 7"),
        ((0.1, q, v, "tau"), "tau_ext must be an array of 7 real numbers"),
        ((0.1, q, v, np.full(7, np.nan)), "tau_ext must be 7 finite values, got nan at index 0"),
    ]  # fmt: skip
    for args, message in cases:
        with pytest.raises(StateError) as info:
            c.compute(*args)
        assert type(info.value) is StateError and message in str(info.value), (args, info.value)
    assert c.last is None  # (no torque came out)


@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_huge_values_are_refused_with_messages_that_format_them(paper_scenario, backend):
    """1e308 rad is not "inf deg" (the conversion overflowed) but 1e+308 rad; nothing warns."""
    c = hqp.build_controller(paper_scenario, backend=backend)
    q, v = hqp.initial_state(paper_scenario)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(MeasurementError, match=r"q of joint A2 = 1e\+308 rad is outside"):
            c.compute(0.1, _put(q, 1, 1e308), v)
        with pytest.raises(MeasurementError, match=r"qdot of joint A7 = -1e\+308 rad/s is over"):
            c.compute(0.1, q, _put(v, 6, -1e308))
        c.set_reference("tool_tip", [0.0, 1e308, 0.0])  # finite: accepted; K e overflows
        with pytest.raises(hqp.ControllerError, match="task 'tool_tip' computed a non-finite"):
            c.compute(1e300, q, v)  # (a huge t is a time like any other)
        c.reset()
        assert np.all(np.isfinite(c.compute(-5.0, q, v).tau_c))  # a negative t too


def _put(x: np.ndarray, j: int, value: float) -> np.ndarray:
    x = x.copy()
    x[j] = value
    return x


def test_the_run_surfaces_a_refused_measurement_as_its_stop_reason():
    """Noise so large that q is out of range on the first tick: the run stops, says why."""
    s = scenario(PAPER, simulation__noise={"q_std_deg": 1000.0, "qdot_std_deg_s": 0.0})
    result = simulate(s, duration=0.05)
    assert not result.stable
    assert result.stop_reason.startswith("controller stopped at t = 0.000 s: measured q of joint")
    assert result.summary["ticks"] == 0 and result.log["q"].shape == (0, 7)


# -- singular configurations ----------------------------------------------------------------
def _singular_cases():
    q0 = PAPER["robot"]["q0_deg"]
    return {
        # A6 = 0: the A5 and A7 axes align (wrist singularity)
        "wrist": [15.0, 30.0, 50.0, 100.0, -120.0, 0.0, 0.0],
        # A2 = A4 = A6 = 0: the arm stretched, shoulder, elbow and wrist aligned
        "stretched": [0.0] * 7,
        # the paper's start: the tool tip at the trocar, the RCM row in the span of the tip rows
        "paper_start": q0,
    }


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("base", ["paper", "paper_improved"])
@pytest.mark.parametrize("case", list(_singular_cases()))
def test_singular_configurations_give_finite_torques_within_limits(case, base, solver):
    s = scenario(PAPER if base == "paper" else IMPROVED, controller__solver=solver)
    c = hqp.build_controller(s, backend="python")
    q = np.deg2rad(_singular_cases()[case])
    rng = np.random.default_rng(0)
    for v in (np.zeros(7), rng.normal(scale=0.3, size=7)):
        out = c.compute(1.0, q, v, np.zeros(7) if c.external else None, reported_torque(c))
        assert np.all(np.isfinite(out.tau_c)) and np.all(np.isfinite(out.tau))
        assert np.all(out.tau_c >= c.limits.lower) and np.all(out.tau_c <= c.limits.upper)
        M_inv = c.state.M_inv
        for i, delta in enumerate(out.solution.deltas):  # the hierarchy holds there too
            for higher in out.terms[:i]:
                accel = higher.J @ M_inv @ delta
                scale = 1.0 + np.linalg.norm(higher.J @ M_inv) * np.linalg.norm(delta)
                assert np.linalg.norm(accel) <= 1e-7 * scale


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("formulation", ["distance", "vector"])
def test_rcm_exactly_at_its_goal_gives_finite_torques(paper_robot, solver, formulation):
    """D = 0 exactly: the trocar on the shaft's axis (where the scalar form has no normal)."""
    model = paper_robot.pin_model
    data = model.createData()
    import pinocchio as pin

    q0 = np.deg2rad(PAPER["robot"]["q0_deg"])
    pin.framesForwardKinematics(model, data, q0)
    tip = data.oMf[model.getFrameId("tool_tip")]
    on_shaft = tip.translation - 0.05 * tip.rotation[:, 2]  # 5 cm up the shaft from the tip
    s = scenario(
        PAPER,
        controller__solver=solver,
        scene__trocar=[float(x) for x in on_shaft],
        **{"controller__stack[1]__formulation": formulation},
    )
    c = hqp.build_controller(s, backend="python")
    assert c.state.shaft.distance < 1e-12
    for v in (np.zeros(7), np.full(7, 0.2)):
        out = c.compute(0.5, q0, v)
        assert np.all(np.isfinite(out.tau_c))
        assert np.all(np.isfinite(out.terms[1].J)) and np.all(np.isfinite(out.terms[1].F))


# -- a QP that fails is reported --------------------------------------------------------------
@pytest.fixture
def no_polish(monkeypatch):
    """The cascade as ProxSuite alone, without its active-set polish, which would otherwise
    certify or rescue the starved QPs' answers (it finds the exact optimum from them), and
    without the dual active-set method, which would solve them first."""
    from hqp.solvers.active_set import FAILED, Result

    monkeypatch.setattr("hqp.solvers.proxsuite_levels.polish", lambda qp, rank, x: None)
    none = np.zeros(0, dtype=int)
    monkeypatch.setattr(
        "hqp.solvers.active_set.dual_active_set",
        lambda *args, **kwargs: Result(FAILED, None, 0, none, none),
    )


@pytest.fixture(scope="module")
def starved_cascade():
    """The cascade with one outer ProxSuite iteration and limits that bind (below the gravity
    torque at A4), so that its level QPs are needed and cannot converge."""
    return scenario(
        IMPROVED,
        controller__solver="cascade_qp",
        controller__qp={"max_iter": 1, "eps_abs": 1e-9},
        controller__backend="python",  # (the polish is switched off in Python: ``no_polish``)
        robot__torque_limits={"scale": 0.1, "below_gravity_ok": True},
    )


def test_a_failed_level_qp_is_reported_with_its_status(starved_cascade, no_polish, paper_robot):
    c = hqp.build_controller(starved_cascade)
    rng = np.random.default_rng(3)
    failures = 0
    for _ in range(10):
        q = rng.uniform(paper_robot.q_lower + 0.1, paper_robot.q_upper - 0.1)
        out = c.compute(1.0, q, rng.normal(scale=0.5, size=7), np.zeros(7), reported_torque(c))
        assert np.all(np.isfinite(out.tau_c))
        assert np.all(out.tau_c >= c.limits.lower) and np.all(out.tau_c <= c.limits.upper)
        if not out.solution.ok:
            failures += 1
            assert "not solved: ProxSuite PROXQP_MAX_ITER_REACHED" in out.solution.message
            failed = int(re.search(r"level (\d+) not solved", out.solution.message)[1])
            for delta in out.solution.deltas[failed:]:  # the levels below add nothing
                assert np.abs(delta).max() <= 1e-9
    assert failures >= 8  # one iteration is not enough: reported, not hidden


def test_a_run_counts_solver_failures_and_names_the_first(starved_cascade, no_polish):
    result = simulate(starved_cascade, duration=0.02)
    assert result.stable  # the fallback is within limits and finite: the run goes on
    ok = result.log["solver_ok"]
    assert ok.size == 20 and not ok.all()
    assert result.summary["solver_failures"] == int(np.sum(~ok))
    assert "ProxSuite PROXQP_MAX_ITER_REACHED" in result.summary["solver_first_failure"]
    assert result.summary["solver_first_failure"].startswith("t = ")


def test_limits_below_gravity_are_reported_as_a_saturated_top_level():
    limits = {"scale": 0.05, "below_gravity_ok": True}
    s = scenario(PAPER, controller__solver="cascade_qp", robot__torque_limits=limits)
    result = simulate(s, duration=0.01)
    assert result.summary["solver_failures"] == result.summary["ticks"] == 10
    assert "level 1 saturated" in result.summary["solver_first_failure"]
    assert "outside the limits" in result.summary["solver_first_failure"]


def test_the_projector_reports_no_failure(controller):
    q = np.deg2rad(PAPER["robot"]["q0_deg"])
    out = controller.compute(1.0, q, np.zeros(7))
    assert out.solution.ok and out.solution.message == ""


# -- a run that stops early keeps its log and says why ------------------------------------
DIVERGING = {  # no rotor inertia + RK4: the A7 mode diverges once the posture latches (0.1 s)
    "robot__armature": 0.0,
    "robot__joint_damping": 0.0,  # and no friction in the plant
    "simulation__integrator": "RK4",
    "controller__stack[2]__reference": {"type": "latch", "t_latch": 0.1},
    "events": [],
}


def _write(tmp_path, data: dict, name: str = "scenario.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def test_a_diverging_run_keeps_its_log_and_exits_nonzero(tmp_path):
    s = scenario(PAPER, **DIVERGING)
    config = _write(tmp_path, s.model_dump())
    out = tmp_path / "out"
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "hqp.apps.cli",
            "run",
            str(config),
            "--duration",
            "1.5",
            "--out",
            str(out),
            "--no-figures",
            "--quiet",
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert run.returncode == 1, run.stderr
    assert "Traceback" not in run.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stable"] is False
    reason = summary["stop_reason"]
    assert "A7" in reason and ("diverged" in reason or "controller stopped" in reason)
    assert reason in run.stderr
    log = np.load(out / "log.npz")
    ticks = summary["ticks"]
    assert 100 < ticks < 1500  # after the latch, before the end
    assert all(log[key].shape[0] == ticks for key in log.files)
    assert np.all(np.isfinite(log["q"])) and np.all(np.isfinite(log["tau_c"]))
    assert log["t"][-1] == pytest.approx((ticks - 1) * 1e-3)
    stopped_at = float(reason.split("t = ")[1].split(" s")[0])
    assert stopped_at == pytest.approx(ticks * 1e-3, abs=1.5e-3)


def test_an_interrupted_run_keeps_its_log(monkeypatch, tmp_path):
    interrupt_plant_at(monkeypatch, 31)
    config = _write(tmp_path, PAPER)
    out = tmp_path / "out"
    status = cli_main(["run", str(config), "--out", str(out), "--no-figures", "--quiet"])
    assert status == 130
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stop_reason"] == "interrupted at t = 0.030 s"
    assert summary["ticks"] == 30 and summary["interrupted"] and summary["stable"] is None
    assert np.load(out / "log.npz")["q"].shape == (30, 7)


def test_a_run_that_mujoco_resets_is_reported_as_diverged(monkeypatch, paper_scenario):
    """MuJoCo resets the state to q0 on a bad qacc; without a check the run would go on."""
    original = MujocoPlant.advance

    def advance(self):
        t = self.tick * self.period  # (the period's start)
        original(self)
        if t >= 0.0195:
            self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number += 1

    monkeypatch.setattr(MujocoPlant, "advance", advance)
    result = simulate(paper_scenario, duration=0.1)
    assert result.stop_reason == (
        "diverged at t = 0.021 s: MuJoCo found a bad qacc and reset the simulation"
    )
    assert result.summary["ticks"] == 21


# -- bad input to the commands that run ------------------------------------------------------
@pytest.mark.parametrize("command", [["run"], ["sweep", "--runs", "2"]])
@pytest.mark.parametrize(
    ("content", "words"),
    [
        (None, "cannot read the file"),
        ("robot: {model: iiwa7\n", "malformed YAML at line"),
        (
            yaml.safe_dump({**PAPER, "simulation": {**PAPER["simulation"], "timestep": 0.0}}),
            "simulation.timestep: Input should be greater than 0",
        ),
    ],
    ids=["missing file", "malformed YAML", "zero timestep"],
)
def test_commands_that_run_exit_2_on_bad_input_naming_the_file(
    tmp_path, capsys, command, content, words
):
    path = tmp_path / "bad.yaml"
    if content is not None:
        path.write_text(content)
    name, *options = command
    status = cli_main([name, str(path), *options, "--quiet", "--out", str(tmp_path / "out")])
    assert status == 2
    err = capsys.readouterr().err
    assert f"{path}: " in err and words in err, err
    assert "Traceback" not in err
    assert not (tmp_path / "out").exists()
