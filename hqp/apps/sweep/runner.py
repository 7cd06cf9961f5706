"""Running a sweep's variants: in this process, in spawned local processes, or on a Dask cluster.

Whatever runs them, the rows are the same: each run's parameters are drawn before any run
starts (``make_variants``), and the rows are sorted by run. ``run_variant`` is the function
workers receive by pickling: it stays a module-level function of ``hqp.apps.sweep.runner``.
``Backend`` is where variants run, opened once and used for one batch (a sweep) or for several
(the rounds of ``hqp margins``, ``hqp.apps.margins``): its processes or its Dask client stay up
between batches.
"""

from __future__ import annotations

import math
import multiprocessing
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from typing import Any

from tqdm import tqdm

from hqp.apps.sweep.limits import check_arguments
from hqp.apps.sweep.perturbations import Perturbations, SweepError
from hqp.apps.sweep.report import METRICS, RCM_THRESHOLD, summarize_sweep
from hqp.apps.sweep.variants import Variant, make_variants
from hqp.config.scenario import Scenario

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
    from hqp.sim.run import simulate

    row = {"run": variant.index, **variant.parameters}
    try:
        result = simulate(variant.scenario, solver=solver, duration=duration)
    except Exception as error:  # (reported in the row and the summary)
        row.update(stable=False, stop_reason=f"error: {type(error).__name__}: {error}")
        row.update({column: None for column in METRICS.values()})
        row["error"] = True
        return row
    summary = result.summary
    row.update(stable=result.stable, stop_reason=result.stop_reason, error=False)
    row.update({column: summary.get(key) for key, column in METRICS.items()})
    return row


def _failed_row(variant: Variant, error: BaseException) -> dict:
    """The row of a run whose worker failed (died, or could not return the result)."""
    row = {"run": variant.index, **variant.parameters, "stable": False, "error": True}
    row["stop_reason"] = f"error: the worker failed: {type(error).__name__}: {error}"
    row.update({column: None for column in METRICS.values()})
    return row


def _was_interrupted(row: dict) -> bool:
    """Whether simulate() caught a KeyboardInterrupt in this run (its stop_reason says so)."""
    return str(row["stop_reason"]).startswith("interrupted")


