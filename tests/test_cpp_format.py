"""The C++ sources (include/hqp/, src/python/, tests/cpp/) are formatted as .clang-format says:
``clang-format --dry-run --Werror`` finds nothing to change in any of them.

clang-format comes with the test extra (pinned there: its output changes between releases). Where
it is missing the test is skipped, except in CI (CI=true), where a missing formatter must not pass
as a formatted tree.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = ("include", "src", "tests/cpp")


def _clang_format() -> str | None:
    """The test extra's clang-format (beside this interpreter), else the one on PATH."""
    beside = Path(sys.executable).parent / "clang-format"
    if beside.is_file():
        return str(beside)
    return shutil.which("clang-format")


def _sources() -> list[Path]:
    return sorted(
        path
        for folder in FOLDERS
        for path in (ROOT / folder).rglob("*")
        if path.suffix in {".hpp", ".cpp", ".h"} and path.is_file()
    )


def test_there_are_sources_to_check():
    names = {path.name for path in _sources()}
    assert {"tick.hpp", "module.cpp", "paper_controller.cpp"} <= names, names
    assert (ROOT / ".clang-format").is_file()


def test_cpp_sources_are_formatted():
    clang_format = _clang_format()
    if clang_format is None:
        message = "clang-format is not installed (pip install --group test brings it)"
        if os.environ.get("CI", "").lower() in {"1", "true", "yes"}:
            pytest.fail(f"{message}: CI must check the C++ formatting")
        pytest.skip(message)
    sources = [str(path.relative_to(ROOT)) for path in _sources()]
    done = subprocess.run(
        [clang_format, "--dry-run", "--Werror", *sources],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, (
        f"not formatted as .clang-format says (fix: {Path(clang_format).name} -i FILE...):\n"
        + done.stderr[-6000:]
    )
