"""The JSON Schema of a scenario file (``hqp schema``), generated from the pydantic models the
loader validates with (``hqp.config.scenario.Scenario``): an editor that reads it checks and
completes a file's keys, types and task types as the loader's first step does. The checks that
need the robot (frames, reach, sizes of per-joint lists) and the models' own validators (a
``t_end`` after ``t_start``, a symmetric gain matrix) stay the loader's: ``hqp check`` runs them.

The controller's stack is the union of the registered task types' configs (``hqp.tasks``'s
``TASK_TYPES``), tagged by ``type``, so the schema names every task type the loader accepts.
``configs/scenario.schema.json`` is this schema, committed; the YAML files name it in their
first line for the YAML language server.
"""

from __future__ import annotations

import json
from typing import Any

from hqp.config.scenario import Scenario

__all__ = ["DIALECT", "SCHEMA_FILE", "scenario_schema", "schema_text"]

#: the JSON Schema dialect pydantic writes
DIALECT = "https://json-schema.org/draft/2020-12/schema"
#: where the repository keeps the schema (relative to its root), the name the configs give it
SCHEMA_FILE = "configs/scenario.schema.json"


def scenario_schema() -> dict[str, Any]:
    """The scenario file's JSON Schema, as a mapping."""
    schema = Scenario.model_json_schema()
    head = {
        "$schema": DIALECT,
        "$comment": f"Generated from hqp's scenario models: `hqp schema --out {SCHEMA_FILE}`",
        "title": "hqp scenario",
    }
    return {**head, **{key: value for key, value in schema.items() if key != "title"}}


def schema_text() -> str:
    """The schema as the file holds it: indented JSON, its keys in the models' order, UTF-8
    (the descriptions write the math as the docstrings do: τ, λ, ⁻¹), ending in a newline."""
    return json.dumps(scenario_schema(), indent=2, ensure_ascii=False) + "\n"
