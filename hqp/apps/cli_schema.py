"""``hqp schema``: the JSON Schema of a scenario file (``hqp.config.json_schema``), for editors."""

from __future__ import annotations

import argparse
from pathlib import Path

from hqp.core.errors import OutputError, WriteError
from hqp.core.files import write_text

__all__ = ["add_schema", "schema_command"]


def add_schema(sub) -> None:
    schema = sub.add_parser(
        "schema",
        help="write the JSON Schema of a scenario file (for editors; stdout without --out)",
        description="Write the JSON Schema of a scenario file, generated from the models the "
        "loader validates with. The repository keeps it as configs/scenario.schema.json, "
        "which each config names in its first line (# yaml-language-server: "
        "$schema=scenario.schema.json) for editors that use the YAML language server.",
    )
    schema.add_argument("--out", metavar="FILE", help="write it to FILE (default: stdout)")
    schema.set_defaults(func=schema_command)


def schema_command(args: argparse.Namespace) -> int:
    from hqp.config.json_schema import schema_text

    text = schema_text()
    if args.out is None:
        print(text, end="")
        return 0
    out = Path(args.out)
    if not out.parent.is_dir():
        raise OutputError(f"--out {out}: no folder {out.parent} to write it in")
    try:
        write_text(out, text)  # (whole or not at all)
    except WriteError as error:
        raise OutputError(f"--out {out}: cannot write the file: {error.reason}") from None
    print(f"wrote {out}")
    return 0
