"""What the studies share: the repository's folders, changes of a scenario by dotted path, and
the copy of a run's figures into the README's ``docs/figures/``.

A study is a script run from the repository's top (``python studies/<name>.py``); it imports
``hqp`` and this module, nothing else of the project, and ``hqp`` imports nothing of studies/.
"""

from __future__ import annotations

import argparse
import copy
import json
import shutil
from pathlib import Path

import yaml

import hqp

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
STUDIES = ROOT / "studies"
#: where the README's figures are
FIGURES = ROOT / "docs" / "figures"


def parser(script: str, doc: str | None) -> argparse.ArgumentParser:
    """The command line of ``studies/<script>``: ``--help`` prints its docstring ``doc``."""
    return argparse.ArgumentParser(
        prog=f"python studies/{script}",
        description=doc,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def load_data(name_or_path: str) -> tuple[dict, Path]:
    """The YAML data of a configuration (a name of configs/ or a path) and its folder."""
    path = Path(name_or_path)
    if not path.suffix:
        path = CONFIGS / f"{name_or_path}.yaml"
    return yaml.safe_load(path.read_text()), path.parent


def apply(data: dict, changes: dict) -> dict:
    """A copy of ``data`` with each dotted path set (list items by index or ``@name``, the
    entry whose ``name`` it is; a missing or null mapping on the way is created; the value
    None deletes a key)."""
    data = copy.deepcopy(data)
    for path, value in changes.items():
        node = data
        *head, last = path.split(".")
        for key in head:
            node = _child(node, key)
        if isinstance(node, list):
            node[_index(node, last)] = value
        elif value is None:
            node.pop(last, None)
        else:
            node[last] = copy.deepcopy(value)
    return data


def _index(node: list, key: str) -> int:
    if key.startswith("@"):
        return next(i for i, item in enumerate(node) if item.get("name") == key[1:])
    return int(key)


def _child(node, key: str):
    if isinstance(node, list):
        return node[_index(node, key)]
    if node.get(key) is None:
        node[key] = {}
    return node[key]


def with_tasks(scenario: hqp.Scenario, task_type: str, **changes) -> hqp.Scenario:
    """``scenario`` with ``changes`` made to every stack entry of type ``task_type``."""
    stack = [
        t.model_copy(update=changes) if t.type == task_type else t
        for t in scenario.controller.stack
    ]
    controller = scenario.controller.model_copy(update={"stack": stack})
    return scenario.model_copy(update={"controller": controller})


def copy_figures(folder: Path, names: tuple[str, ...], prefix: str) -> None:
    """``folder/<name>.png`` as ``docs/figures/<prefix>_<name>.png``, for each of ``names``."""
    FIGURES.mkdir(parents=True, exist_ok=True)
    for name in names:
        shutil.copy(folder / f"{name}.png", FIGURES / f"{prefix}_{name}.png")


def write_json(path: Path, results: dict, indent: int = 2, **options) -> None:
    """``results`` as ``path`` (indented, a newline at the end)."""
    path.write_text(json.dumps(results, indent=indent, **options) + "\n")


def commanded_observer(data: dict) -> dict:
    """A copy of ``data`` whose momentum observer integrates the torque it commanded (the
    default: ``controller.external_torque.observer_torque`` left out), for a controller ticked
    outside a run, where no torque is reported."""
    data = copy.deepcopy(data)
    (data["controller"].get("external_torque") or {}).pop("observer_torque", None)
    return data
