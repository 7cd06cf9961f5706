"""The robustness sweep: reproducible variants within their ranges, the same rows whatever runs
them (one process, a process pool, a Dask cluster), the table, summary and plot, the CLI."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import CONFIGS, ROOT, without_events

import hqp
import hqp.apps.sweep
import hqp.apps.sweep.runner
import hqp.sim.run
from hqp.apps.cli import main as cli_main
from hqp.apps.sweep import (
    IK_MARGIN,
    Perturbations,
    SweepError,
    make_variants,
    run_sweep,
    run_variant,
    summarize_sweep,
    write_sweep,
)
from hqp.apps.sweep.report import format_sweep_summary
from hqp.config.scenario import NoiseConfig
from hqp.sim.run import simulate

IMPROVED_PATH = CONFIGS / "paper_improved.yaml"
SHORT = 0.02  # [s] run length for the plumbing tests: 20 control ticks


@pytest.fixture(scope="module")
def improved():
    return hqp.load_scenario(IMPROVED_PATH)


def _without_timing(rows):
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


# -- the variants ---------------------------------------------------------------------------
def test_variants_are_reproducible_and_do_not_depend_on_the_count(improved):
    a = [v.parameters for v in make_variants(improved, 3, seed=5)]
    b = [v.parameters for v in make_variants(improved, 6, seed=5)]
    assert a == b[:3]
    assert a != [v.parameters for v in make_variants(improved, 3, seed=6)]


def test_variants_stay_within_their_ranges_and_leave_the_scenario_alone(improved):
    before = improved.model_dump()
    p = Perturbations()
    (event,) = improved.events
    for v in make_variants(improved, 20, seed=1):
        s = v.scenario
        me = s.controller.model_error
        assert 1 - p.mass_error <= me.mass_scale <= 1 + p.mass_error
        assert 1 - p.inertia_error <= me.inertia_scale <= 1 + p.inertia_error
        (e,) = s.events
        assert e.link in ("link_1", "link_2", "link_3", "link_4", "link_5", "link_6")
        assert abs(e.t_start - event.t_start) <= p.timing_s
        length = (e.t_end - e.t_start) / (event.t_end - event.t_start)
        assert p.length_scale[0] <= length <= p.length_scale[1]
        assert p.stiffness_scale[0] <= e.stiffness / event.stiffness <= p.stiffness_scale[1]
        assert p.depth_scale[0] <= e.depth / event.depth <= p.depth_scale[1]
        assert 2 * e.ramp <= e.t_end - e.t_start
        assert s.simulation.noise == NoiseConfig(
            q_std_deg=p.q_std_deg, qdot_std_deg_s=p.qdot_std_deg_s, seed=v.parameters["noise_seed"]
        )
        offset = np.subtract(s.scene.trocar, improved.scene.trocar)
        assert np.linalg.norm(offset) <= p.trocar_offset_m
        # everything else is the scenario's
        assert s.controller.stack[0] == improved.controller.stack[0]
        assert s.controller.external_torque == improved.controller.external_torque
        assert s.controller.compensation == improved.controller.compensation
        assert s.robot.armature == improved.robot.armature
    assert improved.model_dump() == before


def test_a_moved_trocar_moves_the_start_and_the_references_with_it(improved, paper_robot):
    model = paper_robot.pin_model
    data = model.createData()
    fid = model.getFrameId("tool_tip")

    def tip_pose(q_deg):
        pin.framesForwardKinematics(model, data, np.deg2rad(q_deg))
        return data.oMf[fid].translation.copy(), data.oMf[fid].rotation.copy()

    p0, R0 = tip_pose(improved.robot.q0_deg)
    tip = improved.controller.stack[1].reference
    D0 = hqp.build_controller(improved).state.shaft.distance
    for v in make_variants(improved, 5, seed=2):
        s = v.scenario
        offset = np.subtract(s.scene.trocar, improved.scene.trocar)
        assert np.linalg.norm(offset) > 1e-3
        p, R = tip_pose(s.robot.q0_deg)
        np.testing.assert_allclose(p, p0 + offset, atol=1e-8)  # the tool moved with the trocar
        np.testing.assert_allclose(R, R0, atol=1e-7)  # and kept its orientation
        q0 = np.deg2rad(s.robot.q0_deg)
        assert np.all(q0 >= paper_robot.q_lower + IK_MARGIN - 1e-12)
        assert np.all(q0 <= paper_robot.q_upper - IK_MARGIN + 1e-12)
        moved = s.controller.stack[1].reference
        np.testing.assert_allclose(moved.start, np.add(tip.start, offset), atol=1e-12)
        np.testing.assert_allclose(moved.goal, np.add(tip.goal, offset), atol=1e-12)
        # the shaft starts where it started relative to the trocar
        assert hqp.build_controller(s).state.shaft.distance == pytest.approx(D0, abs=1e-7)


def test_an_unreachable_trocar_range_is_an_error(improved):
    with pytest.raises(SweepError, match="no reachable trocar within 100"):
        make_variants(improved, 1, perturbations=Perturbations(trocar_offset_m=100.0))


@pytest.mark.parametrize(
    ("changes", "words"),
    [
        ({"stiffness_scale": (2.0, 1.0)}, "stiffness_scale must be (lo, hi)"),
        ({"mass_error": 1.0}, "mass_error must be in [0, 1)"),
        ({"q_std_deg": -1.0}, "q_std_deg must be a finite number >= 0"),
        ({"timing_s": float("nan")}, "timing_s must be a finite number >= 0"),
    ],
)
def test_bad_perturbations_are_errors(changes, words):
    with pytest.raises(SweepError) as info:
        Perturbations(**changes)
    assert words in str(info.value)


def test_unknown_links_and_bad_counts_are_errors(improved):
    with pytest.raises(SweepError, match="links without collision geometry"):
        make_variants(improved, 1, perturbations=Perturbations(links=("link_9",)))
    with pytest.raises(SweepError, match="at least 1"):
        make_variants(improved, 0)
    with pytest.raises(SweepError, match="seed must be >= 0"):
        make_variants(improved, 1, seed=-1)
    with pytest.raises(SweepError, match="workers must be at least 1"):
        run_sweep(improved, 1, workers=0)
    with pytest.raises(SweepError, match="duration must be a finite number of seconds > 0"):
        run_sweep(improved, 1, duration=0.0)


# -- measurement noise ----------------------------------------------------------------------
def _noisy(scenario, **noise):
    sim = scenario.simulation.model_copy(update={"noise": NoiseConfig(**noise)})
    return scenario.model_copy(update={"simulation": sim})


def test_measurement_noise_is_seeded_and_reaches_the_controller_only(paper_scenario):
    runs = [
        simulate(_noisy(paper_scenario, q_std_deg=0.01, qdot_std_deg_s=0.5, seed=s), duration=SHORT)
        for s in (1, 1, 2)
    ]
    clean = simulate(paper_scenario, duration=SHORT)
    np.testing.assert_array_equal(runs[0].log["tau_c"], runs[1].log["tau_c"])  # reproducible
    assert np.abs(runs[0].log["tau_c"] - runs[2].log["tau_c"]).max() > 1e-3  # seeded
    # the log holds the plant's true state: the first tick is q0 exactly, noise or not
    np.testing.assert_array_equal(runs[0].log["q"][0], clean.log["q"][0])
    assert np.abs(runs[0].log["tau_c"][0] - clean.log["tau_c"][0]).max() > 1e-3
    zero = simulate(_noisy(paper_scenario, seed=3), duration=SHORT)  # zero std: no change
    np.testing.assert_array_equal(zero.log["tau_c"], clean.log["tau_c"])


@pytest.mark.parametrize(
    ("noise", "path", "words"),
    [
        ({"q_std_deg": -0.1}, "simulation.noise.q_std_deg", "greater than or equal to 0"),
        ({"qdot_std_deg_s": float("inf")}, "simulation.noise.qdot_std_deg_s", "finite"),
        ({"q_std": 0.1}, "simulation.noise.q_std", "unknown key"),
        ({"seed": 1.5}, "simulation.noise.seed", "valid integer"),
    ],
)
def test_bad_noise_configs_name_the_key(noise, path, words):
    data = yaml.safe_load(IMPROVED_PATH.read_text())
    data["simulation"]["noise"] = noise
    with pytest.raises(hqp.ConfigError) as info:
        hqp.parse_scenario(data, "noisy.yaml")
    (problem,) = info.value.problems
    assert problem[0] == path and words in problem[1], problem


# -- running a sweep ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def serial(improved):
    return run_sweep(improved, 3, workers=1, seed=4, duration=SHORT, progress=False)


def test_a_serial_sweep_gives_one_row_per_run(serial):
    assert [r["run"] for r in serial.rows] == [0, 1, 2]
    for row in serial.rows:
        assert row["stable"] and row["stop_reason"] == "completed" and not row["error"]
        assert row["simulated_s"] == pytest.approx(SHORT)
        assert 0.0 <= row["rcm_distance_max_m"] < 2e-3
    s = serial.summary
    assert (s["runs"], s["finished"], s["stable"], s["errors"]) == (3, 3, 3, 0)
    assert s["backend"] == "serial" and s["duration_s"] == SHORT and not s["interrupted"]


def test_process_pool_and_dask_give_the_same_rows_as_one_process(improved, serial):
    from distributed import Client, LocalCluster

    pool = run_sweep(improved, 3, workers=2, seed=4, duration=SHORT, progress=False)
    assert pool.summary["backend"] == "processes"
    assert _without_timing(pool.rows) == _without_timing(serial.rows)
    with LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        by_address = run_sweep(
            improved, 3, seed=4, duration=SHORT, dask=cluster.scheduler_address, progress=False
        )
        with Client(cluster) as client:
            by_client = run_sweep(improved, 2, seed=4, duration=SHORT, dask=client, progress=False)
    assert by_address.summary["backend"] == "dask"
    assert _without_timing(by_address.rows) == _without_timing(serial.rows)
    assert _without_timing(by_client.rows) == _without_timing(serial.rows[:2])


def test_an_unreachable_dask_scheduler_is_a_clear_error(improved, monkeypatch, capsys):
    monkeypatch.setattr(hqp.apps.sweep.runner, "DASK_CONNECT_TIMEOUT", "1s")
    status = cli_main(
        ["sweep", str(IMPROVED_PATH), "--runs", "1", "--dask", "tcp://127.0.0.1:9", "--quiet"]
    )
    assert status == 2
    assert "cannot connect to the Dask scheduler at 'tcp://127.0.0.1:9'" in capsys.readouterr().err


def test_the_table_summary_and_plot_are_written(serial, tmp_path):
    paths = write_sweep(serial, tmp_path)
    assert [p.name for p in paths] == ["sweep.csv", "sweep_summary.json", "sweep.png"]
    with (tmp_path / "sweep.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [int(r["run"]) for r in rows] == [0, 1, 2]
    assert float(rows[1]["rcm_distance_max_m"]) == serial.rows[1]["rcm_distance_max_m"]
    for column in ("mass_scale", "event0_link", "trocar_offset_x_mm", "noise_seed", "stable"):
        assert column in rows[0]
    summary = json.loads((tmp_path / "sweep_summary.json").read_text())
    assert (
        summary["share_within_threshold_and_stable"]
        == serial.summary["share_within_threshold_and_stable"]
    )
    assert (tmp_path / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _row(run, stable, D, tip=1e-3, error=False):
    return {
        "run": run,
        "stable": stable,
        "stop_reason": "completed" if stable else "diverged at t = 1.000 s: ...",
        "rcm_distance_max_m": D,
        "rcm_distance_max_collision_m": D,
        "tooltip_error_max_m": tip,
        "tooltip_error_rms_m": None if tip is None else tip / 2,
        "posture_recovery_error_deg": 0.1,
        "solver_failures": 2,
        "error": error,
    }


def test_the_summary_counts_shares_of_all_runs_and_statistics_of_stable_ones():
    rows = [
        _row(0, True, 0.5e-3),
        _row(1, True, 1.0e-3),
        _row(2, True, 3.0e-3, tip=5e-3),
        _row(3, False, 0.2e-3),  # unstable: not within, whatever its D
        _row(4, False, None, None, error=True),
    ]
    s = summarize_sweep(rows, runs=5, threshold_m=1e-3)
    assert (s["stable"], s["unstable"], s["errors"]) == (3, 2, 1)
    assert s["within_threshold_and_stable"] == 2
    assert s["share_within_threshold_and_stable"] == pytest.approx(0.4)
    assert s["share_stable"] == pytest.approx(0.6)
    assert s["rcm_distance_max_m"]["median"] == pytest.approx(1.0e-3)
    assert s["rcm_distance_max_m"]["max"] == pytest.approx(3.0e-3)
    assert s["rcm_distance_max_m"]["p95"] == pytest.approx(np.percentile([0.5, 1, 3], 95) * 1e-3)
    assert s["tooltip_error_max_m"]["max"] == pytest.approx(5e-3)
    assert s["solver_failures"] == 10
    assert [r["run"] for r in s["unstable_runs"]] == [3, 4]


def test_a_run_that_raises_is_a_row_not_a_crash(improved, monkeypatch, tmp_path, capsys):
    def broken(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr(hqp.sim.run, "simulate", broken)
    (variant,) = make_variants(improved, 1)
    row = run_variant(variant)
    assert row["error"] and not row["stable"]
    assert row["stop_reason"] == "error: RuntimeError: boom"
    status = cli_main(
        [
            "sweep",
            str(IMPROVED_PATH),
            "--runs",
            "2",
            "--workers",
            "1",
            "--out",
            str(tmp_path),
            "--quiet",
        ]
    )
    assert status == 1
    assert "2 runs raised an error" in capsys.readouterr().err
    assert len(list(csv.DictReader((tmp_path / "sweep.csv").open()))) == 2


def test_an_interrupted_sweep_keeps_the_runs_that_finished(improved, monkeypatch, tmp_path, capsys):
    real = hqp.apps.sweep.run_variant

    def interrupted_at_run_2(variant, duration=None, solver=None):
        row = real(variant, SHORT, solver)
        if variant.index == 2:
            row["stop_reason"] = "interrupted at t = 0.010 s"  # what simulate() reports
        return row

    monkeypatch.setattr(hqp.apps.sweep.runner, "run_variant", interrupted_at_run_2)
    status = cli_main(
        [
            "sweep",
            str(IMPROVED_PATH),
            "--runs",
            "4",
            "--workers",
            "1",
            "--out",
            str(tmp_path),
            "--quiet",
        ]
    )
    assert status == 130
    summary = json.loads((tmp_path / "sweep_summary.json").read_text())
    assert summary["interrupted"] and (summary["runs"], summary["finished"]) == (4, 2)
    assert summary["not_run"] == 2 and summary["unstable"] == 0  # (the 2 not run are neither)
    assert summary["share_stable"] == 1.0  # of the runs that finished
    assert len(list(csv.DictReader((tmp_path / "sweep.csv").open()))) == 2
    err = capsys.readouterr().err
    assert "the table and the summary hold the 2 runs that finished, 2 did not run" in err


# -- the CLI --------------------------------------------------------------------------------
def test_cli_sweep_writes_the_table_and_prints_the_summary(tmp_path):
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "hqp.apps.cli",
            "sweep",
            str(without_events(IMPROVED_PATH, tmp_path)),  # (SHORT: before the collision)
            "--runs",
            "2",
            "--workers",
            "1",
            "--duration",
            str(SHORT),
            "--seed",
            "7",
            "--out",
            str(tmp_path),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert run.returncode == 0, run.stderr
    assert "D <= 1 mm and stable: 2 of 2 (100.0 %)" in run.stdout
    assert (tmp_path / "sweep.csv").exists() and (tmp_path / "sweep.png").exists()


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--runs", "0"], "--runs must be at least 1"),
        (["--runs", "2", "--workers", "0"], "--workers must be at least 1"),
        (["--runs", "2", "--duration", "-1"], "--duration: must be a finite number of seconds > 0"),
    ],
)
def test_cli_sweep_bad_arguments_exit_2(args, words, tmp_path, capsys):
    status = cli_main(["sweep", str(IMPROVED_PATH), *args, "--quiet", "--out", str(tmp_path)])
    assert status == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err
    assert not (tmp_path / "sweep.csv").exists()


def test_cli_sweep_bad_config_exits_2_naming_the_file_and_key(tmp_path):
    data = yaml.safe_load(IMPROVED_PATH.read_text())
    data["simulation"]["noise"] = {"q_std_deg": -1.0}
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data))
    run = subprocess.run(
        [sys.executable, "-m", "hqp.apps.cli", "sweep", str(bad), "--runs", "2", "--quiet"],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert run.returncode == 2 and "Traceback" not in run.stderr
    assert f"{bad}: simulation.noise.q_std_deg:" in run.stderr


def test_a_circles_radius_and_phase_are_drawn_through_its_start():
    from hqp.tasks.references import circle_start

    scenario = hqp.load_scenario(CONFIGS / "lateral.yaml")
    original = scenario.controller.stack[1].reference.segments[1]
    variants = make_variants(scenario, 3, seed=4)
    radii = set()
    for variant in variants:
        circle = variant.scenario.controller.stack[1].reference.segments[1]
        shift = [variant.parameters[f"trocar_offset_{a}_mm"] / 1e3 for a in "xyz"]
        np.testing.assert_allclose(
            circle_start(circle), circle_start(original) + np.array(shift), atol=1e-12
        )
        assert 0.5 * original.radius <= circle.radius <= 1.5 * original.radius
        radii.add(round(circle.radius, 9))
    assert len(radii) == 3


# -- the real-arm conditions ------------------------------------------------------------------
#: run 0 of ``make_variants(paper_improved, n, seed=0)`` as drawn before the real-arm ranges
#: existed (recorded from that code): with them at zero a sweep draws exactly this
RUN0_BEFORE_REAL_ARM = {
    "event0_t_start": 2.816337152385498, "event0_t_end": 4.2592747052683775,
    "event0_stiffness": 40.83051255089257, "event0_depth": 0.012512061708653866,
    "event0_link": "link_6", "mass_scale": 1.0296076195174566,
    "inertia_scale": 0.9113354484061204, "q_std_deg": 0.01, "qdot_std_deg_s": 0.5,
    "noise_seed": 908334821, "trocar_offset_x_mm": 17.924673760004964,
    "trocar_offset_y_mm": 4.840558170699908, "trocar_offset_z_mm": 21.582849062474722,
}  # fmt: skip
REAL_ARM_KEYS = ("command_latency_ms", "packet_loss", "loss_seed", "payload_error_kg")


def test_zero_real_arm_ranges_draw_todays_variants(improved):
    default = make_variants(improved, 3, seed=0)
    drawn = default[0].parameters
    assert drawn.keys() == RUN0_BEFORE_REAL_ARM.keys()
    for key, value in RUN0_BEFORE_REAL_ARM.items():
        assert drawn[key] == (pytest.approx(value, rel=1e-12) if isinstance(value, float)
                              else value), key  # fmt: skip
    zeros = Perturbations(latency_ms=(0.0, 0.0), packet_loss=0.0, coulomb_friction=0.0,
                          payload_error=0.0, max_burst=5)  # fmt: skip
    explicit = make_variants(improved, 3, seed=0, perturbations=zeros)
    for a, b in zip(default, explicit, strict=True):
        assert a.parameters == b.parameters
        assert a.scenario == b.scenario
        assert a.scenario.simulation.link == improved.simulation.link  # (nothing set)
        assert a.scenario.simulation.plant == improved.simulation.plant


def test_real_arm_draws_come_after_the_others_and_stay_within_their_ranges(improved):
    data = improved.model_dump()
    data["robot"]["payload"] = {"mass": 0.8, "com": [0.0, 0.0, 0.06]}
    with_payload = hqp.parse_scenario(data, "payload")
    real = Perturbations(**hqp.apps.sweep.REAL_ARM)
    plain = make_variants(with_payload, 20, seed=0)
    varied = make_variants(with_payload, 20, seed=0, perturbations=real)
    seeds, latencies = set(), set()
    for a, b in zip(plain, varied, strict=True):
        # everything drawn before is the same draw
        assert {k: v for k, v in b.parameters.items() if k in a.parameters} == a.parameters
        p, link, plant = b.parameters, b.scenario.simulation.link, b.scenario.simulation.plant
        assert p["command_latency_ms"] in (0.0, 1.0, 2.0, 3.0)
        assert link.command_latency == round(p["command_latency_ms"])
        assert 0.0 <= p["packet_loss"] <= 0.01 and link.packet_loss == p["packet_loss"]
        assert link.max_burst == 3 and link.seed == p["loss_seed"]
        friction = plant.coulomb_friction
        assert len(friction) == 7 and all(0.0 <= f <= 1.0 for f in friction)
        assert [p[f"coulomb_friction_A{j}_nm"] for j in range(1, 8)] == friction
        assert abs(p["payload_error_kg"]) <= 0.2 * 0.8
        assert plant.payload_error.mass == p["payload_error_kg"]
        seeds.add(p["loss_seed"])
        latencies.add(p["command_latency_ms"])
    assert len(seeds) == 20 and latencies == {0.0, 1.0, 2.0, 3.0}


def test_a_real_arm_draw_without_a_payload_varies_no_payload(improved):
    data = improved.model_dump()
    data["robot"]["payload"] = None  # (the shipped file carries 1 kg)
    bare = hqp.parse_scenario(data, "no payload")
    (variant,) = make_variants(bare, 1, perturbations=Perturbations(payload_error=0.2))
    assert variant.parameters["payload_error_kg"] == 0.0
    assert variant.scenario.simulation.plant.payload_error.mass == 0.0
    assert not any(key in variant.parameters for key in REAL_ARM_KEYS[:3])


@pytest.mark.parametrize(
    ("changes", "words"),
    [
        ({"latency_ms": (2.0, 1.0)}, "latency_ms must be (lo, hi) with 0 <= lo <= hi"),
        ({"packet_loss": 0.7}, "packet_loss must be in [0, 0.6667]"),
        ({"packet_loss": 0.6, "max_burst": 1}, "packet_loss must be in [0, 0.5]"),
        ({"max_burst": 0}, "max_burst must be a whole number >= 1"),
        ({"coulomb_friction": -1.0}, "coulomb_friction must be a finite number >= 0"),
        ({"payload_error": 1.0}, "payload_error must be in [0, 1)"),
    ],
)
def test_bad_real_arm_ranges_are_errors(changes, words):
    with pytest.raises(SweepError) as info:
        Perturbations(**changes)
    assert words in str(info.value)


def test_a_latency_range_must_be_whole_control_periods(improved):
    with pytest.raises(SweepError, match=r"must be whole control periods \(1 ms\)"):
        make_variants(improved, 1, perturbations=Perturbations(latency_ms=(0.0, 1.5)))


def test_cli_sweep_real_arm_records_the_draws(tmp_path):
    status = cli_main(
        ["sweep", str(without_events(IMPROVED_PATH, tmp_path)), "--runs", "2", "--workers", "1",
         "--duration", str(SHORT), "--real-arm", "--coulomb", "0.5", "--out", str(tmp_path),
         "--quiet"]
    )  # fmt: skip
    assert status == 0
    with (tmp_path / "sweep.csv").open() as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        assert 0.0 <= float(row["packet_loss"]) <= 0.01
        assert float(row["command_latency_ms"]) in (0.0, 1.0, 2.0, 3.0)
        assert all(0.0 <= float(row[f"coulomb_friction_A{j}_nm"]) <= 0.5 for j in range(1, 8))
    summary = json.loads((tmp_path / "sweep_summary.json").read_text())
    assert summary["perturbations"]["coulomb_friction"] == 0.5
    assert summary["perturbations"]["latency_ms"] == [0.0, 3.0]
    assert cli_main(["sweep", str(IMPROVED_PATH), "--runs", "1", "--latency-ms", "0,1.5",
                     "--out", str(tmp_path / "x"), "--quiet"]) == 2  # fmt: skip


def test_the_summary_says_which_runs_fail_and_why():
    rows = [
        _row(0, True, 0.5e-3, 1e-3),
        _row(1, True, 1.5e-3, 1e-3),
        _row(2, False, None, None),
        _row(3, True, 0.5e-3, 1e-3) | {"joint_limit_excess_max_deg": 0.77,
                                       "joint_limit_margin_min_joint": "A4"},
        _row(4, True, 0.5e-3, 1e-3) | {"joint_velocity_ratio_max": 1.38,
                                       "joint_velocity_ratio_joint": "A5"},
    ]  # fmt: skip
    s = summarize_sweep(rows, runs=5, threshold_m=1e-3)
    assert s["within_threshold_stable_and_in_range"] == 1
    why = {r["run"]: r["why"] for r in s["failed_runs"]}
    assert why == {
        1: "D 1.5 mm",
        2: rows[2]["stop_reason"],
        3: "A4 0.77 deg beyond its range",
        4: "A5 at 1.38 x its velocity limit",
    }
    text = format_sweep_summary(s)
    assert "run 3: A4 0.77 deg beyond its range" in text and "run 0:" not in text
