"""What a sweep may ask of this machine, checked before anything runs (``SweepError``, exit 2
from the CLI): the number of runs (a hard cap, the memory its variants and rows take, the disk
its table takes) and of local workers (per CPU), and the seed."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from hqp.apps.sweep.perturbations import SweepError

__all__ = [
    "MAX_RUNS",
    "MAX_WORKERS_PER_CPU",
    "ROW_BYTES",
    "RUN_BYTES",
    "check_arguments",
    "check_room",
]

#: the most runs a sweep takes: its variants are drawn one after the other in this process
#: before the first run starts (some 20 ms each on configs/paper.yaml, with the inverse
#: kinematics of the moved trocar: a million take hours), and they and the rows stay in memory
MAX_RUNS = 1_000_000
#: the memory a run takes in this process over a sweep [bytes]: its drawn variant (about 20 KB
#: measured on configs/paper.yaml) and its row (a few KB), rounded up
RUN_BYTES = 32 * 2**10
#: the disk a run's row takes in sweep.csv [bytes] (about 350 measured), rounded up
ROW_BYTES = 2**10
#: the most local processes per CPU: more only share the CPUs, each a Python interpreter with
#: MuJoCo and a run's log (about 170 MB measured on configs/paper.yaml)
MAX_WORKERS_PER_CPU = 4


def check_arguments(runs: int, workers: int | None, seed: int) -> None:
    """Refuse (``SweepError``) a number of runs below 1 or beyond what this machine can hold
    (``MAX_RUNS``; ``RUN_BYTES`` each within ``LOG_MEMORY_SHARE`` of the memory available),
    a number of workers below 1 or above ``MAX_WORKERS_PER_CPU`` per CPU, a negative seed."""
    if runs < 1:
        raise SweepError(f"--runs must be at least 1, got {runs}")
    if runs > MAX_RUNS:
        raise SweepError(
            f"--runs {runs:,}: at most {MAX_RUNS:,} (the variants are drawn one by one before "
            "the first run, some 20 ms each, and kept in memory with the rows)"
        )
    _check_run_memory(runs)
    if workers is not None and workers < 1:
        raise SweepError(f"--workers must be at least 1, got {workers}")
    cpus = os.cpu_count() or 1
    if workers is not None and workers > MAX_WORKERS_PER_CPU * cpus:
        raise SweepError(
            f"--workers {workers:,}: at most {MAX_WORKERS_PER_CPU * cpus} on this machine "
            f"({MAX_WORKERS_PER_CPU} per CPU, {cpus} CPUs; more processes only share the CPUs, "
            "each a Python interpreter with MuJoCo)"
        )
    if seed < 0:
        raise SweepError(f"--seed must be >= 0, got {seed}")


def _check_run_memory(runs: int) -> None:
    """Refuse ``runs`` whose variants and rows (``RUN_BYTES`` each) would take more than
    ``LOG_MEMORY_SHARE`` of the memory available (unknown: not refused)."""
    from hqp.sim.run import LOG_MEMORY_SHARE, available_memory

    available = available_memory()
    if available is None or runs * RUN_BYTES <= LOG_MEMORY_SHARE * available:
        return
    most = int(LOG_MEMORY_SHARE * available // RUN_BYTES)
    raise SweepError(
        f"--runs {runs:,}: the variants and rows would take {runs * RUN_BYTES / 2**30:,.1f} GiB "
        f"({RUN_BYTES // 2**10} KiB a run), more than {LOG_MEMORY_SHARE:.0%} of the memory "
        f"available ({available / 2**30:,.1f} GiB): at most {most:,} runs on this machine"
    )


def check_room(runs: int, out: Path) -> None:
    """Refuse (``SweepError``) a sweep whose table (``ROW_BYTES`` a run) would not fit in the
    free space of the folder ``out``, before any run starts."""
    need = runs * ROW_BYTES
    try:
        free = shutil.disk_usage(out).free
    except OSError:
        return  # (unknown: the writes say so if they fail)
    if need > free:
        raise SweepError(
            f"--runs {runs:,}: sweep.csv would take about {need / 2**20:,.1f} MiB "
            f"({ROW_BYTES} bytes a run), more than the {free / 2**20:,.1f} MiB free in {out}/"
        )
