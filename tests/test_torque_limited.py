"""configs/torque_limited.yaml: where the limits bind, the cascade keeps the RCM within them."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import CONFIGS, ROOT, without_events

import hqp
from hqp.apps.compare import compare


@pytest.fixture(scope="module")
def limited():
    return compare(hqp.load_scenario(CONFIGS / "torque_limited.yaml"))


def test_limits_bind_and_the_cascade_never_exceeds_them(limited):
    """The cascade completes the run within the limits; the projector, clipped, does not (with
    the gains retuned for a real link the clipped torques lose the arm in the collision: A5
    over twice its velocity limit at 3.39 s)."""
    report, runs = limited
    cascade = report["cascade_qp"]
    assert cascade["stable"] and not report["projector"]["stable"]
    stop = runs["projector"].stop_reason
    assert stop.startswith("controller stopped at t = 3.") and "joint A5" in stop, stop
    assert cascade["torque_saturation_fraction"] > 0.05  # a significant part of the run
    assert cascade["clipped_fraction"] == 0.0  # τ + ĥ never beyond a limit by more than 1e-9
    assert cascade["solver_failures"] == 0
    log = runs["cascade_qp"].log
    limit = np.array([30.0, 20.0, 12.0, 20.0, 5.0, 5.0, 5.0])
    assert np.all(np.abs(log["tau_c"]) <= limit + 1e-9)
    assert report["projector"]["clipped_fraction"] > 0.05  # the projector had to clip


def test_the_cascade_keeps_the_rcm_where_the_clipped_projector_loses_it(limited):
    report, _ = limited
    d_cascade = report["cascade_qp"]["rcm_distance_max_m"]
    d_projector = report["projector"]["rcm_distance_max_m"]
    assert d_cascade <= 0.5 * d_projector
    assert report["cascade_qp"]["tooltip_error_max_m"] < report["projector"]["tooltip_error_max_m"]


def test_cli_compare_writes_its_outputs(tmp_path):
    out = tmp_path / "cmp"
    run = subprocess.run(
        [sys.executable, "-m", "hqp.apps.cli", "compare", str(without_events(CONFIGS / "paper.yaml",
         tmp_path)), "--out", str(out), "--duration", "1.0", "--quiet"],
        capture_output=True, text=True, cwd=ROOT,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    report = json.loads((out / "compare.json").read_text())
    for key in ("tau_max_abs_diff_nm", "q_max_abs_diff_rad", "rcm_distance_max_abs_diff_m",
                "tooltip_max_abs_diff_m", "projector", "cascade_qp"):  # fmt: skip
        assert key in report
    assert report["q_max_abs_diff_rad"] < 1e-5  # no limit binds: the solvers agree
    assert report["tooltip_max_abs_diff_m"] < 1e-6
    for name in ("rcm_distance.png", "tooltip.png", "joints.png"):
        assert (out / name).exists()
