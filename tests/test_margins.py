"""``hqp margins``: the bisection itself on synthetic monotone (and not monotone) pass/fail
functions, the same margins from the same seed on cheap closed-loop runs, the nominal run that
already fails, margins.json and margins.png, and the command line's errors."""

from __future__ import annotations

import json

import pytest
import yaml
from conftest import CONFIGS, without_events

import hqp
from hqp.apps.cli import main as cli_main
from hqp.apps.margins import (
    MarginError,
    MarginOptions,
    Search,
    measure_margins,
    passes,
    write_margins,
)
from hqp.apps.margins.measure import _payload_margin

IMPROVED = CONFIGS / "paper_improved.yaml"
#: cheap settings: 0.5 s runs without the collision, coarse tolerances (~1 s); the ranges wide
#: enough that the latency and the heavier payload's searches end inside them (the retuned
#: paper_improved: 7 periods, 8 fail; 7.8 kg heavier; lighter, the whole 0.8 kg passes)
CHEAP = MarginOptions(
    d_max_m=0.5e-3, tip_error_m=1e-3, latency_max=12, loss_max=0.6, loss_tolerance=0.1,
    payload_max_kg=20.0, payload_tolerance_kg=0.5, seed=3,
)  # fmt: skip
DURATION = 0.5  # [s]


def evaluated_values(record: dict) -> dict[str, list[float]]:
    """Every search's evaluated values, in evaluation order (for comparing two measurements)."""
    return {key: [p["value"] for p in entry["points"]] for key, entry in
            record["searches"].items()}  # fmt: skip


def _bisect(search: Search, ok, k: int = 1) -> Search:
    """Run ``search`` to the end on the pass/fail function ``ok`` of the signed value."""
    for _ in range(100):
        if search.done:
            return search
        search.record([(v, ok(v)) for v in search.propose(k)])
    raise AssertionError("the bisection did not end")


# -- the bisection ----------------------------------------------------------------------------
@pytest.mark.parametrize("k", [1, 3])
@pytest.mark.parametrize("threshold", [0.0371, 0.37, 0.999])
def test_the_bisection_brackets_a_monotone_threshold(threshold, k):
    search = _bisect(Search("x", 0.0, 1.0, 0.01), lambda x: x <= threshold, k)
    assert search.margin <= threshold < search.failing
    assert search.failing - search.margin <= 0.01
    assert not search.beyond_range and not search.contradictions()
    assert len(search.points) <= 1 + k * 7  # (log2(100) rounds of k points, and the end)
    assert search.record_json("x")["monotonic"]


def test_the_payload_margin_is_the_smaller_side_that_found_a_failure():
    def side(sign, threshold, end=5.0):
        search = Search("payload", 0.0, end, 0.01, sign=sign)
        return _bisect(search, lambda x: abs(x) <= threshold)

    both = {
        "payload_error_positive": side(1.0, 2.0),
        "payload_error_negative": side(-1.0, 0.7, 1.0),
    }
    margin, beyond = _payload_margin(both)
    assert margin == abs(both["payload_error_negative"].margin) and 0.69 <= margin <= 0.7
    assert not beyond
    # a lighter side that passes down to no payload has no failure: the heavier side's margin
    light = {
        "payload_error_positive": side(1.0, 2.0),
        "payload_error_negative": side(-1.0, 9.0, 1.0),
    }
    assert light["payload_error_negative"].beyond_range
    assert _payload_margin(light) == (light["payload_error_positive"].margin, False)
    # neither found one: the smaller range's end, flagged beyond the range
    neither = {
        "payload_error_positive": side(1.0, 9.0),
        "payload_error_negative": side(-1.0, 9.0, 1.0),
    }
    assert _payload_margin(neither) == (1.0, True)


@pytest.mark.parametrize("k", [1, 2, 4])
@pytest.mark.parametrize("threshold", [0, 1, 7, 19])
def test_an_integer_bisection_finds_the_exact_threshold(threshold, k):
    search = _bisect(Search("d", 0.0, 20.0, 1, integer=True), lambda d: d <= threshold, k)
    assert (search.margin, search.failing) == (threshold, threshold + 1)
    assert all(float(v).is_integer() for v, _ in search.points)
    assert len({v for v, _ in search.points}) == len(search.points)  # (none evaluated twice)


