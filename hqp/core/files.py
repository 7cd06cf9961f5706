"""Output files that are whole or absent: each is written under a temporary name in its own
folder and renamed onto its name (``os.replace``, atomic within a file system) once it is
complete, so that a reader, an interrupted command or a full disk never leaves a truncated file
under the real name. A write that fails removes its temporary file and raises ``WriteError``
(the file, its folder and the reason); an interrupt (Ctrl-C, SIGTERM) during a write removes it
too and goes on as an interrupt.

Every writer of the commands' outputs (``summary.json``, ``log.npz``, ``compare.json``, the
sweep's and the benchmark's tables, the figures and stills) goes through ``write_atomically``.
"""

from __future__ import annotations

import json
import os
import secrets
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hqp.core.errors import WriteError

__all__ = ["discard", "json_text", "write_atomically", "write_json", "write_text"]


def _temporary(path: Path) -> Path:
    """A fresh name beside ``path`` with its suffix (what infers the format of a figure, and
    what ``numpy.savez`` would otherwise append): ``.<stem>.<random>.tmp<suffix>``."""
    return path.with_name(f".{path.stem}.{secrets.token_hex(4)}.tmp{path.suffix}")


def write_atomically(path: Path, write: Callable[[Path], Any]) -> Path:
    """Write ``path`` whole or not at all: ``write(tmp)`` writes the file at the temporary path
    ``tmp`` beside it, which is flushed to the disk and renamed onto ``path``; the path. On any
    error, or an interrupt, the temporary file is removed; an ``OSError`` (a full disk, a
    folder that refuses the file) is raised as ``WriteError``, and ``path`` is left as it was."""
    path = Path(path)
    tmp = _temporary(path)
    try:
        write(tmp)
        _flush(tmp)
        os.replace(tmp, path)
    except BaseException as error:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass  # (the folder refuses it: nothing more to do than say why the write failed)
        if isinstance(error, OSError):
            raise WriteError(path, error) from error
        raise
    return path


def _flush(path: Path) -> None:
    """Have the file's data on the disk before it takes its name (a file system that reports a
    full disk only then reports it here, not after the rename)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_text(path: Path, text: str) -> Path:
    """``text`` (UTF-8) as the file ``path``, whole or not at all; the path."""
    return write_atomically(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def json_text(data: Any) -> str:
    """``data`` as the commands write it to their JSON files (and print it for ``--json``)."""
    return json.dumps(data, indent=2) + "\n"


def write_json(path: Path, data: Any) -> Path:
    """``data`` as the JSON file ``path`` (``json_text``), whole or not at all; the path."""
    return write_text(path, json_text(data))


def discard(path: Path) -> None:
    """Remove the file ``path`` if it is there (an earlier run's file that would no longer
    match what is being written); ``WriteError`` if it cannot be removed."""
    path = Path(path)
    try:
        path.unlink(missing_ok=True)
    except OSError as error:
        raise WriteError(path, error) from error
