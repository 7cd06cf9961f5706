"""The command line on inputs a new user gives it: each ends in one line on stderr and exit 2
(bad input, found before anything runs) or 1 (a run that failed), never a traceback.

Where the simulation is not the point it is replaced by a stand-in that fails the test if it
is called: these refusals must come before any run starts.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import CONFIGS, ROOT, interrupt_plant_at

import hqp
import hqp.apps.bench
import hqp.apps.compare
import hqp.sim.run
from hqp.apps.bench.report import _load
from hqp.apps.bench.settings import BenchError, BenchOptions
from hqp.apps.cli import build_parser, main
from hqp.apps.sweep import summarize_sweep
from hqp.sim.run import RunResult

PAPER = CONFIGS / "paper.yaml"  # a collision on link_3 from 3 s to 4 s
COMMANDS = {
    "run": ["run", str(PAPER)],
    "compare": ["compare", str(PAPER)],
    "sweep": ["sweep", str(PAPER), "--runs", "2", "--workers", "1"],
}


@pytest.fixture
def no_run(monkeypatch):
    """Fail the test if a simulation starts (run, compare, sweep and bench's recording)."""

    def refuse(*args, **kwargs):
        raise AssertionError("a simulation started")

    monkeypatch.setattr(hqp.sim.run, "simulate", refuse)
    monkeypatch.setattr(hqp.apps.compare, "simulate", refuse)
    monkeypatch.setattr(hqp.apps.bench, "record_states", refuse)


def _one_line(capsys) -> str:
    """What the command printed on stderr: exactly one line, no traceback."""
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    return err


def _fake_result(stop_reason: str = "completed") -> RunResult:
    """A run's result without a simulation: ten ticks of nothing."""
    summary = {"stable": stop_reason == "completed", "interrupted": False}
    summary["stop_reason"] = stop_reason
    return RunResult("paper", "projector", {"t": np.zeros(10)}, summary, stop_reason)


# -- --version --------------------------------------------------------------------------------
def test_version(capsys):
    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0
    assert capsys.readouterr().out.strip() == f"hqp {hqp.__version__}"


# -- a config that is not text ----------------------------------------------------------------
@pytest.mark.parametrize(
    "content",
    [b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe", "name: caf\xe9\n".encode("latin-1")],
    ids=["binary", "latin-1"],
)
@pytest.mark.parametrize("command", ["check", "run"])
def test_a_config_that_is_not_utf8_text_exits_2(tmp_path, capsys, no_run, content, command):
    path = tmp_path / "config.yaml"
    path.write_bytes(content)
    options = [] if command == "check" else ["--quiet", "--out", str(tmp_path / "out")]
    assert main([command, str(path), *options]) == 2
    err = _one_line(capsys)
    assert f"{path}: not a YAML text file" in err and "is not UTF-8" in err
    assert not (tmp_path / "out").exists()


# -- --duration -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("duration", "words"),
    [
        ("nan", "--duration: must be a finite number of seconds > 0, got nan"),
        ("inf", "--duration: must be a finite number of seconds > 0, got inf"),
        ("-2", "--duration: must be a finite number of seconds > 0, got -2"),
        ("0", "--duration: must be a finite number of seconds > 0, got 0"),
        ("1e-5", "--duration: 1e-05 s is shorter than one control period (0.001 s)"),
        ("1e7", "--duration: the log of 10,000,000,000 ticks would take"),
        ("1e300", "--duration: the log of 1e+303 ticks would take"),
        ("1e306", "--duration: 1e+306 s is more control periods (0.001 s) than can be counted"),
    ],
)
@pytest.mark.parametrize("command", list(COMMANDS))
def test_a_bad_duration_exits_2_before_anything_runs(
    tmp_path, capsys, no_run, command, duration, words
):
    out = tmp_path / "out"
    argv = [*COMMANDS[command], "--duration", duration, "--quiet", "--out", str(out)]
    assert main(argv) == 2
    err = _one_line(capsys)
    assert err.startswith(f"hqp {command}: {PAPER}: ") and words in err, err
    assert not out.exists()


def test_a_duration_beyond_memory_says_how_long_a_run_may_be(tmp_path, capsys, no_run):
    assert main(["run", str(PAPER), "--duration", "1e7", "--out", str(tmp_path / "o")]) == 2
    err = _one_line(capsys)
    assert "of the memory available" in err and "s on this machine" in err


def test_bench_refuses_a_recording_beyond_memory(tmp_path, capsys, no_run):
    argv = ["bench", str(PAPER), "--ticks", "10000000000", "--out", str(tmp_path / "out")]
    assert main(argv) == 2
    err = _one_line(capsys)
    assert "--warmup + --ticks: the log of 10,000,000,500 ticks would take" in err
    assert not (tmp_path / "out").exists()


# -- a duration and the collision windows: the file's rule -----------------------------------
@pytest.mark.parametrize("command", list(COMMANDS))
def test_a_duration_that_ends_before_a_collision_exits_2(tmp_path, capsys, no_run, command):
    argv = [*COMMANDS[command], "--duration", "2", "--quiet", "--out", str(tmp_path / "out")]
    assert main(argv) == 2
    err = _one_line(capsys)
    assert (
        f"{PAPER}: --duration: 2 s ends before events[0] (link3_contact on link_3) starts at 3 s"
        in err
    )


def test_the_same_window_in_the_file_is_refused_alike(tmp_path, capsys):
    data = yaml.safe_load(PAPER.read_text())
    data["simulation"]["duration"] = 2.0
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["check", str(path)]) == 2
    assert f"{path}: events[0].t_start: starts after the end of the simulation" in _one_line(capsys)