def test_a_range_whose_end_passes_and_a_negative_search():
    search = _bisect(Search("x", 0.0, 2.0, 0.1), lambda x: True)
    assert search.beyond_range and search.margin == 2.0 and len(search.points) == 1
    lighter = _bisect(Search("m", 0.0, 0.8, 0.05, sign=-1.0), lambda m: m >= -0.33)
    assert 0.28 <= lighter.margin <= 0.33 < lighter.failing
    assert lighter.record_json("kg")["margin"] == -lighter.margin
    assert all(v < 0 for v in lighter.propose(1) or [-1.0])


def test_points_that_contradict_monotonic_failure_are_recorded():
    """A failure at 0.25 below a pass at 0.5 (a window 0.2-0.3 that fails): the margin stays
    below the smallest failure, and the record says the points are not monotonic."""
    search = _bisect(Search("x", 0.0, 1.0, 0.01), lambda x: not (0.2 < x < 0.3) and x < 0.6, 3)
    assert search.margin <= 0.2 < search.failing <= 0.25
    record = search.record_json("x")
    assert not record["monotonic"]
    assert {"failed": 0.25, "passed": 0.5} in record["contradictions"]


def test_what_passes():
    options = MarginOptions()
    row = {"stable": True, "rcm_distance_max_m": 1e-3, "tooltip_error_max_m": 2e-3}
    assert passes(row, options)
    assert not passes({**row, "rcm_distance_max_m": 1.0001e-3}, options)
    assert not passes({**row, "tooltip_error_max_m": 2.0001e-3}, options)
    assert not passes({**row, "stable": False}, options)
    assert not passes({**row, "error": True}, options)
    assert passes({**row, "rcm_distance_max_m": None}, options)  # (no trocar: no D)


@pytest.mark.parametrize(
    ("changes", "words"),
    [
        ({"d_max_m": 0.0}, "--d-max-mm must be a finite number > 0"),
        ({"loss_max": 0.7}, "at most 0.6667"),
        ({"loss_max": 0.6, "burst": 1}, "at most 0.5"),
        ({"latency_max": 0}, "--latency-max must be a whole number >= 1"),
        ({"points": 0}, "--points must be a whole number >= 1"),
        ({"payload_tolerance_kg": float("nan")}, "--payload-tol must be a finite number > 0"),
    ],
)
def test_bad_options_are_margin_errors(changes, words):
    with pytest.raises(MarginError) as info:
        MarginOptions(**changes)
    assert words in str(info.value)


# -- closed-loop runs -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def cheap_scenario() -> hqp.Scenario:
    """paper_improved without its collision, with a 0.8 kg payload (both signs searched)."""
    data = hqp.load_scenario(IMPROVED).model_dump()
    data["events"] = []
    data["robot"]["payload"] = {"mass": 0.8, "com": [0.0, 0.0, 0.06]}
    return hqp.parse_scenario(data, "cheap")


def _without_timing(record: dict) -> dict:
    return {k: v for k, v in record.items() if k not in ("wall_time_s", "run_backend", "workers")}


@pytest.fixture(scope="module")
def serial(cheap_scenario):
    return measure_margins(cheap_scenario, CHEAP, workers=1, duration=DURATION)


def test_the_same_seed_gives_the_same_margins(cheap_scenario, serial):
    again = measure_margins(cheap_scenario, CHEAP, workers=1, duration=DURATION)
    assert _without_timing(again.record) == _without_timing(serial.record)
    r = serial.record
    assert r["nominal_passes"] and r["seed"] == 3 and r["burst"] == 3
    assert r["latency_margin_periods"] == 7 and r["latency_margin_ms"] == 7.0
    # the plant with no payload at all still passes (the observer at 500 1/s): the lighter side
    # has no failure to find, and the margin is the heavier side's
    lighter = r["searches"]["payload_error_negative"]
    assert lighter["beyond_range"] and lighter["margin"] == -0.8
    assert lighter["points"] and all(p["passes"] for p in lighter["points"])
    assert r["payload_margin_kg"] == r["payload_margin_heavier_kg"]
    for key in ("command_latency", "payload_error_positive"):
        search = r["searches"][key]
        assert search["monotonic"] and not search["beyond_range"]
        # the margin passes, the smallest failing value fails, within the tolerance
        by_value = {p["value"]: p["passes"] for p in search["points"]}
        assert by_value[search["smallest_failing"]] is False
        assert search["margin"] == 0.0 or by_value[search["margin"]] is True
        assert abs(search["smallest_failing"] - search["margin"]) <= search["tolerance"]
    assert r["runs"] == 1 + sum(len(e["points"]) for e in r["searches"].values())


