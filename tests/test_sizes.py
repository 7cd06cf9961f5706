"""Small units: no library module over ``MAX_MODULE_LINES`` lines, no function or method over
``MAX_FUNCTION_LINES`` (``end_lineno - lineno + 1`` of its ``def``, decorators excluded), in
``hqp/`` and the task and robot folders it links as ``hqp.tasks`` and ``hqp.robots``; no C++
header or source over ``MAX_MODULE_LINES`` (the C++ test program aside) and no C++ function over
``MAX_CPP_FUNCTION_LINES`` (from its signature's first line to its closing brace)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

from conftest import ROOT

MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 60
MAX_CPP_FUNCTION_LINES = 80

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


#: what opens a block that is not a function's body
_NOT_A_FUNCTION = re.compile(
    r"^(if|for|while|switch|else|do|try|catch|namespace|struct|class|enum|union|extern)\b"
)


def _cpp_functions(text: str) -> list[tuple[str, int, int]]:
    """(signature, first line, last line) of each outermost function body of C++ ``text``
    (member functions and functions at namespace scope; lambdas count as part of their
    function): a ``{`` whose preceding statement ends in a parameter list (with any
    qualifiers, trailing return type or member initialisers) and is no control statement."""
    code = re.sub(
        r"//[^\n]*|/\*.*?\*/", lambda m: re.sub(r"[^\n]", " ", m.group(0)), text, flags=re.S
    )
    code = re.sub(r'"(?:\\.|[^"\\])*"', lambda m: " " * len(m.group(0)), code)
    code = re.sub(r"^\s*#[^\n]*", "", code, flags=re.M)
    found, stack, start = [], [], 0  # stack: (is a function body, its first line)
    for i, ch in enumerate(code):
        if ch in ";{}":
            header = code[start:i].strip()
            if ch == "{":
                inside = any(is_function for is_function, _ in stack)
                is_function = (
                    not inside
                    and ")" in header
                    and not _NOT_A_FUNCTION.match(header)
                    and not header.endswith(("=", ","))
                )
                offset = start + len(code[start:i]) - len(code[start:i].lstrip())
                stack.append((is_function, code.count("\n", 0, offset) + 1))
                if is_function:
                    found.append([header.split("(")[0].split()[-1], stack[-1][1], 0])
            elif ch == "}" and stack:
                is_function, _ = stack.pop()
                if is_function:
                    found[-1][2] = code.count("\n", 0, i) + 1
            start = i + 1
    return [(name, first, last) for name, first, last in found]


def _cpp_files() -> list[Path]:
    return sorted(
        p for folder in ("include", "src", "tests/cpp") for p in (ROOT / folder).rglob("*")
        if p.suffix in {".hpp", ".cpp"}
    )  # fmt: skip


def test_the_cpp_units_are_small():
    found = []
    for path in _cpp_files():
        name = path.relative_to(ROOT).as_posix()
        text = path.read_text(encoding="utf-8")
        if len(text.splitlines()) > MAX_MODULE_LINES and not name.startswith("tests/"):
            found.append(f"{name}: {len(text.splitlines())} lines (file)")
        for function, first, last in _cpp_functions(text):
            if last - first + 1 > MAX_CPP_FUNCTION_LINES:
                found.append(f"{name}:{first} {function}: {last - first + 1} lines (function)")
    assert _cpp_files() and not found, "split these by concept:\n" + "\n".join(found)


def test_the_cpp_function_finder_counts_bodies_not_blocks():
    source = """namespace hqp {
struct A {
  int f(int x) const {
    if (x) {
      return 1;
    }
    auto g = [](int y) { return y; };
    return g(x);
  }
};
inline void h() { }
}  // namespace hqp
"""
    assert _cpp_functions(source) == [("f", 3, 9), ("h", 11, 11)]
