"""What each ``hqp`` command does, given its parsed arguments (``hqp.apps.cli`` parses them):
each returns the command's exit status (``EXIT_*``; bad input raises ``HqpError``, which
``hqp.apps.cli.main`` turns into exit 2)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from hqp.core.errors import ConfigError

EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


def check_command(args: argparse.Namespace) -> int:
    from hqp.config.build import build_robot
    from hqp.config.feasibility import scenario_warnings
    from hqp.config.scenario import load_scenario, real_arm_settings

    status = 0
    for path in args.configs:
        try:
            scenario = load_scenario(path)
        except ConfigError as error:
            print(error, file=sys.stderr)
            status = EXIT_BAD_INPUT
            continue
        levels = " > ".join(f"{t.name} ({t.type})" for t in scenario.controller.stack)
        real = real_arm_settings(scenario)
        conditions = f"; real arm: {', '.join(real)}" if real else ""
        print(
            f"{path}: ok: {scenario.name}, solver {scenario.controller.solver}, stack {levels}"
            + conditions
        )
        for warning in scenario_warnings(scenario, build_robot(scenario.robot)):
            print(f"{path}: warning: {warning}", file=sys.stderr)
    return status


def run_command(args: argparse.Namespace) -> int:
    from pathlib import Path

    from hqp.apps.outdir import write_outputs
    from hqp.apps.tables import run_table
    from hqp.config.scenario import load_scenario
    from hqp.sim.run import simulate

    scenario = _checked(_with_backend(load_scenario(args.config), args), args)
    out = _out(args, Path("runs") / scenario.name, "summary.json")
    recorder = _recorder(args, out, out / "video.mp4")
    result = simulate(scenario, solver=args.solver, progress=not args.quiet, sink=recorder)
    if recorder is not None:
        result.summary.update(recorder.numbers())
    written = write_outputs(result, out, figures=not args.no_figures)
    notes = _show(args, run_table, result.summary)
    print(f"wrote {out}/" + ", ".join(written), file=notes)
    if recorder is not None:
        print(recorder.report(result.summary), file=notes)
    return run_status("run", result)


def _show(args: argparse.Namespace, table, data: dict):
    """Print ``data`` (a summary, a comparison) as ``table`` gives it, or with ``--json`` as
    the JSON its file holds; where the command's other lines go (stderr with ``--json``, so
    that stdout is the JSON alone)."""
    if getattr(args, "json", False):
        from hqp.core.files import json_text

        sys.stdout.write(json_text(data))
        return sys.stderr
    print(table(data))
    return sys.stdout


def run_status(command: str, result) -> int:
    """The exit status of ``hqp <command>``'s finished run (``RunResult``), and the line on
    stderr that says why where it is not 0: interrupted (the log holds the ticks before), or
    stopped early (its stop reason)."""
    if result.interrupted:
        print(f"hqp {command}: {result.stop_reason}; the log holds the ticks before",
              file=sys.stderr)  # fmt: skip
        return EXIT_INTERRUPTED
    if not result.stable:
        print(f"hqp {command}: {result.stop_reason}", file=sys.stderr)
        return EXIT_FAILED
    return 0


def sweep_command(args: argparse.Namespace) -> int:
    import multiprocessing
    from pathlib import Path

    from hqp.apps.sweep import (
        check_arguments,
        check_room,
        format_sweep_summary,
        run_sweep,
        write_sweep,
    )
    from hqp.config.scenario import load_scenario

    scenario = _with_backend(load_scenario(args.config), args)
    check_arguments(args.runs, args.workers, args.seed)
    perturbations = _perturbations(args, scenario)
    local = min(args.workers or multiprocessing.cpu_count(), max(args.runs, 1))
    scenario = _checked(scenario, args, copies=1 if args.dask else local)
    out = _out(args, Path("runs") / f"{scenario.name}_sweep", "sweep.csv")
    check_room(args.runs, out)
    result = run_sweep(
        scenario,
        args.runs,
        workers=args.workers,
        seed=args.seed,
        duration=args.duration,
        dask=args.dask,
        perturbations=perturbations,
        solver=args.solver,
        progress=not args.quiet,
        source=args.config,
    )
    paths = write_sweep(result, out)
    print(format_sweep_summary(result.summary))
    print("wrote " + ", ".join(str(p) for p in paths))
    if result.interrupted:
        print(
            f"hqp sweep: interrupted; the table and the summary hold the "
            f"{result.summary['finished']} runs that finished, {result.summary['not_run']} did "
            "not run",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    if result.summary["errors"]:
        print(
            f"hqp sweep: {result.summary['errors']} runs raised an error (stop_reason in "
            "sweep.csv)",
            file=sys.stderr,
        )
        return EXIT_FAILED
    return 0


def margins_command(args: argparse.Namespace) -> int:
    import multiprocessing
    from pathlib import Path

    from hqp.apps.margins import MarginOptions, format_margins, measure_margins, write_margins
    from hqp.apps.sweep import check_arguments
    from hqp.config.scenario import load_scenario

    scenario = _with_backend(load_scenario(args.config), args)
    options = MarginOptions(
        d_max_m=1e-3 * args.d_max_mm, tip_error_m=1e-3 * args.tip_error_mm,
        latency_max=args.latency_max, loss_max=args.loss_max, loss_tolerance=args.loss_tol,
        payload_max_kg=args.payload_max, payload_tolerance_kg=args.payload_tol,
        burst=args.burst, seed=args.seed, points=args.points,
    )  # fmt: skip
    check_arguments(1, args.workers, args.seed)
    local = min(args.workers or multiprocessing.cpu_count(), 4 * args.points)
    scenario = _checked(scenario, args, copies=1 if args.scheduler else local)
    out = _out(args, Path("runs") / f"{scenario.name}_margins", "margins.json")

    def progress(message: str) -> None:
        if not args.quiet:
            print(f"hqp margins: {message}", file=sys.stderr)

    result = measure_margins(
        scenario, options, workers=args.workers, dask=args.scheduler, duration=args.duration,
        solver=args.solver, source=args.config, progress=progress,
    )  # fmt: skip
    paths = write_margins(result, out)
    print(format_margins(result.record))
    print("wrote " + ", ".join(str(p) for p in paths))
    if result.interrupted:
        print("hqp margins: interrupted; margins.json holds the rounds that finished",
              file=sys.stderr)  # fmt: skip
        return EXIT_INTERRUPTED
    errors = [p for e in result.record["searches"].values() for p in e["points"] if p["error"]]
    if errors or result.nominal["error"]:
        print(f"hqp margins: {len(errors) + result.nominal['error']} runs raised an error "
              "(stop_reason in margins.json)", file=sys.stderr)  # fmt: skip
        return EXIT_FAILED
    return 0


def _perturbations(args: argparse.Namespace, scenario):
    """The sweep's ``Perturbations``: the defaults, with the real-arm conditions of
    ``--real-arm`` (a real link's and drives' set) and of their own options (which take
    precedence), and ``--elbow``; a latency range that is not whole control periods is refused
    (``SweepError``)."""
    from hqp.apps.sweep import REAL_ARM, Perturbations, latency_periods

    real: dict[str, Any] = dict(REAL_ARM) if args.real_arm else {}
    given = {
        "latency_ms": args.latency_ms, "packet_loss": args.packet_loss,
        "max_burst": args.burst, "coulomb_friction": args.coulomb,
        "payload_error": args.payload_error,
    }  # fmt: skip
    real.update({key: value for key, value in given.items() if value is not None})
    perturbations = Perturbations(**real, elbow=args.elbow)
    latency_periods(perturbations.latency_ms, scenario.simulation.control_period)
    if perturbations.payload_error > 0.0 and scenario.robot.payload is None:
        print(f"hqp sweep: {args.config}: robot.payload is none: the payload error varies "
              "nothing (it is a fraction of robot.payload.mass)", file=sys.stderr)  # fmt: skip
    return perturbations


def compare_command(args: argparse.Namespace) -> int:
    from pathlib import Path

    from hqp.apps.compare import SOLVER_PAIR, compare, write_compare
    from hqp.apps.outdir import prepare_out
    from hqp.apps.tables import compare_table
    from hqp.config.scenario import load_scenario

    scenario = _checked(_with_backend(load_scenario(args.config), args), args)
    out = _out(args, Path("runs") / f"{scenario.name}_compare", "compare.json")
    for name in SOLVER_PAIR:  # (each solver's outputs go in a subfolder)
        prepare_out(out / name)
    recorders = {}
    if args.video is not None or args.stills:
        recorders = {
            name: _recorder(args, out / name, out / name / "video.mp4", label=name)
            for name in SOLVER_PAIR
        }
    report, runs = compare(scenario, progress=not args.quiet, sinks=recorders)
    written = write_compare(report, runs, out)
    notes = _show(args, compare_table, report)
    print(f"wrote {out}/" + ", ".join(written), file=notes)
    for name, recorder in recorders.items():
        print(f"{name}: {recorder.report(runs[name].summary)}", file=notes)
    if args.video is not None:
        from hqp.viz.render import side_by_side

        both = Path(args.video) if args.video else out / "compare.mp4"
        frames = side_by_side([out / name / "video.mp4" for name in recorders], both, args.fps)
        print(f"video: {both}: {' | '.join(recorders)} side by side, {frames} frames", file=notes)
    unstable = [name for name, run in runs.items() if not run.stable]
    for name in unstable:
        print(f"hqp compare: {name}: {runs[name].stop_reason}", file=sys.stderr)
    return EXIT_FAILED if unstable else 0


def view_command(args: argparse.Namespace) -> int:
    from hqp.apps.tables import run_table
    from hqp.config.scenario import load_scenario
    from hqp.sim.run import simulate
    from hqp.viz.render import LiveView, display_problem

    problem = display_problem()
    if problem is not None:
        print(f"hqp view: no viewer: {problem}; `hqp run --video` renders without one",
              file=sys.stderr)  # fmt: skip
        return EXIT_BAD_INPUT
    scenario = _checked(_with_backend(load_scenario(args.config), args), args)
    view = LiveView(args.camera)
    try:
        result = simulate(scenario, solver=args.solver, sink=view)
        print(run_table(result.summary))
        print(f"hqp view: {result.stop_reason}; close the window to exit")
        view.wait()
    finally:
        view.shut()
    closed = result.stop_reason.startswith("interrupted")  # (the window closed: a normal end)
    return 0 if result.stable or closed else 1


def _recorder(args: argparse.Namespace, out, default_video, label: str | None = None):
    """The ``Recorder`` of ``--video`` and ``--stills`` (None without either); checks the
    video extra first, so that a missing one stops the command before the run."""
    if args.video is None and not args.stills:
        return None
    from pathlib import Path

    from hqp.viz.render import Recorder, VideoOptions, require_video

    video = None
    if args.video is not None:
        require_video()
        video = Path(args.video) if args.video and label is None else default_video
    options = VideoOptions(
        path=video, fps=args.fps, size=args.resolution, camera=args.camera,
        stills=args.stills or (), stills_dir=out, label=label,
    )  # fmt: skip
    return Recorder(options)


def bench_command(args: argparse.Namespace) -> int:
    from hqp.apps.bench import BenchOptions, main, parse_list

    backends = None if args.backends is None else parse_list(args.backends, str)
    options = BenchOptions(
        config=args.config,
        out=args.out,
        ticks=args.ticks,
        warmup=args.warmup,
        scaling_ticks=args.scaling_ticks,
        levels=parse_list(args.levels),
        joints=parse_list(args.joints),
        backends=backends,
        plots=not args.no_plots,
        backend=args.backend or "compiled",
        qp_engine=args.qp_engine,
    )
    return main(options)


def _checked(scenario, args: argparse.Namespace, copies: int = 1):
    """``scenario`` to run for ``--duration`` (None: its own), before anything runs: refused
    (``ConfigError``, exit 2) if that is not a finite number of seconds > 0, ends before a
    collision starts (the file's rule) or needs a log larger than the memory allows (for
    ``copies`` runs at once); a note on stderr for a collision the run ends during."""
    from hqp.sim.run import check_log_memory, cut_event_notes, with_duration

    scenario = with_duration(scenario, args.duration, args.config)
    key = "simulation.duration" if args.duration is None else "--duration"
    check_log_memory(scenario, args.config, key, copies)
    for note in cut_event_notes(scenario):
        print(f"hqp {args.command}: {note}", file=sys.stderr)
    return scenario


def _out(args: argparse.Namespace, default, marker: str):
    """The output folder (``--out``, else ``default``), created and checked writable before
    anything runs (``OutputError``, exit 2); a note when it holds an earlier run's ``marker``
    file, which this run overwrites."""
    from pathlib import Path

    from hqp.apps.outdir import prepare_out

    out = Path(args.out) if args.out else default
    if prepare_out(out, marker):
        print(f"hqp {args.command}: overwriting the earlier run in {out}/", file=sys.stderr)
    return out


def _with_backend(scenario, args: argparse.Namespace):
    """``scenario`` with ``controller.backend`` and ``controller.qp.engine`` set as ``--backend``
    and ``--qp-engine`` say (where not given: as the file says)."""
    return with_overrides(scenario, args.backend, getattr(args, "qp_engine", None))


def with_overrides(scenario, backend: str | None, qp_engine: str | None):
    """``scenario`` with ``controller.backend`` = ``backend`` and ``controller.qp.engine`` =
    ``qp_engine`` (None: unchanged)."""
    cc = scenario.controller
    if backend is not None:
        cc = cc.model_copy(update={"backend": backend})
    if qp_engine is not None:
        cc = cc.model_copy(update={"qp": cc.qp.model_copy(update={"engine": qp_engine})})
    return scenario if cc is scenario.controller else scenario.model_copy(update={"controller": cc})