def test_a_duration_that_ends_during_a_collision_says_so(tmp_path, capsys, monkeypatch):
    seen = {}

    def simulate(scenario, **kwargs):
        seen["duration"] = scenario.simulation.duration
        return _fake_result()

    monkeypatch.setattr(hqp.sim.run, "simulate", simulate)
    monkeypatch.setattr(hqp.apps.outdir, "write_outputs", lambda *args, **kwargs: [])
    argv = ["run", str(PAPER), "--duration", "3.5", "--quiet", "--out", str(tmp_path)]
    assert main(argv) == 0
    assert seen["duration"] == 3.5
    err = _one_line(capsys)
    assert "events[0] (link3_contact on link_3, 3-4 s) is cut short: the run ends at 3.5 s" in err


# -- --out ------------------------------------------------------------------------------------
def _bad_out(tmp_path: Path, kind: str) -> tuple[Path, str]:
    """An --out that cannot be used, and what the refusal says."""
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder")
    if kind == "a file":
        return a_file, "exists and is not a folder"
    if kind == "under a file":
        return a_file / "out", "cannot create the folder: Not a directory"
    read_only = tmp_path / "read_only"
    read_only.mkdir()
    read_only.chmod(0o555)
    return read_only / "out", "cannot create the folder: Permission denied"


@pytest.mark.parametrize("kind", ["a file", "under a file", "read-only"])
@pytest.mark.parametrize("command", [*COMMANDS, "bench"])
def test_a_bad_out_exits_2_before_anything_runs(tmp_path, capsys, no_run, command, kind):
    if kind == "read-only" and os.geteuid() == 0:
        pytest.skip("root writes in a read-only folder (see the write-probe test below)")
    out, words = _bad_out(tmp_path, kind)
    argv = COMMANDS.get(command, ["bench", str(PAPER)])
    assert main([*argv, "--quiet" if command != "bench" else "--no-plots", "--out", str(out)]) == 2
    err = _one_line(capsys)
    assert f"hqp {command}: --out {out}: {words}" in err, err


def test_out_is_probed_by_writing_a_file(tmp_path, capsys, no_run, monkeypatch):
    import tempfile

    def denied(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "TemporaryFile", denied)
    assert main(["run", str(PAPER), "--quiet", "--out", str(tmp_path / "out")]) == 2
    err = _one_line(capsys)
    assert f"--out {tmp_path / 'out'}: cannot write in the folder: Permission denied" in err


def test_compare_checks_the_solvers_subfolders(tmp_path, capsys, no_run):
    (tmp_path / "projector").write_text("a file where a folder goes")
    assert main(["compare", str(PAPER), "--quiet", "--out", str(tmp_path)]) == 2
    assert f"--out {tmp_path / 'projector'}: exists and is not a folder" in _one_line(capsys)


def test_outputs_that_cannot_be_written_after_a_run_exit_1(tmp_path, capsys, monkeypatch):
    def full(*args, **kwargs):
        raise OSError(28, "No space left on device", str(tmp_path / "log.npz"))

    monkeypatch.setattr(hqp.sim.run, "simulate", lambda *args, **kwargs: _fake_result())
    monkeypatch.setattr(hqp.apps.outdir, "write_outputs", full)
    assert main(["run", str(PAPER), "--quiet", "--out", str(tmp_path)]) == 1
    assert "No space left on device" in _one_line(capsys)


