"""Outputs that are whole or absent (``hqp.core.files``): a write that fails part-way leaves no
file, neither under its name nor under a temporary one, the command says which file in which
folder and why in one line and exits 1; a run's folder never holds a summary.json whose log.npz
is missing or truncated; SIGTERM stops a run as Ctrl-C does (the log up to there, exit 130).
"""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import CONFIGS, ROOT

import hqp.apps.cli
import hqp.core.files
from hqp.apps.cli import main
from hqp.core.errors import WriteError
from hqp.core.files import write_atomically, write_text

#: a scenario without collisions: any duration is allowed
FIXTURE = CONFIGS / "virtual_fixture.yaml"
SHORT = "0.2"  # [s] the runs of these tests


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    return err


def _leftovers(folder: Path) -> list[str]:
    """The temporary files a write left in ``folder`` (and its subfolders)."""
    return sorted(p.name for p in folder.rglob("*") if ".tmp" in p.name)


@pytest.fixture
def full_disk(monkeypatch):
    """``full_disk("log.npz")``: the disk fills up while that file is written: half of it is on
    the disk when the write reports ENOSPC (as a file system that reports it at the flush)."""

    def fill(name: str) -> None:
        flush = hqp.core.files._flush

        def failing(path: Path) -> None:
            if path.name.startswith(f".{Path(name).stem}.") and path.suffix == Path(name).suffix:
                with path.open("r+b") as f:
                    f.truncate(path.stat().st_size // 2)
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
            flush(path)

        monkeypatch.setattr(hqp.core.files, "_flush", failing)

    return fill


# -- the writer ------------------------------------------------------------------------------
def test_a_failed_write_leaves_the_earlier_file_as_it_was(tmp_path, full_disk):
    path = tmp_path / "summary.json"
    path.write_text('{"earlier": true}\n')
    full_disk("summary.json")
    with pytest.raises(WriteError) as error:
        write_text(path, '{"new": true}\n' * 1000)
    assert str(error.value) == f"cannot write summary.json in {tmp_path}/: No space left on device"
    assert error.value.errno == errno.ENOSPC and isinstance(error.value, OSError)
    assert path.read_text() == '{"earlier": true}\n'
    assert _leftovers(tmp_path) == []


def test_an_interrupt_during_a_write_removes_the_temporary_file(tmp_path):
    def interrupted(tmp: Path) -> None:
        tmp.write_bytes(b"half a file")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_atomically(tmp_path / "log.npz", interrupted)
    assert list(tmp_path.iterdir()) == []


def test_a_written_file_has_its_name_its_content_and_the_usual_mode(tmp_path):
    seen = []

    def write(tmp: Path) -> None:
        seen.append(tmp)
        assert tmp.parent == tmp_path and tmp.suffix == ".png"  # (the suffix infers a format)
        tmp.write_bytes(b"\x89PNG")

    path = write_atomically(tmp_path / "joints.png", write)
    assert path == tmp_path / "joints.png" and path.read_bytes() == b"\x89PNG"
    assert not seen[0].exists()
    (tmp_path / "plain").write_bytes(b"")  # (what the umask gives a file made the usual way)
    assert path.stat().st_mode & 0o777 == (tmp_path / "plain").stat().st_mode & 0o777


# -- hqp run ---------------------------------------------------------------------------------
def _run(out: Path, *options: str) -> int:
    return main(["run", str(FIXTURE), "--duration", SHORT, "--quiet", "--out", str(out), *options])


def test_a_full_disk_during_the_log_leaves_neither_log_nor_summary(tmp_path, capsys, full_disk):
    full_disk("log.npz")
    assert _run(tmp_path) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"hqp run: cannot write log.npz in {tmp_path}/: No space left on device"]
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # (nothing else written after it)


