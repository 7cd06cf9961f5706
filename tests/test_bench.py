"""``hqp bench`` runs end to end on a tiny budget and writes well-formed output.

Nothing here is timed: benchmarks never run as tests; this only checks the outputs' shape.
"""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys

import pytest
import qpsolvers
import yaml
from conftest import CONFIGS, ROOT

LEVELS = (1, 3)
JOINTS = (7, 14)


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def test_bench_writes_well_formed_output(tmp_path):
    out = tmp_path / "bench"
    command = [
        sys.executable,
        "-m",
        "hqp.apps.cli",
        "bench",
        str(CONFIGS / "paper.yaml"),
        "--out",
        str(out),
        "--ticks",
        "200",
        "--warmup",
        "50",
        "--scaling-ticks",
        "30",
        "--levels",
        ",".join(map(str, LEVELS)),
        "--joints",
        ",".join(map(str, JOINTS)),
    ]
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "fastest correct" in done.stdout

    for name in ("bench.json", "bench.csv", "bench_ticks.png", "bench_qp.png", "bench_scaling.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name

    record = json.loads((out / "bench.json").read_text())
    for solver in ("projector", "cascade"):
        for stat in ("median", "p95", "max"):
            assert record[f"{solver}_tick_us_{stat}"] > 0
        for stage in ("update", "tasks", "solve", "other"):
            assert _finite(record[f"{solver}_{stage}_us_median"])
    # both backends side by side; the unprefixed keys are the default (compiled) backend's
    assert record["backend"] == "compiled"
    for solver in ("projector", "cascade"):
        assert record[f"{solver}_tick_us_median"] == record[f"compiled_{solver}_tick_us_median"]
        assert record[f"python_{solver}_tick_us_median"] > record[f"{solver}_tick_us_median"]
        assert record[f"{solver}_compiled_speedup"] > 1.0
        for stage in ("update", "tasks", "solve", "other"):  # timed inside the C++ tick
            assert record[f"compiled_{solver}_{stage}_us_median"] >= 0.0
    assert 0.0 < record["floor_us_median"] < record["projector_tick_us_median"]
    worst = record["cascade_tick_us_worst"]
    assert record["cascade_tick_us_median"] <= record["cascade_tick_us_p99"] <= worst
    assert {"projector (compiled)", "cascade_qp (python)"} <= set(record["tick_stages"])
    assert record["ticks"] == 200 and record["warmup"] == 50
    assert _finite(record["update_pinocchio_us_median"]) and _finite(
        record["update_coal_us_median"]
    )

    machine = record["machine"]
    assert machine["cpu"] and machine["cores"] >= 1
    for package in ("pin", "proxsuite", "mujoco", "coal", "qpsolvers", "numpy"):
        assert record["versions"][package], package

    qp = record["qp"]
    assert qp["qp_count"] == 200 * 3  # three levels per tick
    assert sum(qp["reference_kinds"].values()) == qp["qp_count"]
    backends = qp["backends"]
    # every backend of the `bench` extra that is installed here (the test extra has proxqp, daqp)
    wanted = {"proxqp", "osqp", "daqp", "quadprog", "clarabel", "piqp", "highs"}
    installed = wanted & set(qpsolvers.available_solvers)
    assert {"proxqp", "daqp"} <= installed
    assert installed | {
        "proxsuite_api_warm",
        "proxsuite_api_warm_keep_scaling",
        "proxsuite_api_cold",
    } <= set(backends)
    for name, entry in backends.items():
        assert _finite(entry["qp_max_abs_error"]), name
        assert isinstance(entry["correct"], bool) and entry["failed"] >= 0
        if name != "cascade (in the loop)":
            assert entry["qp_solve_us_median"] > 0, name
    fastest = record["fastest_correct_backend"]
    assert fastest is None or backends[fastest]["correct"]
    assert qp["capture_max_abs_diff_nm"] < 1e-6  # the rebuilt QPs are the cascade's

    scaling = record["scaling"]
    assert sorted(map(int, scaling["levels"])) == list(LEVELS)
    assert sorted(map(int, scaling["joints"])) == list(JOINTS)
    for axis in ("levels", "joints"):
        for entry in scaling[axis].values():
            for solver in ("projector", "cascade_qp"):
                assert entry[solver]["total"] > 0
        for solver in ("projector", "cascade_qp"):
            assert _finite(scaling["exponents"][f"{solver}_total_vs_{axis}"])

    with (out / "bench.csv").open() as f:
        rows = list(csv.DictReader(f))
    sections = {row["section"] for row in rows}
    assert {"tick", "qp", "scaling_levels", "scaling_joints"} <= sections
    for row in rows:
        if row["median_us"]:
            assert float(row["median_us"]) >= 0.0 and math.isfinite(float(row["median_us"]))


def _commanded(config: str, folder) -> str:
    """A copy of ``config`` whose observer integrates the commanded torque: the bench replays
    recorded states without the torque the drives report (see the next test)."""
    data = yaml.safe_load((CONFIGS / config).read_text())
    data["controller"]["external_torque"]["observer_torque"] = "commanded"
    path = folder / f"commanded_{config}"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def test_bench_of_a_stack_with_joint_limits_skips_only_the_shootout(tmp_path):
    """With joint limits every level QP has inequality rows, which the QP shoot-out does not
    cover: the ticks and the scaling are still measured, and the report says why."""
    from hqp.apps.bench import BenchOptions, run_benchmark

    options = BenchOptions(
        config=_commanded("lateral.yaml", tmp_path), out=str(tmp_path), ticks=20, warmup=5,
        scaling_ticks=10, levels=(1,), joints=(7,), plots=False,
    )  # fmt: skip
    record = run_benchmark(options)
    assert record["qp"]["skipped"].startswith("no level QP with only a box")
    assert record["fastest_correct_backend"] is None
    assert record["cascade_tick_us_median"] > 0 and record["projector_tick_us_median"] > 0


def test_bench_of_a_stack_whose_observer_integrates_the_reported_torque(tmp_path):
    from hqp.apps.bench import BenchOptions, run_benchmark

    options = BenchOptions(
        config=str(CONFIGS / "lateral.yaml"), out=str(tmp_path), ticks=20, warmup=5,
        scaling_ticks=10, levels=(1,), joints=(7,), plots=False,
    )  # fmt: skip
    assert run_benchmark(options)["projector_tick_us_median"] > 0


@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_replay_feeds_the_reported_torque_the_run_loop_fed(backend):
    """The bench times the ticks of the closed loop: replayed in order from tick 0 with the
    recorded echo of the applied torque, a fresh controller whose observer integrates it
    commands what the run commanded; with the echo left out (zeros) it does not."""
    import numpy as np

    import hqp
    from hqp.apps.bench.ticks import record_states, replay
    from hqp.config.build import build_controller
    from hqp.sim.run import simulate

    scenario = hqp.load_scenario(CONFIGS / "paper_improved.yaml")
    ticks = 300
    rec = record_states(scenario, ticks)
    logged = simulate(scenario, duration=ticks * scenario.simulation.control_period).log["tau_c"]
    assert rec.tau_applied is not None and np.abs(rec.tau_applied[1:]).max() > 1.0

    def commanded(recording):
        controller = build_controller(scenario, rec.solver, backend=backend)
        assert controller.external is not None and controller.external.needs_reported_torque
        out = np.empty((ticks, logged.shape[1]))
        replay(controller, recording, ticks, after=lambda k, o: out.__setitem__(k, o.tau_c))
        return out

    scale = np.abs(logged).max()
    assert np.abs(commanded(rec) - logged).max() <= 1e-9 * scale
    rec.tau_applied = np.zeros_like(rec.tau_applied)
    assert np.abs(commanded(rec) - logged).max() > 1e-2 * scale


@pytest.mark.parametrize("n", [7, 28])
@pytest.mark.parametrize("config", ["paper.yaml", "lateral.yaml"])
def test_the_synthetic_arms_time_a_solved_tick_whatever_the_scenarios_gains(config, n):
    """The joint-scaling rows: the synthetic stack takes the paper's gains, not the scenario's
    (lateral.yaml's retuned 5,000 N/m tip and 2,200 N/m RCM on the synthetic trajectory
    saturated the cascade's 1,000 N m box on 238 of 1,100 ticks at 7 joints, 521 at 28), so
    that every tick it times is solved in full, within the box, in the scenario's RCM form."""
    import importlib

    import numpy as np

    import hqp
    from hqp.apps.bench.settings import SYNTHETIC_TORQUE_LIMIT

    scaling = importlib.import_module("hqp.apps.bench.scaling")  # (the package exports a function)
    scenario = hqp.load_scenario(CONFIGS / config)
    rec, make = scaling.synthetic_run(n, 1100, 0, scenario)
    controller = make("cascade_qp")
    rcm = next(task for task in scenario.controller.stack if task.type == "rcm")
    assert controller.tasks[1].formulation == rcm.formulation
    peak = 0.0
    for k in range(rec.t.size):
        out = controller.compute(rec.t[k], rec.q[k], rec.qdot[k])
        assert out.solution.ok, (k, out.solution.message)
        peak = max(peak, float(np.abs(out.tau_c).max()))
    assert peak < 0.5 * SYNTHETIC_TORQUE_LIMIT


def test_the_report_names_the_scaling_points_whose_ticks_were_not_solved_in_full():
    from hqp.apps.bench.report import _scaling_lines

    def point(failures):
        return {
            s: {"total": 100.0, "solver_failures": failures} for s in ("projector", "cascade_qp")
        }

    record = {
        "scaling": {
            "ticks": 1000,
            "levels": {1: point(0)},
            "joints": {
                7: point(0),
                28: {**point(0), "cascade_qp": {"total": 1.0, "solver_failures": 12}},
            },
            "exponents": {},
            "linear_slopes": {},
        }
    }
    text = _scaling_lines([], record)
    assert text.splitlines()[-1] == (
        "ticks not solved in full (of 1000; their times are in the medians): "
        "joints 28 cascade_qp: 12"
    )
    record["scaling"]["joints"][28] = point(0)
    assert "not solved" not in _scaling_lines([], record)