# -- overwriting ------------------------------------------------------------------------------
def test_run_says_when_it_overwrites_an_earlier_run(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(hqp.sim.run, "simulate", lambda *args, **kwargs: _fake_result())
    monkeypatch.setattr(hqp.apps.outdir, "write_outputs", lambda *args, **kwargs: [])
    assert main(["run", str(PAPER), "--quiet", "--out", str(tmp_path)]) == 0
    assert capsys.readouterr().err == ""  # (an empty folder: nothing to say)
    (tmp_path / "summary.json").write_text("{}")
    assert main(["run", str(PAPER), "--quiet", "--out", str(tmp_path)]) == 0
    assert _one_line(capsys) == f"hqp run: overwriting the earlier run in {tmp_path}/"


# -- interrupted ------------------------------------------------------------------------------
def test_an_interrupted_run_says_interrupted_not_unstable(tmp_path, capsys, monkeypatch):
    result = _fake_result("interrupted at t = 0.030 s")
    result.summary.update(stable=None, interrupted=True)
    monkeypatch.setattr(hqp.sim.run, "simulate", lambda *args, **kwargs: result)
    monkeypatch.setattr(hqp.apps.outdir, "write_outputs", lambda *args, **kwargs: [])
    assert main(["run", str(PAPER), "--quiet", "--out", str(tmp_path)]) == 130
    err = _one_line(capsys)
    assert err == "hqp run: interrupted at t = 0.030 s; the log holds the ticks before"


def test_an_interrupted_compare_does_not_start_the_second_solver(tmp_path, capsys, monkeypatch):
    solvers = []

    def simulate(scenario, solver=None, **kwargs):
        solvers.append(solver)
        result = _fake_result("interrupted at t = 0.030 s")
        result.summary.update(stable=None, interrupted=True)
        return result

    monkeypatch.setattr(hqp.apps.compare, "simulate", simulate)
    assert main(["compare", str(PAPER), "--quiet", "--out", str(tmp_path)]) == 130
    assert solvers == ["projector"]
    assert _one_line(capsys) == "hqp compare: interrupted"


def test_an_interrupted_sweep_reports_over_the_runs_that_finished():
    row = {"rcm_distance_max_m": 1e-4, "rcm_distance_max_collision_m": 1e-4}
    row.update(tooltip_error_max_m=1e-3, tooltip_error_rms_m=1e-4)
    row.update(posture_recovery_error_deg=0.1, solver_failures=0)
    rows = [{**row, "run": 0, "stable": True}, {**row, "run": 1, "stable": False}]
    rows[1]["stop_reason"] = "diverged at t = 1.000 s"
    s = summarize_sweep(rows, runs=10)
    assert (s["runs"], s["finished"], s["not_run"], s["stable"], s["unstable"]) == (10, 2, 8, 1, 1)
    assert s["share_stable"] == pytest.approx(0.5)  # of the 2 that finished, not of the 10
    assert summarize_sweep([], runs=10)["share_stable"] is None


# -- bench ------------------------------------------------------------------------------------
def test_bench_writes_outside_the_tracked_tree_by_default():
    assert build_parser().parse_args(["bench"]).out == BenchOptions().out == "runs/bench"
    if shutil.which("git") is None:
        pytest.skip("no git")
    ignored = subprocess.run(["git", "check-ignore", "-q", "runs/bench/bench.json"], cwd=ROOT)
    assert ignored.returncode == 0  # (.gitignore: runs/)


def test_bench_names_the_qp_backends_it_leaves_out(tmp_path, capsys, monkeypatch):
    def stop(*args, **kwargs):
        raise BenchError("stopped here")

    monkeypatch.setattr(hqp.apps.bench, "installed_backends", lambda: ["proxqp", "daqp"])
    monkeypatch.setattr(hqp.apps.bench, "record_states", stop)
    assert main(["bench", str(PAPER), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert (
        "QP shootout over the installed backends only; not installed: osqp, quadprog, "
        "clarabel, piqp, highs (pip install 'hqp[bench]' for all of them)" in err
    )


def test_bench_prints_the_load_average_as_text():
    assert _load((1.0, 0.5, 0.25)) == "1.00, 0.50, 0.25 over 1, 5, 15 min"
    assert _load(None) == "unknown"


def test_the_summary_of_an_interrupted_run_is_not_unstable(paper_scenario, monkeypatch):
    interrupt_plant_at(monkeypatch, 11)
    result = hqp.sim.run.simulate(paper_scenario, duration=0.05)
    assert result.interrupted and not result.stable
    assert result.summary["stable"] is None and result.summary["interrupted"] is True
    assert json.loads(json.dumps(result.summary))["stop_reason"] == "interrupted at t = 0.010 s"


def test_the_memory_refusal_reads_whole_for_short_and_long_limits(monkeypatch):
    monkeypatch.setattr(hqp.sim.run, "available_memory", lambda: 2**30)
    assert hqp.sim.run.log_memory_problem(100, 2**20, 1e-3) is None  # 100 MiB of 1 GiB
    for tick_bytes, most in ((2**20, "0.256 s"), (2**10, "262 s")):
        problem = hqp.sim.run.log_memory_problem(10**7, tick_bytes, 1e-3, copies=2)
        assert problem is not None and problem.startswith("the log of 10,000,000 ticks")
        assert "(2 runs at once), more than 50% of the memory available (1.0 GiB)" in problem
        assert problem.endswith(f"at most {most} on this machine"), problem
