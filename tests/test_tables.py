"""What ``hqp run`` and ``hqp compare`` print: a table a person reads (grouped, with units, "-"
for what is undefined, no Python reprs, within 80 columns), or with ``--json`` exactly what
``summary.json`` / ``compare.json`` hold."""

from __future__ import annotations

import json
import math
import re

import pytest
from conftest import CONFIGS

from hqp.apps.cli import main
from hqp.apps.tables import WIDTH, compare_table, number, real_arm_rows, run_table

FIXTURE = CONFIGS / "virtual_fixture.yaml"  # (no collision: any duration)
PAPER = CONFIGS / "paper.yaml"  # a collision on link_3 from 3 s


def _no_reprs(text: str) -> None:
    """No Python repr of None, a list or a dict, every line of the table within 80 columns (the
    line that names the files written is as long as their folder's path)."""
    assert "None" not in text and "[{" not in text and "{'" not in text and "['" not in text
    assert "True" not in text and "False" not in text
    table = [line for line in text.splitlines() if not line.startswith("wrote ")]
    assert all(len(line) <= WIDTH for line in table), text


def _rows(text: str) -> dict[str, str]:
    """The table's rows, label → value (two or more spaces between them)."""
    rows = {}
    for line in text.splitlines():
        parts = re.split(r"\s{2,}", line.strip(), maxsplit=1)
        if len(parts) == 2:
            rows[parts[0]] = parts[1]
    return rows


