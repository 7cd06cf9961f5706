"""The studies (``studies/``): each script starts (its imports resolve, ``--help`` prints its
use), the library imports nothing of them, and every study result the README names is there.
Nothing is simulated here: the studies take minutes each."""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys

import pytest
from conftest import ROOT, documentation

STUDIES = ROOT / "studies"
SCRIPTS = ["paper.py", "lateral.py", "panda.py", "latency.py", "stills.py"]


@pytest.mark.parametrize("script", SCRIPTS)
def test_a_study_script_starts_and_prints_its_use(script):
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    done = subprocess.run(
        [sys.executable, str(STUDIES / script), "--help"],
        capture_output=True, text=True, cwd=ROOT, env=env, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert f"studies/{script}" in done.stdout


def test_the_library_imports_nothing_of_the_studies():
    studies = {p.stem for p in STUDIES.glob("*.py")} | {"studies"}
    for path in (ROOT / "hqp").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                assert name.split(".")[0] not in studies, f"{path}: imports {name}"


def test_every_study_result_the_readme_names_exists():
    readme = documentation()
    named = set(re.findall(r"`(studies/[\w/.]+\.(?:json|py))`", readme))
    named |= set(re.findall(r"python (studies/\w+\.py)", readme))
    assert len(named) >= 10, named
    for path in sorted(named):
        assert (ROOT / path).is_file(), path
