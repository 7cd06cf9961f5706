"""What the distribution installs: one top-level name, ``hqp``; the task types and the robot
loader are ``hqp.tasks`` and ``hqp.robots`` (their folders stay at the top of the repository,
linked into the package), in the wheel and in the editable install alike."""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: run in a fresh interpreter, outside the checkout (else its folders are on sys.path as '')
PROBE = """
import importlib.util, json, sys
import hqp, hqp.tasks, hqp.robots
print(json.dumps({
    "tasks": hqp.tasks.__file__, "robots": hqp.robots.__file__,
    "top_tasks": importlib.util.find_spec("tasks") is not None,
    "top_robots": importlib.util.find_spec("robots") is not None,
    "task_types": sorted(hqp.tasks.TASK_TYPES), "path": sys.path,
}))
"""


def _probe(python: str, cwd: Path, env: dict | None = None) -> dict:
    import json

    done = subprocess.run(
        [python, "-c", PROBE], cwd=cwd, capture_output=True, text=True, timeout=120, env=env
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The project's wheel with its Python files (the C++ build is the editable install's,
    tested by tests/test_compiled.py): ``-Cwheel.cmake=false`` skips CMake."""
    dist = tmp_path_factory.mktemp("dist")
    command = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation"]
    command += ["-Cwheel.cmake=false", "-w", str(dist), str(ROOT)]
    done = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    (found,) = dist.glob("hqp-*.whl")
    return found


def test_the_wheel_holds_one_top_level_name(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    tops = {name.split("/")[0] for name in names}
    assert {top for top in tops if not top.endswith(".dist-info")} == {"hqp"}
    for path in ("tasks/rcm.py", "tasks/base.py", "robots/contract.py", "robots/iiwa7/iiwa7.xml"):
        assert f"hqp/{path}" in names, path


def test_the_wheel_installs_and_imports_in_a_fresh_environment(wheel, tmp_path):
    """A fresh venv with only the wheel installed (its dependencies taken from this environment's
    site-packages by a path entry, so that nothing is downloaded): ``hqp.tasks`` and
    ``hqp.robots`` import from its site-packages, no top-level ``tasks`` or ``robots`` is there,
    and a shipped scenario loads with the robot model the wheel carries."""
    import venv

    venv.create(tmp_path / "env", with_pip=False)
    python = str(tmp_path / "env" / "bin" / "python")
    site = Path(
        subprocess.run(
            [python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    )
    install = [sys.executable, "-m", "pip", "--python", python, "install", "--no-deps", "-q"]
    subprocess.run([*install, str(wheel)], check=True, timeout=300)
    assert not (site / "tasks").exists() and not (site / "robots").exists()
    assert (site / "hqp" / "tasks" / "rcm.py").is_file()
    # this environment's site-packages on the path, and the path of the Pinocchio/Coal wheels'
    # modules (cmeel's own .pth line), not its other .pth files (the editable install's)
    (site / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\nimport cmeel_pth\n")
    found = _probe(python, tmp_path)
    assert Path(found["tasks"]).is_relative_to(site) and Path(found["robots"]).is_relative_to(site)
    assert not found["top_tasks"] and not found["top_robots"]
    assert "rcm" in found["task_types"]
    load = f"import hqp; print(hqp.load_scenario({str(ROOT / 'configs' / 'paper.yaml')!r}).name)"
    done = subprocess.run([python, "-c", load], cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.strip() == "paper", done.stderr[-2000:]


def test_the_editable_install_imports_the_checkouts_folders(tmp_path):
    """``hqp.tasks`` and ``hqp.robots`` are the checkout's folders. (An editable install puts the
    checkout's root on sys.path, after site-packages, so a top-level ``tasks`` that another
    distribution installs still comes first.)"""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    found = _probe(sys.executable, tmp_path, env)
    assert Path(found["tasks"]).resolve() == ROOT / "tasks" / "__init__.py"
    assert Path(found["robots"]).resolve() == ROOT / "robots" / "__init__.py"
    paths = [Path(p).resolve() for p in found["path"] if p]  # ("" is the probe's own cwd)
    if ROOT in paths:
        site = Path(sysconfig.get_paths()["purelib"]).resolve()
        assert paths.index(site) < paths.index(ROOT)