# -- the sweep ------------------------------------------------------------------------------
def _check_duration(duration: float | None) -> None:
    """Refuse a ``duration`` [s] that is not a finite number > 0 (None: the scenario's)."""
    if duration is not None and not (math.isfinite(duration) and duration > 0.0):
        raise SweepError(f"--duration must be a finite number of seconds > 0, got {duration}")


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
    _check_duration(duration)
    perturbations = perturbations or Perturbations()
    variants = make_variants(scenario, runs, seed, perturbations, source)
    start = time.perf_counter()
    bar = tqdm(total=runs, desc=f"sweep {scenario.name}", unit="run", disable=not progress)
    rows: list[dict] = []
    runner = Backend(workers, dask, len(variants))
    try:
        interrupted = runner.run(variants, duration, solver, _collector(rows, bar))
    finally:
        bar.close()
        runner.close()
    backend, workers = runner.name, runner.workers
    rows = sorted((r for r in rows if not _was_interrupted(r)), key=lambda r: r["run"])
    summary = summarize_sweep(rows, runs, threshold_m)
    summary.update(
        scenario=scenario.name,
        solver=solver or scenario.controller.solver,
        qp_engine=scenario.controller.qp.engine,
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


class Backend:
    """Where variants run: Dask if a scheduler (an address, or a ``distributed.Client``) is
    given, else this process (one worker, or batches of one run), else a pool of ``workers``
    spawned local processes (default: the CPUs, at most ``size``, the largest batch). Opened
    lazily by the first ``run`` and kept for the next ones; ``close`` ends it (a client given
    as such is left open)."""

    def __init__(self, workers: int | None, dask: str | object | None, size: int) -> None:
        self.dask = dask
        if dask is not None:
            self.name, self.workers = "dask", workers
        elif workers == 1 or size == 1:
            self.name, self.workers = "serial", 1
        else:
            self.name = "processes"
            self.workers = min(workers or multiprocessing.cpu_count(), max(size, 1))
        self._pool: ProcessPoolExecutor | None = None
        self._client: Any = None  # (a distributed.Client, imported only for Dask)
        self._own_client = False

    def run(
        self,
        variants: Sequence[Variant],
        duration: float | None,
        solver: str | None,
        collect: Collect,
    ) -> bool:
        """Run ``variants``, each row to ``collect`` as it arrives; whether interrupted (the
        runs that finished are collected, the rest are not run)."""
        if self.name == "dask":
            return _run_dask(self._dask_client(), variants, duration, solver, collect)
        if self.name == "serial":
            return _run_serial(variants, duration, solver, collect)
        if self._pool is None:
            # spawn: a fresh interpreter per worker, no state (threads, MuJoCo, locks) forked
            context = multiprocessing.get_context("spawn")
            self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=context,
                                             initializer=_worker_setup)  # fmt: skip
        interrupted = _run_processes(self._pool, variants, duration, solver, collect)
        if interrupted:
            self._pool = None  # (shut down, its queued runs cancelled)
        return interrupted

    def _dask_client(self):
        if self._client is not None:
            return self._client
        try:
            from distributed import Client
        except ImportError:
            raise SweepError(
                "--dask needs dask.distributed: pip install 'hqp[sweep]' (or 'dask[distributed]')"
            ) from None
        if isinstance(self.dask, Client):
            self._client = self.dask
            return self._client
        try:
            self._client = Client(self.dask, timeout=DASK_CONNECT_TIMEOUT)
        except (OSError, TimeoutError, ValueError) as error:
            raise SweepError(
                f"cannot connect to the Dask scheduler at {self.dask!r}: {error}"
            ) from None
        self._own_client = True
        return self._client

    def close(self) -> None:
        """Shut the local processes down (waiting for them) and close a client opened here."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        if self._client is not None and self._own_client:
            self._client.close()
        self._client = None

    def __enter__(self) -> Backend:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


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
    pool: ProcessPoolExecutor,
    variants: Sequence[Variant],
    duration: float | None,
    solver: str | None,
    collect: Collect,
) -> bool:
    """The runs in the process ``pool``; whether interrupted (finished runs kept; the pool is
    then shut down, its queued runs cancelled)."""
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
        stop = _worker_stopper(pool)  # (before the shutdown, which forgets the processes)
        pool.shutdown(wait=False, cancel_futures=True)
        for future in futures:  # keep the runs that finished meanwhile
            if future not in seen and future.done() and not future.cancelled():
                take(future)
        stop()
        return True
    return False


def _worker_setup() -> None:
    """Each local worker's start: tqdm's lock a thread lock, not the interprocess one it makes
    by default (a named semaphore that a worker ended by ``_worker_stopper`` would leave to the
    resource tracker, which warns of it as leaked); a worker draws no progress bar."""
    import threading

    tqdm.set_lock(threading.RLock())


def _worker_stopper(pool: ProcessPoolExecutor) -> Callable[[], None]:
    """What ends the worker processes of an interrupted sweep, whose runs under way are not
    kept: a SIGTERM (unlike Ctrl-C in a terminal) reaches this process only, and its workers
    would go on with the runs queued to them, keeping the command from exiting until done."""
    terminate = getattr(pool, "terminate_workers", None)  # (Python 3.14)
    if terminate is not None:
        return terminate
    processes = list((getattr(pool, "_processes", None) or {}).values())  # (before 3.14)
    manager = getattr(pool, "_executor_manager_thread", None)

    def stop() -> None:
        for process in processes:
            if process.is_alive():
                process.terminate()
        for process in processes:
            process.join(timeout=5.0)
        if manager is not None:  # (it sees the pool broken and releases its queues)
            manager.join(timeout=5.0)

    return stop


def _run_dask(
    client,
    variants: Sequence[Variant],
    duration: float | None,
    solver: str | None,
    collect: Collect,
) -> bool:
    """The runs on the Dask ``client``'s cluster; whether interrupted."""
    from distributed import as_completed as dask_completed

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
    return False
