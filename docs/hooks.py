"""MkDocs hook: refuse to build where a generated reference page is stale (the command line,
the scenario file's keys: ``hqp.apps.reference``)."""

from __future__ import annotations

from pathlib import Path

from mkdocs.exceptions import PluginError


def on_pre_build(config) -> None:
    from hqp.apps.reference import stale_pages

    stale = stale_pages(Path(config["docs_dir"]))
    if stale:
        raise PluginError(
            "stale generated pages: "
            + ", ".join(stale)
            + " (run `python -m hqp.apps.reference docs`)"
        )
