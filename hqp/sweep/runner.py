"""Running a sweep's variants: in this process, in spawned local processes, or on a Dask cluster.

Whatever runs them, the rows are the same: each run's parameters are drawn before any run
starts (``make_variants``), and the rows are sorted by run. ``run_variant`` is the function
workers receive by pickling: it stays a module-level function of ``hqp.sweep.runner``.
"""

from __future__ import annotations

import math
import multiprocessing
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field

from tqdm import tqdm

from ..config import Scenario
from .report import _METRICS, RCM_THRESHOLD, summarize_sweep
from .variants import Perturbations, SweepError, Variant, make_variants

#: how long to try to reach a Dask scheduler before giving up
DASK_CONNECT_TIMEOUT = "10s"

Collect = Callable[[dict], None]


@dataclass
class SweepResult:
    """The rows (one per finished run, in run order), the summary, and whether it was cut short."""

    rows: list[dict]
    summary: dict
    interrupted: bool = False
    parameters: list[str] = field(default_factory=list)  # the columns that are inputs


# -- one run --------------------------------------------------------------------------------
def run_variant(variant: Variant, duration: float | None = None, solver: str | None = None) -> dict:
    """Simulate one variant; its table row. Never raises: an unexpected error becomes a row
    with ``error`` set (so one bad run cannot take the sweep, or a Dask worker, down)."""
    from ..run import simulate

    row = {"run": variant.index, **variant.parameters}
    try:
        result = simulate(variant.scenario, solver=solver, duration=duration)
    except Exception as error:  # (reported in the row and the summary)
        row.update(stable=False, stop_reason=f"error: {type(error).__name__}: {error}")
        row.update({column: None for column in _METRICS.values()})
        row["error"] = True
        return row
    summary = result.summary
    row.update(stable=result.stable, stop_reason=result.stop_reason, error=False)
    row.update({column: summary.get(key) for key, column in _METRICS.items()})
    return row


def _failed_row(variant: Variant, error: BaseException) -> dict:
    """The row of a run whose worker failed (died, or could not return the result)."""
    row = {"run": variant.index, **variant.parameters, "stable": False, "error": True}
    row["stop_reason"] = f"error: the worker failed: {type(error).__name__}: {error}"
    row.update({column: None for column in _METRICS.values()})
    return row


def _was_interrupted(row: dict) -> bool:
    """Whether simulate() caught a KeyboardInterrupt in this run (its stop_reason says so)."""
    return str(row["stop_reason"]).startswith("interrupted")


# -- the sweep ------------------------------------------------------------------------------
def check_arguments(runs: int, workers: int | None, seed: int) -> None:
    """Refuse (``SweepError``) a number of runs or workers below 1, or a negative seed."""
    if runs < 1:
        raise SweepError(f"--runs must be at least 1, got {runs}")
    if workers is not None and workers < 1:
        raise SweepError(f"--workers must be at least 1, got {workers}")
    if seed < 0:
        raise SweepError(f"--seed must be >= 0, got {seed}")


def run_sweep(
    scenario: Scenario,
    runs: int,
    workers: int | None = None,
    seed: int = 0,
    duration: float | None = None,
    dask: str | object | None = None,
    perturbations: Perturbations | None = None,
    solver: str | None = None,
    progress: bool = True,
    threshold_m: float = RCM_THRESHOLD,
    source: str = "<sweep>",
) -> SweepResult:
    """Run ``runs`` variants of ``scenario``.

    Args:
        workers: local processes (default: the number of CPUs); 1 runs in this process.
        duration: override of ``simulation.duration`` [s] for every run (as ``simulate``'s:
            the CLI also refuses one that ends before a collision starts, and gives the
            scenario with it, so that the variants' events are drawn within it).
        dask: a Dask scheduler address (or a ``distributed.Client``): run there instead.
        threshold_m: the bound on D [m] whose share the summary reports.

    A KeyboardInterrupt stops the sweep: the runs finished so far are returned with
    ``interrupted`` set, the summary over them (``not_run`` counts the others; the CLI writes
    them, then exits 130).

    Local workers are spawned (fresh interpreters): a script that calls this with more than
    one worker needs the usual ``if __name__ == "__main__":`` guard.
    """
    check_arguments(runs, workers, seed)
    if duration is not None and not (math.isfinite(duration) and duration > 0.0):
        raise SweepError(f"--duration must be a finite number of seconds > 0, got {duration}")
    perturbations = perturbations or Perturbations()
    variants = make_variants(scenario, runs, seed, perturbations, source)
    start = time.perf_counter()
    bar = tqdm(total=runs, desc=f"sweep {scenario.name}", unit="run", disable=not progress)
    rows: list[dict] = []
    try:
        backend, workers, interrupted = _run_backend(
            variants, workers, dask, duration, solver, _collector(rows, bar)
        )
    finally:
        bar.close()
    rows = [r for r in rows if not _was_interrupted(r)]
    rows.sort(key=lambda r: r["run"])
    summary = summarize_sweep(rows, runs, threshold_m)
    summary.update(
        scenario=scenario.name,
        solver=solver or scenario.controller.solver,
        seed=seed,
        duration_s=duration if duration is not None else scenario.simulation.duration,
        backend=backend,
        workers=workers if backend != "dask" else None,
        wall_time_s=time.perf_counter() - start,
        interrupted=interrupted,
        perturbations=asdict(perturbations),
    )
    names = sorted({key for v in variants for key in v.parameters})
    return SweepResult(rows, summary, interrupted, names)


