"""The programs in examples/: each runs (for a fraction of a second of simulated time), exits 0
and prints or writes what its docstring says, with finite numbers; each is a complete program
a new user copies from (a docstring, a ``__main__`` guard, ``--duration``), listed in
examples/README.md."""

from __future__ import annotations

import ast
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import CONFIGS, ROOT, without_events

import hqp

EXAMPLES = ROOT / "examples"
SCRIPTS = sorted(EXAMPLES.glob("*.py"))
DURATION = "0.3"  # [s] of simulated time
#: a number as Python prints one (nan and inf too), not a part of a word ("resonance", "A5")
NUMBER = re.compile(
    r"(?<![\w.])[-+]?(?:\d+\.\d*|\.\d+|\d+|nan|inf)(?:e[-+]?\d+)?(?![\w.])", re.IGNORECASE
)


def _run(tmp_path: Path, script: str, *args: str) -> subprocess.CompletedProcess:
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / script), *args],
        capture_output=True, text=True, cwd=tmp_path, timeout=300, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr, done.stderr
    numbers = [float(x) for x in NUMBER.findall(done.stdout)]
    assert numbers and all(math.isfinite(x) for x in numbers), done.stdout
    return done


def _line(stdout: str, start: str) -> str:
    return next(line for line in stdout.splitlines() if line.startswith(start))


@pytest.mark.parametrize("path", SCRIPTS, ids=[p.name for p in SCRIPTS])
def test_each_example_is_a_complete_short_program(path):
    text = path.read_text()
    tree = ast.parse(text)
    assert ast.get_docstring(tree) and f"python examples/{path.name}" in ast.get_docstring(tree)
    assert 'if __name__ == "__main__":' in text and '"--duration"' in text
    assert len(text.splitlines()) <= 100, "an example is short"
    assert f"[`{path.name}`]({path.name})" in (EXAMPLES / "README.md").read_text()


def test_step_by_hand(tmp_path):
    out = _run(tmp_path, "step_by_hand.py", "--duration", DURATION).stdout
    assert "paper: projector" in out and "t = 0.299 s" in out
    assert _line(out, "RCM distance D:") and _line(out, "tool tip error:")


def test_teleoperation(tmp_path):
    out = _run(tmp_path, "teleoperation.py", "--duration", DURATION).stdout
    rows = [line.split() for line in out.splitlines()[1:]]
    assert [row[0] for row in rows] == ["0.000", "0.299"]
    assert all(float(row[7]) < 1.0 and float(row[8]) < 1.0 for row in rows)  # error, D [mm]


def test_compare_solvers(tmp_path):
    out = _run(tmp_path, "compare_solvers.py", str(CONFIGS / "paper.yaml"), "--duration",
               DURATION).stdout  # fmt: skip
    for solver in hqp.SOLVERS:
        assert _line(out, solver).endswith("completed")


def test_custom_task(tmp_path):
    done = _run(tmp_path, "custom_task.py", "--duration", DURATION)
    assert done.stdout.startswith("rcm > tool_tip > elbow > posture: completed, the tick in python")
    assert "hqp: the tick runs in Python: " in done.stderr  # (the notice, once)
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr


def test_plot_run_of_a_simulated_result(tmp_path):
    png = tmp_path / "paper.png"
    _run(tmp_path, "plot_run.py", "--config", str(CONFIGS / "paper.yaml"), "--duration", DURATION,
         "--png", str(png))  # fmt: skip
    assert png.read_bytes().startswith(b"\x89PNG") and png.stat().st_size > 10_000


def test_plot_run_of_a_folder_hqp_run_wrote(tmp_path):
    config, out = without_events(CONFIGS / "paper.yaml", tmp_path), tmp_path / "run"
    run = subprocess.run(
        [sys.executable, "-m", "hqp.apps.cli", "run", str(config), "--duration", DURATION,
         "--no-figures", "--quiet", "--out", str(out)],
        capture_output=True, text=True, cwd=tmp_path, timeout=300, check=False,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    printed = _run(tmp_path, "plot_run.py", str(out)).stdout
    assert f"wrote {out / 'd_and_tip.png'}" in printed
    assert (out / "d_and_tip.png").read_bytes().startswith(b"\x89PNG")


def test_gain_sweep(tmp_path):
    out = _run(tmp_path, "gain_sweep.py", "--stiffness", "250,1000", "--duration", DURATION,
               "--workers", "1").stdout  # fmt: skip
    rows = out.splitlines()[1:]
    assert [row.split()[0] for row in rows] == ["250", "1000"]
    assert all(row.endswith("completed") for row in rows)