@pytest.mark.slow
def test_local_processes_give_the_same_margins(cheap_scenario, serial):
    pool = measure_margins(cheap_scenario, CHEAP, workers=2, duration=DURATION)
    assert pool.record["run_backend"] == "processes"
    assert _without_timing(pool.record) == _without_timing(serial.record)
    assert evaluated_values(pool.record) == evaluated_values(serial.record)


def test_another_seed_draws_other_losses(cheap_scenario):
    options = MarginOptions(**{**CHEAP.__dict__, "seed": 4})
    other = measure_margins(cheap_scenario, options, workers=1, duration=DURATION)
    assert other.record["seed"] == 4
    loss = other.record["searches"]["packet_loss"]["points"]
    assert loss and all(p["run"] is not None for p in loss)


def test_a_nominal_run_that_fails_has_no_margins(cheap_scenario, tmp_path):
    strict = MarginOptions(d_max_m=1e-6)
    result = measure_margins(cheap_scenario, strict, workers=1, duration=0.1)
    r = result.record
    assert not r["nominal_passes"] and r["runs"] == 1 and r["rounds"] == 0
    for key in ("latency_margin_ms", "packet_loss_margin", "payload_margin_kg"):
        assert r[key] is None
    reason = r["searches"]["command_latency"]["reason"]
    assert reason.startswith("the nominal run already fails the criteria: D max 0.3")
    assert "> 0.001 mm" in reason
    paths = write_margins(result, tmp_path)
    assert [p.name for p in paths] == ["margins.json", "margins.png"]


def test_margins_json_and_png_are_written(serial, tmp_path):
    paths = write_margins(serial, tmp_path)
    assert [p.name for p in paths] == ["margins.json", "margins.png"]
    record = json.loads((tmp_path / "margins.json").read_text())
    assert record == json.loads(json.dumps(serial.record))
    assert record["criteria"]["d_max_mm"] == 0.5 and record["criteria"]["tip_error_max_mm"] == 1.0
    point = record["searches"]["command_latency"]["points"][0]
    assert set(point) >= {"value", "passes", "stable", "d_max_mm", "tip_error_max_mm"}
    assert (tmp_path / "margins.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# -- the command line -------------------------------------------------------------------------
def _cheap_file(tmp_path):
    config = without_events(IMPROVED, tmp_path)
    data = yaml.safe_load(config.read_text())
    data["robot"]["payload"] = {"mass": 0.8, "com": [0.0, 0.0, 0.06]}
    config.write_text(yaml.safe_dump(data))
    return config


def test_cli_margins_writes_and_prints_them(tmp_path, capsys):
    out = tmp_path / "m"
    args = ["margins", str(_cheap_file(tmp_path)), "--out", str(out), "--duration", "0.5",
            "--d-max-mm", "0.5", "--tip-error-mm", "1", "--workers", "1", "--latency-max", "8",
            "--loss-max", "0.3", "--loss-tol", "0.15", "--payload-max", "1", "--payload-tol",
            "0.5", "--quiet"]  # fmt: skip
    assert cli_main(args) == 0
    printed = capsys.readouterr().out
    assert "command latency:      7 ms (8 ms fails)" in printed
    assert "packet loss:          >= 30 % (the range's end passes)" in printed
    assert "packet_loss_margin >= 0.3" in printed
    assert "wrote " in printed and (out / "margins.png").exists()
    assert json.loads((out / "margins.json").read_text())["latency_margin_ms"] == 7.0


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--loss-max", "0.9"], "at most 0.6667"),
        (["--latency-max", "0"], "--latency-max must be a whole number >= 1"),
        (["--workers", "0"], "--workers must be at least 1"),
        (["--duration", "-1"], "--duration: must be a finite number of seconds > 0"),
    ],
)
def test_cli_margins_bad_arguments_exit_2_before_running(args, words, tmp_path, capsys):
    status = cli_main(["margins", str(IMPROVED), *args, "--out", str(tmp_path), "--quiet"])
    assert status == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err
    assert not (tmp_path / "margins.json").exists()


def test_cli_margins_refuses_an_output_that_is_a_file(tmp_path, capsys, monkeypatch):
    import hqp.apps.margins

    def never(*args, **kwargs):
        raise AssertionError("a simulation ran")

    monkeypatch.setattr(hqp.apps.margins, "measure_margins", never)
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert cli_main(["margins", str(IMPROVED), "--out", str(blocker), "--quiet"]) == 2
    assert "exists and is not a folder" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:  # (argparse's own: a criterion that is no number)
        cli_main(["margins", str(IMPROVED), "--d-max-mm", "0"])
    assert info.value.code == 2