def _collector(rows: list[dict], bar: tqdm) -> Collect:
    """What the back ends call with each row as it arrives: append it, count it on ``bar``."""

    def collect(row: dict) -> None:
        rows.append(row)
        bar.update(1)
        bar.set_postfix(unstable=sum(not r["stable"] for r in rows), refresh=False)

    return collect


def _run_backend(
    variants: Sequence[Variant],
    workers: int | None,
    dask: str | object | None,
    duration: float | None,
    solver: str | None,
    collect: Collect,
) -> tuple[str, int | None, bool]:
    """Run the variants on Dask if given, else in this process (one worker or one run), else
    in a process pool; (the back end's name, the local workers used, whether interrupted)."""
    if dask is not None:
        return "dask", workers, _run_dask(dask, variants, duration, solver, collect)
    if workers == 1 or len(variants) == 1:
        return "serial", 1, _run_serial(variants, duration, solver, collect)
    workers = min(workers or multiprocessing.cpu_count(), len(variants))
    return "processes", workers, _run_processes(variants, workers, duration, solver, collect)


def _run_serial(
    variants: Sequence[Variant], duration: float | None, solver: str | None, collect: Collect
) -> bool:
    """One run after the other in this process; whether interrupted (the rest not run)."""
    try:
        for variant in variants:
            row = run_variant(variant, duration, solver)
            if _was_interrupted(row):
                return True  # simulate() caught the KeyboardInterrupt: stop here
            collect(row)
    except KeyboardInterrupt:  # between two runs
        return True
    return False


def _run_processes(
    variants: Sequence[Variant],
    workers: int,
    duration: float | None,
    solver: str | None,
    collect: Collect,
) -> bool:
    """The runs in ``workers`` spawned processes; whether interrupted (finished runs kept)."""
    # spawn: a fresh interpreter per worker, no state (threads, MuJoCo, locks) forked from ours
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=context)
    futures = {pool.submit(run_variant, v, duration, solver): v for v in variants}
    seen = set()

    def take(future: Future) -> None:
        seen.add(future)
        try:
            collect(future.result())
        except Exception as error:  # (a dead worker: BrokenProcessPool)
            collect(_failed_row(futures[future], error))

    try:
        for future in as_completed(futures):
            take(future)
    except KeyboardInterrupt:
        pool.shutdown(wait=False, cancel_futures=True)
        for future in futures:  # keep the runs that finished meanwhile
            if future not in seen and future.done() and not future.cancelled():
                take(future)
        return True
    pool.shutdown(wait=True)
    return False


def _run_dask(
    dask: str | object,
    variants: Sequence[Variant],
    duration: float | None,
    solver: str | None,
    collect: Collect,
) -> bool:
    """The runs on the Dask scheduler at ``dask`` (or its ``Client``); whether interrupted."""
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError:
        raise SweepError(
            "--dask needs dask.distributed: pip install 'hqp[sweep]' (or 'dask[distributed]')"
        ) from None
    own = not isinstance(dask, Client)  # (a client we open, we close)
    if isinstance(dask, Client):
        client = dask
    else:
        try:
            client = Client(dask, timeout=DASK_CONNECT_TIMEOUT)
        except (OSError, TimeoutError, ValueError) as error:
            raise SweepError(f"cannot connect to the Dask scheduler at {dask!r}: {error}") from None
    futures = client.map(run_variant, variants, duration=duration, solver=solver, pure=False)
    by_key = {f.key: v for f, v in zip(futures, variants, strict=True)}
    try:
        for future in dask_completed(futures):
            try:
                collect(future.result())
            except Exception as error:  # (a killed worker, a lost result)
                collect(_failed_row(by_key[future.key], error))
    except KeyboardInterrupt:
        client.cancel(futures)
        return True
    finally:
        if own:
            client.close()
    return False
