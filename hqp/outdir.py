"""The folder a command writes into (``--out``), made ready before anything runs: created with
its parents, checked to be a folder a file can be written in, and whether it holds an earlier
run's output (which the command then overwrites, and says so)."""

from __future__ import annotations

import tempfile
from pathlib import Path

from .errors import OutputError

__all__ = ["prepare_out"]


def prepare_out(out: Path, marker: str | None = None) -> bool:
    """Create ``out`` (mkdir -p) and check that a file can be written in it; whether it already
    holds ``marker`` (a file an earlier run wrote there). Raises ``OutputError`` for a path
    that is a file, lies under a file, or cannot be created or written in."""
    if out.exists() and not out.is_dir():
        raise OutputError(f"--out {out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise OutputError(f"--out {out}: cannot create the folder: {_reason(error)}") from None
    try:
        with tempfile.TemporaryFile(dir=out, prefix=".hqp-write-check-"):
            pass
    except OSError as error:
        raise OutputError(f"--out {out}: cannot write in the folder: {_reason(error)}") from None
    return marker is not None and (out / marker).exists()


def _reason(error: OSError) -> str:
    """What went wrong, without the errno and the path the message already gives."""
    reason = error.strerror or str(error)
    if isinstance(error, (NotADirectoryError, FileExistsError)):
        reason += " (a part of the path is a file)"
    return reason
