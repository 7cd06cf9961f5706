"""The folder a command writes into (``--out``), made ready before anything runs: created with
its parents, checked to be a folder a file can be written in, and whether it holds an earlier
run's output (which the command then overwrites, and says so); and what a run writes there."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hqp.core.errors import OutputError

if TYPE_CHECKING:
    from hqp.sim.run import RunResult

__all__ = ["prepare_out", "write_outputs"]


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


def write_outputs(result: RunResult, out: Path, figures: bool = True) -> list[str]:
    """summary.json, log.npz and the paper's figures in ``out``; the names written."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(result.summary, indent=2) + "\n")
    np.savez_compressed(out / "log.npz", allow_pickle=False, **result.log)
    if figures:
        from hqp.viz.plots import paper_figures

        return ["summary.json", "log.npz", *paper_figures(result, out)]
    return ["summary.json", "log.npz"]
