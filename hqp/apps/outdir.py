"""The folder a command writes into (``--out``), made ready before anything runs: created with
its parents, checked to be a folder a file can be written in, and whether it holds an earlier
run's output (which the command then overwrites, and says so); and what a run writes there.

Every file is whole or absent (``hqp.core.files``: written under a temporary name, renamed into
place). A run writes ``log.npz`` first, its figures next and ``summary.json`` last, having
removed an earlier run's ``summary.json`` before writing anything: a folder that holds a
``summary.json`` holds that run's whole ``log.npz`` beside it, whatever stopped the writing (a
full disk, an interrupt). ``hqp compare`` (``compare.json``) and ``hqp sweep``
(``sweep_summary.json``) follow the same rule: the summary is the last file written.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hqp.core.errors import OutputError
from hqp.core.files import discard, write_atomically, write_json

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
    """log.npz, the paper's figures and summary.json in ``out``, in that order (the module's
    docstring), each whole or absent; the names written. ``WriteError`` names a file that
    could not be written (the files before it are written, those after it are not)."""
    out.mkdir(parents=True, exist_ok=True)
    discard(out / "summary.json")  # (an earlier run's: it would not match the new log)
    write_atomically(out / "log.npz", lambda tmp: _save_log(tmp, result.log))
    written = ["log.npz"]
    if figures:
        from hqp.viz.plots import paper_figures

        written += paper_figures(result, out)
    write_json(out / "summary.json", result.summary)
    return ["summary.json", *written]


def _save_log(path: Path, log: dict[str, np.ndarray]) -> None:
    np.savez_compressed(path, allow_pickle=False, **log)
