"""The documentation site: its generated reference pages are current, every page is in the
navigation, the README stays short and links only to pages that exist, and `mkdocs build
--strict` passes (where the docs extra is installed; in CI it must be)."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys

import pytest
import yaml
from conftest import ROOT

from hqp.apps.reference import PAGES, generate, stale_pages

DOCS = ROOT / "docs"


def test_the_generated_reference_pages_are_current():
    assert stale_pages(DOCS) == [], "run `python -m hqp.apps.reference docs`"


def test_the_command_page_has_every_command_and_the_file_page_every_task_type():
    from hqp.apps.cli import build_parser
    from hqp.apps.reference import _subcommands
    from hqp.tasks import TASK_TYPES

    cli = generate("cli")
    for name in _subcommands(build_parser()):
        assert f"\n## hqp {name}\n" in cli
    keys = generate("yaml")
    for name in TASK_TYPES:
        assert f"with `type: {name}`" in keys, name
    assert "| required |" in keys and "[N/m]" in keys  # defaults and units are there


def _nav_pages(nav) -> list[str]:
    pages = []
    for entry in nav:
        for value in entry.values() if isinstance(entry, dict) else [entry]:
            pages += _nav_pages(value) if isinstance(value, list) else [value]
    return pages


def test_every_page_is_in_the_navigation_and_every_entry_exists():
    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text())
    nav = set(_nav_pages(config["nav"]))
    pages = {str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md")}
    assert nav == pages
    assert set(PAGES) <= pages


def test_the_readme_is_short_and_its_links_exist():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 200
    links = re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", readme)
    local = [link for link in links if "://" not in link]
    assert any(link.startswith("docs/") for link in local)
    for link in local:
        assert (ROOT / link).exists(), link


@pytest.mark.slow
def test_the_site_builds_strictly(tmp_path):
    if importlib.util.find_spec("mkdocs") is None and os.environ.get("CI") != "true":
        pytest.skip("the docs tools are not installed (pip install --group docs)")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    site = tmp_path / "site"
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    assert (site / "index.html").is_file()
    assert (site / "reference" / "yaml" / "index.html").is_file()


def test_every_whole_scenario_in_the_documentation_loads():
    """The YAML blocks of the pages that are whole scenario files (the how-to's first stack)
    load, are checked against the robot, and run a tenth of a second."""
    import hqp
    from hqp.sim.run import simulate

    blocks = re.findall(r"```yaml\n(.*?)```", "\n".join(p.read_text() for p in DOCS.rglob("*.md")),
                        re.S)  # fmt: skip
    whole = [
        b for b in blocks if re.search(r"^robot:", b, re.M) and re.search(r"^controller:", b, re.M)
    ]
    assert whole
    for text in whole:
        scenario = hqp.parse_scenario(yaml.safe_load(text), "a page's scenario")
        assert simulate(scenario, duration=0.1).stable
