"""Robustness sweep: N randomized variants of a scenario, run in parallel, tabulated and plotted.

Each variant is a ``model_copy`` of the loaded scenario with (all ranges are ``Perturbations``):

- every collision event moved in time (start ± ``timing_s``, length × U(``length_scale``)),
  its magnitude changed (stiffness × log-uniform ``stiffness_scale``, depth × U(``depth_scale``))
  and its link drawn from ``links``;
- the controller's model wrong by up to ±10 % in link masses and inertias
  (``controller.model_error``; the plant keeps the true robot);
- Gaussian measurement noise on the q and q̇ the controller receives (``simulation.noise``,
  seeded per run);
- the trocar moved by up to ``trocar_offset_m`` (uniform in a ball), with the Cartesian
  references moved alike and q0 re-solved (inverse kinematics) so that the tool starts in the
  same pose relative to the trocar: only reachable positions (q0 inside the joint limits) are
  drawn.

Every variant is validated like a file (``parse_scenario``), then run by ``hqp.run.simulate`` in
local processes (``concurrent.futures.ProcessPoolExecutor``) or on a Dask cluster
(``dask.distributed.Client(address)``; ``pip install hqp[sweep]``). The parameters of run i come
from ``numpy.random.SeedSequence(seed).spawn(N)[i]``, so a sweep is reproducible and does not
depend on the number of workers or on the order in which runs finish.

Outputs: ``sweep.csv`` (one row per run: its parameters and its summary's numbers),
``sweep_summary.json`` and ``sweep.png`` (D max, tool-tip error and stability over the runs).
"""

from __future__ import annotations

import csv
import json
import math
import multiprocessing
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
from tqdm import tqdm

from .build import build_robot
from .config import NoiseConfig, Scenario, parse_scenario
from .errors import HqpError
from .state import TOOL_TIP

#: default bound on the RCM distance D [m] whose share the summary reports
RCM_THRESHOLD = 1e-3
#: [rad] a re-solved q0 stays this far inside the joint limits
IK_MARGIN = math.radians(2.0)
#: how many trocar offsets to draw for one run before giving up on a reachable one
IK_ATTEMPTS = 50
#: how long to try to reach a Dask scheduler before giving up
DASK_CONNECT_TIMEOUT = "10s"


class SweepError(HqpError):
    """A sweep that cannot run: bad arguments, no reachable trocar, no Dask cluster."""


