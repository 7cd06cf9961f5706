"""Small units: no library module over ``MAX_MODULE_LINES`` lines, no function or method over
``MAX_FUNCTION_LINES`` (``end_lineno - lineno + 1`` of its ``def``, decorators excluded), in
``hqp/`` and the task and robot folders it links as ``hqp.tasks`` and ``hqp.robots``."""

from __future__ import annotations

import ast
from pathlib import Path

from conftest import ROOT

MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 60

#: known offenders being split on other branches, by path (relative to the repository): each
#: exempts its module from both limits until that split lands; emptied when they are merged
ALLOWED: dict[str, str] = {}


def _library_files() -> list[Path]:
    """Every module of ``hqp/``, with ``tasks/`` and ``robots/`` read where they are (the
    package's links to them are not followed twice)."""
    files = [
        p for p in (ROOT / "hqp").rglob("*.py") if p.relative_to(ROOT / "hqp").parts[0]
        not in {"tasks", "robots"}
    ]  # fmt: skip
    for linked in ("tasks", "robots"):
        files += (ROOT / linked).rglob("*.py")
    return sorted(files)


def _offenders() -> list[str]:
    """What is over a limit, outside ``ALLOWED``: "path: N lines" and "path:line name: N"."""
    found = []
    for path in _library_files():
        name = path.relative_to(ROOT).as_posix()
        if name in ALLOWED:
            continue
        text = path.read_text(encoding="utf-8")
        lines = len(text.splitlines())
        if lines > MAX_MODULE_LINES:
            found.append(f"{name}: {lines} lines (module, at most {MAX_MODULE_LINES})")
        for node in ast.walk(ast.parse(text, filename=name)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                assert node.end_lineno is not None
                length = node.end_lineno - node.lineno + 1
                if length > MAX_FUNCTION_LINES:
                    found.append(
                        f"{name}:{node.lineno} {node.name}: {length} lines (function, at most "
                        f"{MAX_FUNCTION_LINES})"
                    )
    return found


def test_every_module_and_function_is_within_the_limits():
    offenders = _offenders()
    assert not offenders, "split these by concept:\n" + "\n".join(offenders)


def test_the_allowed_offenders_exist():
    """An allowed path that is gone (moved, renamed) is a stale entry: remove it."""
    stale = [name for name in ALLOWED if not (ROOT / name).is_file()]
    assert not stale, f"ALLOWED names files that do not exist: {stale}"


def test_the_check_sees_the_linked_folders_and_counts_a_function_without_its_decorators():
    files = {p.relative_to(ROOT).as_posix() for p in _library_files()}
    assert {"tasks/base.py", "robots/contract.py", "hqp/apps/cli.py"} <= files
    assert not any(name.startswith(("hqp/tasks/", "hqp/robots/")) for name in files)
    source = "@property\n@staticmethod\ndef f():\n    return 1\n"
    (node,) = ast.parse(source).body
    assert isinstance(node, ast.FunctionDef)
    assert node.end_lineno is not None and node.end_lineno - node.lineno + 1 == 2
