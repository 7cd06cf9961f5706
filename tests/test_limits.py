"""Inputs beyond what a command can use are refused at once, in one line naming the limit, with
exit 2: a config file above ``MAX_CONFIG_BYTES`` (before it is parsed), a sweep of more runs
than the machine can hold or finish, more local workers than it has CPUs for."""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import pytest
from conftest import CONFIGS

import hqp.apps.sweep.runner
import hqp.sim.run
from hqp.apps.cli import main
from hqp.apps.sweep import MAX_RUNS, SweepError, check_arguments
from hqp.config.scenario import MAX_CONFIG_BYTES, load_scenario
from hqp.core.errors import ConfigError

FIXTURE = CONFIGS / "virtual_fixture.yaml"


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    return err


@pytest.fixture
def no_run(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("a simulation started")

    monkeypatch.setattr(hqp.sim.run, "simulate", refuse)
    monkeypatch.setattr(hqp.apps.sweep.runner, "make_variants", refuse)


# -- the config's size -----------------------------------------------------------------------
def _large(path: Path, size: int) -> Path:
    """A scenario file of ``size`` bytes: the paper's, then comment lines (valid YAML)."""
    text = (CONFIGS / "paper.yaml").read_text()
    line = "# " + "x" * 77 + "\n"
    path.write_text(text + line * ((size - len(text)) // len(line) + 1))
    return path


def test_the_shipped_configs_are_far_below_the_limit():
    sizes = [p.stat().st_size for p in CONFIGS.glob("*.yaml")]
    assert sizes and max(sizes) < MAX_CONFIG_BYTES / 100


@pytest.mark.parametrize("command", ["check", "run"])
def test_a_config_above_the_limit_is_refused_before_it_is_parsed(
    tmp_path, capsys, monkeypatch, no_run, command
):
    path = _large(tmp_path / "big.yaml", 5 * 2**20)

    def parse(*args, **kwargs):
        raise AssertionError("the file was parsed")

    monkeypatch.setattr(hqp.config.scenario.yaml, "load", parse)
    start = time.perf_counter()
    options = [] if command == "check" else ["--out", str(tmp_path / "out")]
    assert main([command, str(path), *options]) == 2
    assert time.perf_counter() - start < 2.0
    err = _one_line(capsys)
    assert err.endswith(
        f"{path}: the file is 5.0 MiB, more than the 1 MiB a scenario file may be (the shipped "
        "ones are a few KB); not read"
    ), err
    assert not (tmp_path / "out").exists()


def test_a_config_at_the_limit_is_read(tmp_path):
    path = _large(tmp_path / "long.yaml", MAX_CONFIG_BYTES - 200)
    assert MAX_CONFIG_BYTES - 200 <= path.stat().st_size <= MAX_CONFIG_BYTES
    assert load_scenario(path).name == "paper"


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="no /dev/zero")
def test_a_file_without_a_size_is_read_no_further_than_the_limit():
    start = time.perf_counter()
    with pytest.raises(ConfigError, match="holds more than the 1 MiB a scenario file may be"):
        load_scenario("/dev/zero")  # (its size reads 0; it never ends)
    assert time.perf_counter() - start < 2.0


# -- the sweep's runs and workers ------------------------------------------------------------
@pytest.mark.parametrize(
    ("options", "words"),
    [
        (["--runs", "1000000000000"], "--runs 1,000,000,000,000: at most 1,000,000 (the variants"),
        (["--runs", str(MAX_RUNS + 1)], f"--runs {MAX_RUNS + 1:,}: at most {MAX_RUNS:,}"),
        (["--runs", "2", "--workers", "100000"], "--workers 100,000: at most"),
    ],
)
def test_a_sweep_beyond_the_limits_is_refused_at_once(tmp_path, capsys, no_run, options, words):
    out = tmp_path / "out"
    start = time.perf_counter()
    assert main(["sweep", str(FIXTURE), *options, "--quiet", "--out", str(out)]) == 2
    assert time.perf_counter() - start < 2.0
    assert words in _one_line(capsys)
    assert not out.exists()


def test_the_workers_limit_is_per_cpu(monkeypatch):
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    check_arguments(1, 8, 0)  # (4 per CPU)
    with pytest.raises(SweepError, match=r"--workers 9: at most 8 on this machine \(4 per CPU"):
        check_arguments(1, 9, 0)


def test_runs_that_would_not_fit_in_memory_are_refused_with_how_many_would(monkeypatch):
    monkeypatch.setattr(hqp.sim.run, "available_memory", lambda: 2**30)  # 1 GiB
    check_arguments(16_384, None, 0)  # 16,384 runs of 32 KiB: half of it
    with pytest.raises(SweepError) as error:
        check_arguments(16_385, None, 0)
    assert str(error.value) == (
        "--runs 16,385: the variants and rows would take 0.5 GiB (32 KiB a run), more than 50% "
        "of the memory available (1.0 GiB): at most 16,384 runs on this machine"
    )


def test_a_table_that_would_not_fit_on_the_disk_is_refused(tmp_path, capsys, monkeypatch, no_run):
    usage = shutil.disk_usage(tmp_path)
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage._replace(free=100 * 2**10))
    argv = ["sweep", str(FIXTURE), "--runs", "1000", "--quiet", "--out", str(tmp_path)]
    assert main(argv) == 2
    assert _one_line(capsys) == (
        "hqp sweep: --runs 1,000: sweep.csv would take about 1.0 MiB (1024 bytes a run), more "
        f"than the 0.1 MiB free in {tmp_path}/"
    )
