"""bench/allocations.py: the preloaded counter sees the compiled tick's heap allocations (hqp._core
switches it on around the C++ tick only), and the active-set engine's tick allocates nothing
after its first in closed loop."""

from __future__ import annotations

import csv
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_the_counter_counts_the_compiled_ticks_own_allocations(tmp_path):
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("bench/allocations.py needs a C compiler")
    command = [sys.executable, str(ROOT / "bench" / "allocations.py"), "--configs",
               "torque_limited", "--seconds", "0.3", "--proxsuite-configs", "torque_limited",
               "--proxsuite-ticks", "30", "--out", str(tmp_path)]  # fmt: skip
    done = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "counter: 1 counted for one malloc" in done.stdout, done.stdout
    with open(tmp_path / "allocations.csv") as f:
        rows = {row["engine"]: row for row in csv.DictReader(f)}
    assert set(rows) == {"proxsuite", "active_set"}
    for row in rows.values():
        assert int(row["ticks"]) == 300
        # the first tick allocates the tick's QPs and row bases: the counter sees the C++ tick
        assert int(row["first_tick"]) > 10, row
    assert int(rows["active_set"]["total_after_first"]) == 0, rows["active_set"]
    assert (tmp_path / "proxsuite_allocations.csv").is_file()
