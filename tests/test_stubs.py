"""The type stubs of the compiled core (hqp/_core.pyi, through which mypy checks the calls into
hqp._core) are what nanobind's stub generator makes of the built module: a binding changed
without its stub fails here."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys

import pytest
from conftest import ROOT, compiled_core


def test_the_core_stubs_are_current(tmp_path):
    compiled_core()
    if importlib.util.find_spec("nanobind") is None and os.environ.get("CI") != "true":
        pytest.skip("nanobind's stub generator is not installed (pip install --group test)")
    out = tmp_path / "_core.pyi"
    done = subprocess.run(
        [sys.executable, "-m", "nanobind.stubgen", "-q", "-m", "hqp._core", "-o", str(out)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert out.read_text() == (ROOT / "hqp" / "_core.pyi").read_text(), (
        "hqp/_core.pyi is stale: python -m nanobind.stubgen -m hqp._core -o hqp/_core.pyi"
    )


def test_the_package_says_it_is_typed():
    assert (ROOT / "hqp" / "py.typed").is_file()