@dataclass(frozen=True)
class Perturbations:
    """The ranges of a sweep's random variations (see the module docstring).

    Attributes:
        timing_s: [s] each event's start moves by U(−timing_s, +timing_s) (not below 0).
        length_scale: each event's window length (t_end − t_start) is scaled by U(lo, hi);
            the ramp shrinks to half the window if it has to.
        stiffness_scale: each event's stiffness k_e is scaled log-uniformly in [lo, hi].
        depth_scale: each event's depth is scaled by U(lo, hi).
        links: the links a collision may hit (uniformly); empty: keep each event's link.
            Links 1 to 6 (link 0 is the fixed base, link 7 carries the tool).
        mass_error, inertia_error: the controller's mass_scale and inertia_scale are
            1 + U(−error, +error).
        q_std_deg [deg], qdot_std_deg_s [deg/s]: the measurement noise of every run (each run
            with its own seed); 0 and 0: no noise.
        trocar_offset_m: [m] the trocar moves uniformly within a ball of this radius
            (0: it stays).
    """

    timing_s: float = 0.5
    length_scale: tuple[float, float] = (0.5, 1.5)
    stiffness_scale: tuple[float, float] = (0.5, 2.0)
    depth_scale: tuple[float, float] = (0.5, 1.5)
    links: tuple[str, ...] = ("link_1", "link_2", "link_3", "link_4", "link_5", "link_6")
    mass_error: float = 0.10
    inertia_error: float = 0.10
    q_std_deg: float = 0.01
    qdot_std_deg_s: float = 0.5
    trocar_offset_m: float = 0.03

    def __post_init__(self) -> None:
        for name in ("length_scale", "stiffness_scale", "depth_scale"):
            lo, hi = getattr(self, name)
            if not 0.0 < lo <= hi or not math.isfinite(hi):
                raise SweepError(f"{name} must be (lo, hi) with 0 < lo <= hi, got {(lo, hi)}")
        for name in ("timing_s", "q_std_deg", "qdot_std_deg_s", "trocar_offset_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise SweepError(f"{name} must be a finite number >= 0, got {value}")
        for name in ("mass_error", "inertia_error"):
            value = getattr(self, name)
            if not 0.0 <= value < 1.0:
                raise SweepError(f"{name} must be in [0, 1), got {value}")


@dataclass(frozen=True)
class Variant:
    """One run of a sweep: its scenario and the parameters drawn for it."""

    index: int
    scenario: Scenario
    parameters: dict


@dataclass
class SweepResult:
    """The rows (one per finished run, in run order), the summary, and whether it was cut short."""

    rows: list[dict]
    summary: dict
    interrupted: bool = False
    parameters: list[str] = field(default_factory=list)  # the columns that are inputs


# -- the variants ---------------------------------------------------------------------------
def shifted_start(robot, q0: np.ndarray, offset: np.ndarray) -> np.ndarray | None:
    """q near q0 [rad] with the tool tip moved by ``offset`` [m] (W) and the tool's orientation
    kept, within the joint limits less ``IK_MARGIN``; None if there is none nearby.

    Damped least squares on the tip's 6-D pose error (Pinocchio's ``log6``), from q0.
    """
    model = robot.pin_model
    data = model.createData()
    fid = model.getFrameId(TOOL_TIP)
    pin.framesForwardKinematics(model, data, q0)
    start = data.oMf[fid]
    target = pin.SE3(start.rotation.copy(), start.translation + np.asarray(offset, dtype=float))
    lower, upper = robot.q_lower + IK_MARGIN, robot.q_upper - IK_MARGIN
    q = np.clip(np.asarray(q0, dtype=float).copy(), lower, upper)
    for _ in range(200):
        pin.framesForwardKinematics(model, data, q)
        error = data.oMf[fid].actInv(target)
        e = pin.log6(error).vector  # [v; ω] in the tip frame
        if np.linalg.norm(e[:3]) < 1e-9 and np.linalg.norm(e[3:]) < 1e-8:
            return q
        J = pin.computeFrameJacobian(model, data, q, fid, pin.ReferenceFrame.LOCAL)
        J = pin.Jlog6(error.inverse()) @ J
        dq = J.T @ np.linalg.solve(J @ J.T + 1e-8 * np.eye(6), e)
        q = np.clip(q + dq, lower, upper)
    return None


def _shift_reference(reference, offset: np.ndarray):
    """A Cartesian reference moved by ``offset`` [m] ('initial' points move with q0)."""
    update = {}
    for key in ("point", "start", "goal"):
        value = getattr(reference, key, None)
        if isinstance(value, list):
            update[key] = [float(x) for x in np.asarray(value) + offset]
    return reference.model_copy(update=update)


def _ball(rng: np.random.Generator, radius: float) -> np.ndarray:
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    return radius * rng.uniform() ** (1.0 / 3.0) * direction


def make_variant(
    scenario: Scenario,
    index: int,
    rng: np.random.Generator,
    perturbations: Perturbations,
    robot,
    source: str = "<sweep>",
) -> Variant:
    """Draw run ``index``'s variant of ``scenario`` from ``rng``; validated like a file."""
    p = perturbations
    params: dict = {}
    # collisions: timing, magnitude, link
    events = []
    for i, event in enumerate(scenario.events):
        length = (event.t_end - event.t_start) * rng.uniform(*p.length_scale)
        t_start = max(0.0, event.t_start + rng.uniform(-p.timing_s, p.timing_s))
        if t_start >= scenario.simulation.duration:  # it has to start within the run
            t_start = event.t_start
        lo, hi = np.log(p.stiffness_scale)
        update = {
            "t_start": float(t_start),
            "t_end": float(t_start + length),
            "ramp": float(min(event.ramp, 0.5 * length)),
            "stiffness": float(event.stiffness * np.exp(rng.uniform(lo, hi))),
            "depth": float(event.depth * rng.uniform(*p.depth_scale)),
            "link": str(rng.choice(p.links)) if p.links else event.link,
        }
        events.append(event.model_copy(update=update))
        params.update({f"event{i}_{key}": value for key, value in update.items() if key != "ramp"})
    # the controller's model
    error = scenario.controller.model_error.model_copy(
        update={
            "mass_scale": float(1.0 + rng.uniform(-p.mass_error, p.mass_error)),
            "inertia_scale": float(1.0 + rng.uniform(-p.inertia_error, p.inertia_error)),
        }
    )
    params.update(mass_scale=error.mass_scale, inertia_scale=error.inertia_scale)
    # measurement noise
    noise = None
    if p.q_std_deg > 0.0 or p.qdot_std_deg_s > 0.0:
        noise = NoiseConfig(
            q_std_deg=p.q_std_deg,
            qdot_std_deg_s=p.qdot_std_deg_s,
            seed=int(rng.integers(0, 2**31 - 1)),
        )
        params.update(q_std_deg=p.q_std_deg, qdot_std_deg_s=p.qdot_std_deg_s, noise_seed=noise.seed)
    # the trocar, the Cartesian references and q0 move together
    robot_config, scene, stack = scenario.robot, scenario.scene, scenario.controller.stack
    if scene.trocar is not None and p.trocar_offset_m > 0.0:
        q0 = np.deg2rad(robot_config.q0_deg)
        for _ in range(IK_ATTEMPTS):
            offset = _ball(rng, p.trocar_offset_m)
            q = shifted_start(robot, q0, offset)
            if q is not None:
                break
        else:
            raise SweepError(
                f"run {index}: no reachable trocar within {p.trocar_offset_m} m "
                f"in {IK_ATTEMPTS} draws (q0 stays {math.degrees(IK_MARGIN):g} deg inside "
                "the joint limits)"
            )
        scene = scene.model_copy(
            update={"trocar": [float(x) for x in np.asarray(scene.trocar) + offset]}
        )
        robot_config = robot_config.model_copy(update={"q0_deg": [float(x) for x in np.rad2deg(q)]})
        stack = [
            task.model_copy(update={"reference": _shift_reference(task.reference, offset)})
            if task.type == "cartesian_impedance"
            else task
            for task in stack
        ]
        params.update(
            {
                f"trocar_offset_{axis}_mm": float(1e3 * d)
                for axis, d in zip("xyz", offset, strict=True)
            }
        )
    controller = scenario.controller.model_copy(update={"model_error": error, "stack": stack})
    simulation = scenario.simulation.model_copy(update={"noise": noise})
    variant = scenario.model_copy(
        update={
            "name": f"{scenario.name}_run{index}",
            "robot": robot_config,
            "scene": scene,
            "controller": controller,
            "simulation": simulation,
            "events": events,
        }
    )
    # model_copy does not validate: check the variant as if it were a file
    variant = parse_scenario(variant.model_dump(), f"{source} (sweep run {index})")
    return Variant(index, variant, params)


def make_variants(
    scenario: Scenario,
    runs: int,
    seed: int = 0,
    perturbations: Perturbations | None = None,
    source: str = "<sweep>",
) -> list[Variant]:
    """The ``runs`` variants of a sweep; run i draws from ``SeedSequence(seed).spawn(runs)[i]``."""
    if runs < 1:
        raise SweepError(f"--runs must be at least 1, got {runs}")
    if seed < 0:
        raise SweepError(f"--seed must be >= 0, got {seed}")
    perturbations = perturbations or Perturbations()
    robot = build_robot(scenario.robot)
    unknown = [link for link in perturbations.links if link not in robot.link_names]
    if unknown:
        raise SweepError(
            f"unknown links {unknown} in the sweep's links; available: {robot.link_names}"
        )
    children = np.random.SeedSequence(seed).spawn(runs)
    return [
        make_variant(scenario, i, np.random.default_rng(child), perturbations, robot, source)
        for i, child in enumerate(children)
    ]


# -- one run --------------------------------------------------------------------------------
#: summary.json entries copied into the table, and their column names
_METRICS = {
    "rcm_distance_max_m": "rcm_distance_max_m",
    "rcm_distance_max_collision_m": "rcm_distance_max_collision_m",
    "tooltip_error_max_m": "tooltip_error_max_m",
    "tooltip_error_rms_m": "tooltip_error_rms_m",
    "posture_deflection_max_deg": "posture_deflection_max_deg",
    "posture_recovery_error_deg": "posture_recovery_error_deg",
    "collision_external_torque_peak_nm": "collision_external_torque_peak_nm",
    "torque_saturation_fraction": "torque_saturation_fraction",
    "solver_failures": "solver_failures",
    "tau_c_peak_nm": "tau_c_peak_nm",
    "simulated_s": "simulated_s",
    "wall_time_s": "wall_time_s",
}


def run_variant(variant: Variant, duration: float | None = None, solver: str | None = None) -> dict:
    """Simulate one variant; its table row. Never raises: an unexpected error becomes a row
    with ``error`` set (so one bad run cannot take the sweep, or a Dask worker, down)."""
    from .run import simulate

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


# -- the sweep ------------------------------------------------------------------------------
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
        duration: override of ``simulation.duration`` [s] for every run.
        dask: a Dask scheduler address (or a ``distributed.Client``): run there instead.
        threshold_m: the bound on D [m] whose share the summary reports.

    A KeyboardInterrupt stops the sweep: the runs finished so far are returned with
    ``interrupted`` set (the CLI writes them, then exits 130).

    Local workers are spawned (fresh interpreters): a script that calls this with more than
    one worker needs the usual ``if __name__ == "__main__":`` guard.
    """
    if workers is not None and workers < 1:
        raise SweepError(f"--workers must be at least 1, got {workers}")
    if duration is not None and not (math.isfinite(duration) and duration > 0.0):
        raise SweepError(f"--duration must be > 0 s, got {duration}")
    perturbations = perturbations or Perturbations()
    variants = make_variants(scenario, runs, seed, perturbations, source)
    start = time.perf_counter()
    bar = tqdm(total=runs, desc=f"sweep {scenario.name}", unit="run", disable=not progress)
    rows: list[dict] = []
    interrupted = False

    def collect(row: dict) -> None:
        rows.append(row)
        bar.update(1)
        bar.set_postfix(unstable=sum(not r["stable"] for r in rows), refresh=False)

    try:
        if dask is not None:
            backend = "dask"
            interrupted = _run_dask(dask, variants, duration, solver, collect)
        elif workers == 1 or runs == 1:
            backend, workers = "serial", 1
            try:
                for variant in variants:
                    row = run_variant(variant, duration, solver)
                    if str(row["stop_reason"]).startswith("interrupted"):
                        interrupted = True  # simulate() caught the KeyboardInterrupt: stop here
                        break
                    collect(row)
            except KeyboardInterrupt:  # between two runs
                interrupted = True
        else:
            backend = "processes"
            workers = min(workers or multiprocessing.cpu_count(), runs)
            interrupted = _run_processes(variants, workers, duration, solver, collect)
    finally:
        bar.close()
    rows = [r for r in rows if not str(r["stop_reason"]).startswith("interrupted")]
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


def _failed_row(variant: Variant, error: BaseException) -> dict:
    """The row of a run whose worker failed (died, or could not return the result)."""
    row = {"run": variant.index, **variant.parameters, "stable": False, "error": True}
    row["stop_reason"] = f"error: the worker failed: {type(error).__name__}: {error}"
    row.update({column: None for column in _METRICS.values()})
    return row


def _run_processes(variants, workers, duration, solver, collect: Callable) -> bool:
    # spawn: a fresh interpreter per worker, no state (threads, MuJoCo, locks) forked from ours
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=context)
    futures = {pool.submit(run_variant, v, duration, solver): v for v in variants}
    seen = set()

    def take(future) -> None:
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


def _run_dask(dask, variants, duration, solver, collect: Callable) -> bool:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError:
        raise SweepError(
            "--dask needs dask.distributed: pip install 'hqp[sweep]' (or 'dask[distributed]')"
        ) from None
    own = not isinstance(dask, Client)
    if own:
        try:
            client = Client(dask, timeout=DASK_CONNECT_TIMEOUT)
        except (OSError, TimeoutError, ValueError) as error:
            raise SweepError(f"cannot connect to the Dask scheduler at {dask!r}: {error}") from None
    else:
        client = dask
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


# -- the table, its summary and the plot ----------------------------------------------------
def _stats(values: Iterable) -> dict | None:
    x = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if not x.size:
        return None
    return {
        "median": float(np.median(x)),
        "p95": float(np.percentile(x, 95)),
        "max": float(np.max(x)),
        "count": int(x.size),
    }


def summarize_sweep(rows: Sequence[dict], runs: int, threshold_m: float = RCM_THRESHOLD) -> dict:
    """Shares and statistics over the runs. Shares are of the ``runs`` asked for; statistics
    (median, p95, max) are over the stable runs (an unstable run's numbers stop at its end)."""
    stable = [r for r in rows if r["stable"]]
    within = [
        r
        for r in stable
        if r["rcm_distance_max_m"] is not None and r["rcm_distance_max_m"] <= threshold_m
    ]
    return {
        "runs": runs,
        "finished": len(rows),
        "stable": len(stable),
        "unstable": len(rows) - len(stable),
        "errors": sum(bool(r.get("error")) for r in rows),
        "rcm_threshold_m": threshold_m,
        "within_threshold_and_stable": len(within),
        "share_within_threshold_and_stable": len(within) / runs if runs else None,
        "share_stable": len(stable) / runs if runs else None,
        "rcm_distance_max_m": _stats(r["rcm_distance_max_m"] for r in stable),
        "rcm_distance_max_collision_m": _stats(r["rcm_distance_max_collision_m"] for r in stable),
        "tooltip_error_max_m": _stats(r["tooltip_error_max_m"] for r in stable),
        "tooltip_error_rms_m": _stats(r["tooltip_error_rms_m"] for r in stable),
        "posture_recovery_error_deg": _stats(r["posture_recovery_error_deg"] for r in stable),
        "solver_failures": int(sum(r["solver_failures"] or 0 for r in rows)),
        "unstable_runs": [
            {"run": r["run"], "stop_reason": r["stop_reason"]} for r in rows if not r["stable"]
        ],
    }


def format_sweep_summary(summary: dict) -> str:
    """The printed summary: counts, the share within the RCM bound, statistics in mm."""
    runs = summary["runs"]
    thr_mm = 1e3 * summary["rcm_threshold_m"]
    lines = [
        f"sweep of {summary.get('scenario', '?')} [{summary.get('solver', '?')}]: "
        f"{summary['finished']} of {runs} runs finished"
        + (" (interrupted)" if summary.get("interrupted") else ""),
        f"  stable: {summary['stable']} of {runs} ({100 * summary['share_stable']:.1f} %)",
        f"  D <= {thr_mm:g} mm and stable: {summary['within_threshold_and_stable']} of {runs} "
        f"({100 * summary['share_within_threshold_and_stable']:.1f} %)",
    ]
    for key, label, scale, unit in (
        ("rcm_distance_max_m", "D max", 1e3, "mm"),
        ("rcm_distance_max_collision_m", "D max in collision", 1e3, "mm"),
        ("tooltip_error_max_m", "tool-tip error max", 1e3, "mm"),
        ("tooltip_error_rms_m", "tool-tip error rms", 1e3, "mm"),
        ("posture_recovery_error_deg", "posture recovery error", 1.0, "deg"),
    ):
        s = summary.get(key)
        if s:
            lines.append(
                f"  {label:<24} median {scale * s['median']:.3g}, p95 {scale * s['p95']:.3g}, "
                f"max {scale * s['max']:.3g} {unit} (stable runs)"
            )
    lines.append(f"  solver failures (ticks): {summary['solver_failures']}")
    if summary["errors"]:
        lines.append(f"  runs that raised an error: {summary['errors']}")
    for r in summary["unstable_runs"][:10]:
        lines.append(f"  run {r['run']}: {r['stop_reason']}")
    if len(summary["unstable_runs"]) > 10:
        lines.append(f"  ... and {len(summary['unstable_runs']) - 10} more unstable runs")
    return "\n".join(lines)


def write_sweep(result: SweepResult, out: Path, plot: bool = True) -> list[Path]:
    """sweep.csv, sweep_summary.json and (``plot``) sweep.png in ``out``; the paths written."""
    out.mkdir(parents=True, exist_ok=True)
    columns = ["run", "stable", "stop_reason", *_METRICS.values(), "error", *result.parameters]
    paths = [out / "sweep.csv", out / "sweep_summary.json"]
    with paths[0].open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        for row in result.rows:
            writer.writerow({k: "" if row.get(k) is None else row.get(k) for k in columns})
    paths[1].write_text(json.dumps(result.summary, indent=2) + "\n")
    if plot:
        paths.append(out / "sweep.png")
        plot_sweep(result, paths[-1])
    return paths


def plot_sweep(result: SweepResult, path: Path) -> None:
    """D max and the tool-tip error over the runs, unstable runs marked, and stability."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows, summary = result.rows, result.summary
    run = np.array([r["run"] for r in rows], dtype=int)
    stable = np.array([bool(r["stable"]) for r in rows], dtype=bool)

    def column(key: str, scale: float) -> np.ndarray:
        return np.array([np.nan if r[key] is None else scale * r[key] for r in rows], dtype=float)

    D, tip = column("rcm_distance_max_m", 1e3), column("tooltip_error_max_m", 1e3)
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True, height_ratios=[3, 3, 1])
    for ax, y, label in ((axes[0], D, "D max [mm]"), (axes[1], tip, "tool-tip error max [mm]")):
        ax.plot(run[stable], y[stable], "o", ms=3, color="tab:blue", label="stable")
        if np.any(~stable):
            ax.plot(run[~stable], y[~stable], "x", ms=5, color="tab:red", label="unstable")
        ax.set_ylabel(label)
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
    thr = 1e3 * summary["rcm_threshold_m"]
    axes[0].axhline(thr, color="tab:red", lw=0.8, ls=":", label=f"{thr:g} mm")
    axes[0].legend(fontsize=8, loc="upper right")
    axes[2].bar(run, np.ones_like(run), color=np.where(stable, "tab:green", "tab:red"), width=1.0)
    axes[2].set_yticks([])
    axes[2].set_ylabel("stable")
    axes[2].set_xlabel("run")
    share = summary["share_within_threshold_and_stable"]
    axes[0].set_title(
        f"{summary.get('scenario', '')}: {summary['runs']} runs, "
        f"{100 * summary['share_stable']:.0f} % stable, "
        f"{100 * share:.0f} % with D <= {thr:g} mm and stable"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
