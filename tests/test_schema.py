"""``hqp schema`` and the committed ``configs/scenario.schema.json``: the schema is what the
models generate now, every shipped config validates against it and names it in its first
line, and what the loader refuses for its type or task type the schema refuses too."""

from __future__ import annotations

import copy
import json
import subprocess
import sys

import jsonschema
import pytest
import yaml
from conftest import CONFIGS, ROOT

import hqp
from hqp.apps.cli import main
from hqp.config.json_schema import SCHEMA_FILE, schema_text
from hqp.tasks import TASK_TYPES

SCHEMA = ROOT / SCHEMA_FILE
FIRST_LINE = "# yaml-language-server: $schema=scenario.schema.json"
SHIPPED = sorted(CONFIGS.glob("*.yaml"))
REGENERATE = f"stale: run `hqp schema --out {SCHEMA_FILE}` and commit it"


@pytest.fixture(scope="module")
def validator() -> jsonschema.Draft202012Validator:
    schema = json.loads(SCHEMA.read_text(encoding="utf-8"))
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def _paper() -> dict:
    return yaml.safe_load((CONFIGS / "paper.yaml").read_text())


def test_the_committed_schema_is_what_hqp_schema_generates(tmp_path):
    out = tmp_path / "scenario.schema.json"
    assert main(["schema", "--out", str(out)]) == 0
    generated = out.read_text(encoding="utf-8")
    assert generated == schema_text()
    assert SCHEMA.read_text(encoding="utf-8") == generated, f"{SCHEMA_FILE} is {REGENERATE}"


def test_hqp_schema_prints_the_schema_without_out():
    done = subprocess.run(
        [sys.executable, "-m", "hqp.apps.cli", "schema"],
        capture_output=True, cwd=ROOT, check=False, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr.decode()
    assert done.stdout.decode("utf-8") == schema_text()


def test_an_out_that_cannot_be_written_is_bad_input(tmp_path, capsys):
    assert main(["schema", "--out", str(tmp_path / "missing" / "schema.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("hqp schema: --out") and len(err.splitlines()) == 1, err


def test_the_stack_accepts_every_registered_task_type(validator):
    stack = validator.schema["$defs"]["ControllerConfig"]["properties"]["stack"]["items"]
    assert set(stack["discriminator"]["mapping"]) == set(TASK_TYPES)


@pytest.mark.parametrize("path", SHIPPED, ids=[p.name for p in SHIPPED])
def test_every_shipped_config_validates_against_the_schema(path, validator):
    errors = [f"{list(e.absolute_path)}: {e.message}" for e in validator.iter_errors(
        yaml.safe_load(path.read_text()))]  # fmt: skip
    assert not errors, errors


@pytest.mark.parametrize("path", SHIPPED, ids=[p.name for p in SHIPPED])
def test_every_shipped_config_names_the_schema_in_its_first_line(path):
    lines = path.read_text().splitlines()
    assert lines[0] == FIRST_LINE
    assert lines[1].startswith("#"), "the file's own comments follow the schema's line"
    hqp.load_scenario(path)  # (a comment: the loader reads the file as before)


def _stiffness_text(data: dict) -> dict:
    data["controller"]["stack"][0]["stiffness"] = "stiff"
    return data


def _rcm_stiffness_text(data: dict) -> dict:
    data["controller"]["stack"][1]["stiffness"] = "500"
    return data


def _unknown_task_type(data: dict) -> dict:
    data["controller"]["stack"][2]["type"] = "joint_spring"
    return data


def _unknown_key(data: dict) -> dict:
    data["controller"]["stack"][0]["stifness"] = 700.0
    return data


def _negative_gain(data: dict) -> dict:
    data["controller"]["stack"][1]["damping"] = -1.0
    return data


def _bad_point(data: dict) -> dict:
    data["controller"]["stack"][0]["reference"]["start"] = [0.0, 0.5]
    return data


def _unknown_solver_option(data: dict) -> dict:
    data["controller"]["backend"] = "gpu"
    return data


def _no_stack(data: dict) -> dict:
    data["controller"]["stack"] = []
    return data


@pytest.mark.parametrize(
    "mutate",
    [_stiffness_text, _rcm_stiffness_text, _unknown_task_type, _unknown_key, _negative_gain,
     _bad_point, _unknown_solver_option, _no_stack],
)  # fmt: skip
def test_what_the_loader_refuses_the_schema_refuses(mutate, validator):
    data = mutate(copy.deepcopy(_paper()))
    assert list(validator.iter_errors(data)), f"{mutate.__name__}: the schema accepts it"
    with pytest.raises(hqp.ConfigError):
        hqp.parse_scenario(data, "bad.yaml")