def test_run_prints_the_hierarchy_then_the_set_up_in_units(tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["run", str(FIXTURE), "--duration", "0.2", "--quiet", "--no-figures", "--out", str(out)]
    assert main(argv) == 0
    text = capsys.readouterr().out
    _no_reprs(text)
    summary = json.loads((out / "summary.json").read_text())
    lines = text.splitlines()
    assert lines[0] == "the hierarchy" and "the set-up" in lines
    stop = next(i for i, line in enumerate(lines) if line.startswith("  stop reason "))
    assert lines[stop].split() == ["stop", "reason", "completed"]
    assert lines[stop + 1] == "the set-up"
    rows = _rows(text)
    assert rows["RCM distance D max"] == f"{1e3 * summary['rcm_distance_max_m']:.3g} mm"
    assert rows["tool-tip error rms"] == f"{1e3 * summary['tooltip_error_rms_m']:.3g} mm"
    assert rows["closest to a joint limit"] == f"{summary['joint_limit_margin_min_deg']:.3g} deg"
    assert rows["fixture penetration max"].endswith(" mm")  # (this scenario has fixtures)
    assert rows["torque saturation"].endswith(" % of ticks")
    assert rows["solver failures"] == "0 ticks" and rows["stable"] == "yes"
    assert rows["QP engine"] == "proxsuite" and rows["backend"] == summary["backend"]
    assert rows["duration"] == "0.2 s (200 ticks)"
    assert "during the collisions" not in rows  # (no collision: not a row of "-")
    assert rows["wall time"].endswith("x real time)")
    assert lines[-1] == f"wrote {out}/summary.json, log.npz"


def test_run_json_prints_what_summary_json_holds(tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["run", str(FIXTURE), "--duration", "0.2", "--quiet", "--no-figures", "--json"]
    assert main([*argv, "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert captured.out == (out / "summary.json").read_text()  # (byte for byte)
    assert json.loads(captured.out)["ticks"] == 200
    assert f"wrote {out}/summary.json, log.npz" in captured.err  # (stdout: the JSON alone)


def test_compare_puts_the_solvers_side_by_side_with_the_difference(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["compare", str(FIXTURE), "--duration", "0.2", "--quiet", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    _no_reprs(text)
    report = json.loads((out / "compare.json").read_text())
    header = text.splitlines()[0].split()
    assert header == ["the", "hierarchy", "projector", "cascade_qp", "difference"]
    cells = _rows(text)["RCM distance D max [mm]"].split()
    a, b = (1e3 * report[name]["rcm_distance_max_m"] for name in ("projector", "cascade_qp"))
    assert cells[:2] == [f"{a:.3g}", f"{b:.3g}"]
    assert cells[2] in ("0", "~0") or math.isclose(float(cells[2]), b - a, rel_tol=0.01)
    assert _rows(text)["QP engine"].split() == ["-", "proxsuite"]
    torque = _rows(text)["commanded torque [N m]"]
    assert torque == number(report["tau_max_abs_diff_nm"])
    ends = {len(line) for line in text.splitlines() if re.search(r"\d\s*$", line) and "[" in line}
    assert len(ends) == 1, "the number columns are not aligned"


def test_compare_json_prints_what_compare_json_holds(tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["compare", str(FIXTURE), "--duration", "0.2", "--quiet", "--json", "--out", str(out)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert printed == (out / "compare.json").read_text()
    assert set(json.loads(printed)["solvers"]) == {"projector", "cascade_qp"}


# -- the values ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("value", "text"),
    [
        (None, "-"), (True, "yes"), (False, "no"), (0.0, "0"), (3.52486, "3.52"),
        (0.000123456, "0.000123"), (12345.6, "12,346"), (3200, "3,200"),
        ([0.5, 1.0], "0.5, 1"), ({"mass_kg": 1.0}, "mass_kg 1"), (math.nan, "nan"),
    ],
)  # fmt: skip
def test_numbers_print_short_and_never_as_reprs(value, text):
    assert number(value) == text


def test_the_real_arm_conditions_are_rows_where_set():
    assert real_arm_rows({"command_latency_s": 0.0, "packet_loss": 0.0, "payload": None}) == []
    rows = real_arm_rows({
        "command_latency_s": 0.003, "measurement_latency_s": 0.0, "packet_loss": 0.01,
        "packets_lost": 46, "plant_coulomb_friction_nm": [1.0] * 7,
        "payload": {"mass_kg": 1.0, "com_m": [0.0, 0.0, 0.05]},
        "plant_payload": {"mass_kg": 1.2, "com_m": [0.0, 0.0, 0.05]},
    })  # fmt: skip
    assert rows == [
        ("command latency", "3 ms"),
        ("packet loss", "1 % (46 packets lost)"),
        ("plant Coulomb friction", "1 N m"),
        ("payload (the models')", "1 kg at (0, 0, 50) mm"),
        ("payload (the plant's)", "1.2 kg at (0, 0, 50) mm"),
    ]


def test_a_summary_with_undefined_numbers_prints_dashes_and_wraps_a_long_stop_reason():
    reason = "controller stopped at t = 0.012 s: " + "the measured q of A4 is out of range " * 4
    summary = {"scenario": "paper", "solver": "projector", "stable": False, "ticks": 12,
               "duration_s": 6.0, "simulated_s": 0.012, "stop_reason": reason.strip(),
               "rcm_distance_max_m": None, "qp_engine": None,
               "collisions": [{"link": "l3"}]}  # fmt: skip
    text = run_table(summary)
    _no_reprs(text)
    rows = _rows(text)
    assert rows["RCM distance D max"] == "-" and rows["QP engine"] == "-"
    assert rows["stable"] == "no" and rows["duration"] == "0.012 s of 6 s (12 ticks)"
    lines = text.splitlines()
    at = next(i for i, line in enumerate(lines) if line.startswith("  stop reason"))
    start = lines[at].index("controller stopped")
    assert lines[at + 1][:start].strip() == ""  # (the reason goes on below itself)
    wrapped = lines[at : lines.index("the set-up")]
    assert len(wrapped) > 2
    assert " ".join(" ".join(wrapped).split()) == f"stop reason {reason}".strip()


def test_compare_table_of_runs_that_differ():
    first = {"rcm_distance_max_m": 1e-3, "solver_failures": 0, "stable": True, "wall_time_s": 0.2}
    second = {"rcm_distance_max_m": 1.5e-3, "solver_failures": 3, "stable": None}
    report = {"scenario": "s", "solvers": ["projector", "cascade_qp"], "ticks_compared": 10,
              "projector": first, "cascade_qp": second}  # fmt: skip
    text = compare_table(report)
    _no_reprs(text)
    rows = _rows(text)
    assert rows["RCM distance D max [mm]"].split() == ["1", "1.5", "+0.5"]
    assert rows["solver failures [ticks]"].split() == ["0", "3", "+3"]
    assert rows["stable"].split() == ["yes", "-"]
    assert rows["wall time [s]"].split() == ["0.2", "-", "-"]
    assert rows["commanded torque [N m]"] == "-"