def test_a_full_disk_at_the_summary_leaves_a_whole_log_and_no_summary(tmp_path, capsys, full_disk):
    full_disk("summary.json")
    assert _run(tmp_path, "--no-figures") == 1
    assert f"hqp run: cannot write summary.json in {tmp_path}/: " in _one_line(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log.npz"]
    with np.load(tmp_path / "log.npz") as log:  # (whole: every array reads)
        assert log["t"].shape == (200,) and log["q"].shape == (200, 7)


def test_a_figure_that_fails_leaves_no_summary(tmp_path, capsys, full_disk):
    full_disk("tooltip.png")
    assert _run(tmp_path) == 1
    assert f"cannot write tooltip.png in {tmp_path}/: No space left on device" in _one_line(capsys)
    names = {p.name for p in tmp_path.iterdir()}
    assert "log.npz" in names and "rcm_distance.png" in names
    assert "summary.json" not in names and "tooltip.png" not in names
    assert _leftovers(tmp_path) == []


def test_an_earlier_runs_summary_goes_before_the_new_log_is_written(tmp_path, capsys, full_disk):
    assert _run(tmp_path, "--no-figures") == 0
    capsys.readouterr()
    full_disk("log.npz")
    assert _run(tmp_path, "--no-figures") == 1
    # the earlier log.npz is whole (the new one never took its name), its summary gone: no
    # summary.json that would describe a log it does not belong to
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log.npz"]
    with np.load(tmp_path / "log.npz") as log:
        assert log["t"].shape == (200,)


def test_compare_and_sweep_say_which_file_failed(tmp_path, capsys, full_disk):
    full_disk("compare.json")
    argv = ["compare", str(FIXTURE), "--duration", SHORT, "--quiet", "--out", str(tmp_path)]
    assert main(argv) == 1
    assert _one_line(capsys) == (
        f"hqp compare: cannot write compare.json in {tmp_path}/: No space left on device"
    )
    assert not (tmp_path / "compare.json").exists() and _leftovers(tmp_path) == []
    assert (tmp_path / "cascade_qp" / "summary.json").exists()  # (written before it)
    full_disk("sweep.csv")
    out = tmp_path / "sweep"
    argv = ["sweep", str(FIXTURE), "--runs", "1", "--duration", "0.02", "--quiet", "--out"]
    assert main([*argv, str(out)]) == 1
    assert f"hqp sweep: cannot write sweep.csv in {out}/: No space left" in _one_line(capsys)
    assert list(out.iterdir()) == []  # (no table, so no summary of it)


# -- SIGTERM ---------------------------------------------------------------------------------
def test_sigterm_in_a_command_is_an_interrupt_and_the_handler_is_restored(monkeypatch, capsys):
    before = signal.getsignal(signal.SIGTERM)

    def terminated(args) -> int:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # (the handler raises KeyboardInterrupt at once)
        raise AssertionError("SIGTERM did not interrupt the command")

    monkeypatch.setattr(hqp.apps.cli, "check_command", terminated)
    assert main(["check", str(FIXTURE)]) == 130
    assert _one_line(capsys) == "hqp check: interrupted"
    assert signal.getsignal(signal.SIGTERM) is before


def test_sigterm_stops_a_run_which_writes_the_log_up_to_there(tmp_path):
    out, progress = tmp_path / "out", tmp_path / "stderr.txt"
    # the Python tick (~2x real time here): 60 s of simulation would take half a minute
    argv = [sys.executable, "-m", "hqp.apps.cli", "run", str(FIXTURE), "--duration", "60",
            "--backend", "python", "--no-figures", "--out", str(out)]  # fmt: skip
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    with progress.open("w") as stderr:
        proc = subprocess.Popen(argv, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=stderr)
    try:
        deadline = time.monotonic() + 60
        while "tick" not in progress.read_text():  # (the progress bar: the loop has started)
            assert proc.poll() is None, progress.read_text()
            assert time.monotonic() < deadline, "the run did not start within 60 s"
            time.sleep(0.1)
        time.sleep(1.0)
        proc.send_signal(signal.SIGTERM)
        stdout, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
    err = progress.read_text().strip().splitlines()
    assert proc.returncode == 130, err
    assert err[-1].startswith("hqp run: interrupted at t = ") and "the log holds" in err[-1]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["stable"] is None
    assert 0 < summary["ticks"] < 60_000
    with np.load(out / "log.npz") as log:
        assert log["t"].shape == (summary["ticks"],)
    assert b"interrupted at t = " in stdout  # (the summary printed)


def test_sigterm_stops_a_sweep_and_its_workers(tmp_path):
    """The local workers do not get the SIGTERM (Ctrl-C in a terminal reaches them too): the
    sweep ends them, writes the runs that finished and exits 130 at once, not once the runs
    queued to them are done (100 runs of 10 s: over half a minute on two workers)."""
    out, progress = tmp_path / "out", tmp_path / "stderr.txt"
    argv = [sys.executable, "-m", "hqp.apps.cli", "sweep", str(FIXTURE), "--runs", "100",
            "--workers", "2", "--duration", "10", "--out", str(out)]  # fmt: skip
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    with progress.open("w") as stderr:
        proc = subprocess.Popen(argv, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=stderr)
    try:
        deadline = time.monotonic() + 120
        while "unstable=" not in progress.read_text():  # (the bar after the first finished run)
            assert proc.poll() is None, progress.read_text()
            assert time.monotonic() < deadline, "no run finished within 120 s"
            time.sleep(0.1)
        proc.send_signal(signal.SIGTERM)
        sent = time.monotonic()
        proc.communicate(timeout=120)
        waited = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
    err = progress.read_text()
    assert proc.returncode == 130, err
    assert waited < 10.0, f"the sweep took {waited:.1f} s to stop"
    assert "leaked" not in err and "Traceback" not in err, err
    summary = json.loads((out / "sweep_summary.json").read_text())
    assert summary["interrupted"] is True and 1 <= summary["finished"] < 100
    assert summary["finished"] + summary["not_run"] == 100
