"""The ``hqp`` command line: check, run, compare, view, bench, sweep, margins.

Exit status: 0 success, 1 a run that failed (diverged, solver failure, outputs that could not
be written), 2 bad input (a config that does not validate, a missing file, a --duration or --out
that cannot be used; all found before anything runs), 130 interrupted; bad input never prints a
traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from hqp.core.errors import ConfigError, HqpError

EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


def _check(args: argparse.Namespace) -> int:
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
    return status


def _run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from hqp.apps.outdir import write_outputs
    from hqp.config.scenario import load_scenario
    from hqp.sim.run import format_summary, simulate

    scenario = _checked(_with_backend(load_scenario(args.config), args.backend), args)
    out = _out(args, Path("runs") / scenario.name, "summary.json")
    recorder = _recorder(args, out, out / "video.mp4")
    result = simulate(scenario, solver=args.solver, progress=not args.quiet, sink=recorder)
    if recorder is not None:
        result.summary.update(recorder.numbers())
    written = write_outputs(result, out, figures=not args.no_figures)
    print(format_summary(result.summary))
    print(f"wrote {out}/" + ", ".join(written))
    if recorder is not None:
        print(recorder.report(result.summary))
    if result.interrupted:
        print(f"hqp run: {result.stop_reason}; the log holds the ticks before", file=sys.stderr)
        return EXIT_INTERRUPTED
    if not result.stable:
        print(f"hqp run: {result.stop_reason}", file=sys.stderr)
        return EXIT_FAILED
    return 0


def _sweep(args: argparse.Namespace) -> int:
    import multiprocessing
    from pathlib import Path

    from hqp.apps.sweep import check_arguments, format_sweep_summary, run_sweep, write_sweep
    from hqp.config.scenario import load_scenario

    scenario = _with_backend(load_scenario(args.config), args.backend)
    check_arguments(args.runs, args.workers, args.seed)
    perturbations = _perturbations(args, scenario)
    local = min(args.workers or multiprocessing.cpu_count(), max(args.runs, 1))
    scenario = _checked(scenario, args, copies=1 if args.dask else local)
    out = _out(args, Path("runs") / f"{scenario.name}_sweep", "sweep.csv")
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


def _margins(args: argparse.Namespace) -> int:
    import multiprocessing
    from pathlib import Path

    from hqp.apps.margins import MarginOptions, format_margins, measure_margins, write_margins
    from hqp.apps.sweep import check_arguments
    from hqp.config.scenario import load_scenario

    scenario = _with_backend(load_scenario(args.config), args.backend)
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
    precedence); a latency range that is not whole control periods is refused (``SweepError``)."""
    from hqp.apps.sweep import REAL_ARM, Perturbations, latency_periods

    real: dict[str, Any] = dict(REAL_ARM) if args.real_arm else {}
    given = {
        "latency_ms": args.latency_ms, "packet_loss": args.packet_loss,
        "max_burst": args.burst, "coulomb_friction": args.coulomb,
        "payload_error": args.payload_error,
    }  # fmt: skip
    real.update({key: value for key, value in given.items() if value is not None})
    perturbations = Perturbations(**real)
    latency_periods(perturbations.latency_ms, scenario.simulation.control_period)
    if perturbations.payload_error > 0.0 and scenario.robot.payload is None:
        print(f"hqp sweep: {args.config}: robot.payload is none: the payload error varies "
              "nothing (it is a fraction of robot.payload.mass)", file=sys.stderr)  # fmt: skip
    return perturbations


def _range(text: str) -> tuple[float, float]:
    """``LO,HI`` as two finite numbers >= 0, LO <= HI (an argparse type)."""
    parts = text.split(",")
    try:
        lo, hi = (float(x) for x in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected LO,HI (two numbers)") from None
    if not (0.0 <= lo <= hi < float("inf")):
        raise argparse.ArgumentTypeError(f"{text!r}: expected 0 <= LO <= HI, finite")
    return lo, hi


def _non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (0.0 <= value < float("inf")):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number >= 0")
    return value


def _compare(args: argparse.Namespace) -> int:
    from pathlib import Path

    from hqp.apps.compare import SOLVER_PAIR, compare, format_compare, write_compare
    from hqp.apps.outdir import prepare_out
    from hqp.config.scenario import load_scenario

    scenario = _checked(_with_backend(load_scenario(args.config), args.backend), args)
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
    print(format_compare(report))
    print(f"wrote {out}/" + ", ".join(written))
    for name, recorder in recorders.items():
        print(f"{name}: {recorder.report(runs[name].summary)}")
    if args.video is not None:
        from hqp.viz.render import side_by_side

        both = Path(args.video) if args.video else out / "compare.mp4"
        frames = side_by_side([out / name / "video.mp4" for name in recorders], both, args.fps)
        print(f"video: {both}: {' | '.join(recorders)} side by side, {frames} frames")
    unstable = [name for name, run in runs.items() if not run.stable]
    for name in unstable:
        print(f"hqp compare: {name}: {runs[name].stop_reason}", file=sys.stderr)
    return EXIT_FAILED if unstable else 0


def _view(args: argparse.Namespace) -> int:
    from hqp.config.scenario import load_scenario
    from hqp.sim.run import format_summary, simulate
    from hqp.viz.render import LiveView, display_problem

    problem = display_problem()
    if problem is not None:
        print(f"hqp view: no viewer: {problem}; `hqp run --video` renders without one",
              file=sys.stderr)  # fmt: skip
        return EXIT_BAD_INPUT
    scenario = _checked(_with_backend(load_scenario(args.config), args.backend), args)
    view = LiveView(args.camera)
    try:
        result = simulate(scenario, solver=args.solver, sink=view)
        print(format_summary(result.summary))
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


def _add_video(parser, default: str) -> None:
    """--video [FILE], --fps, --resolution, --camera, --stills."""
    from hqp.viz.render import DEFAULT_FPS, DEFAULT_SIZE

    video = parser.add_argument_group("video (pip install 'hqp[video]'; headless: MUJOCO_GL=egl)")
    video.add_argument(
        "--video", nargs="?", const="", metavar="FILE", help=f"write an MP4 (default: {default})"
    )
    video.add_argument(
        "--fps", type=_positive_float, default=DEFAULT_FPS, metavar="N",
        help="frames per simulated second (default: %(default)g)",
    )  # fmt: skip
    video.add_argument(
        "--resolution", type=_resolution, default=DEFAULT_SIZE, metavar="WxH",
        help=f"frame size in pixels (default: {DEFAULT_SIZE[0]}x{DEFAULT_SIZE[1]})",
    )  # fmt: skip
    _add_camera(video)
    video.add_argument(
        "--stills", type=_times, metavar="T,...",
        help="also write PNG stills at these times [s] (still_<T>s.png in the output folder)",
    )  # fmt: skip


def _add_camera(parser) -> None:
    from hqp.viz.render import CAMERAS

    parser.add_argument(
        "--camera", type=_camera, default="overview", metavar="VIEW",
        help=f"{', '.join(CAMERAS)} (default: %(default)s), AZIMUTH,ELEVATION,DISTANCE "
        "(deg, deg, m; looking at the trocar) or name:CAMERA (one of the model's)",
    )  # fmt: skip


def _argument(parse):
    """An argparse type from a parser of ``hqp.viz.render`` that raises ValueError."""

    def convert(text: str):  # (argparse shows an ArgumentTypeError's message, not a ValueError's)
        try:
            return parse(text)
        except ValueError as error:
            raise argparse.ArgumentTypeError(str(error)) from None

    return convert


def _resolution(text: str) -> tuple[int, int]:
    from hqp.viz.render import parse_resolution

    return _argument(parse_resolution)(text)


def _camera(text: str):
    from hqp.viz.render import parse_camera

    return _argument(parse_camera)(text)


def _times(text: str) -> tuple[float, ...]:
    from hqp.viz.render import parse_times

    return _argument(parse_times)(text)


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number > 0")
    return value


def _bench(args: argparse.Namespace) -> int:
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


def _with_backend(scenario, backend: str | None):
    """``scenario`` with ``controller.backend`` set to ``backend`` (None: as the file says)."""
    if backend is None:
        return scenario
    controller = scenario.controller.model_copy(update={"backend": backend})
    return scenario.model_copy(update={"controller": controller})


def _add_backend(parser, what: str) -> None:
    parser.add_argument("--backend", choices=("compiled", "python"), help=what)


def _solver_name(name: str) -> str:
    from hqp.solvers.registry import SOLVERS

    if name not in SOLVERS:
        raise argparse.ArgumentTypeError(
            f"unknown solver {name!r}; available: {', '.join(SOLVERS)}"
        )
    return name


def _add_bench(sub) -> None:
    bench = sub.add_parser(
        "bench", help="time each solver's tick, the cascade's QPs on every QP backend, scaling"
    )
    default = " (default: %(default)s)"
    bench.add_argument("config", nargs="?", default="configs/paper.yaml", metavar="CONFIG")
    bench.add_argument(
        "--out",
        default="runs/bench",
        metavar="DIR",
        help="folder" + default + "; bench/results updates the record the README quotes",
    )
    bench.add_argument("--ticks", type=int, default=5000, metavar="N", help="timed ticks" + default)
    bench.add_argument("--warmup", type=int, default=500, metavar="N", help="untimed" + default)
    bench.add_argument(
        "--scaling-ticks", type=int, default=1000, metavar="N", help="per scaling point" + default
    )
    bench.add_argument("--levels", default="1,2,3,4,5,6", metavar="LIST", help="levels" + default)
    bench.add_argument("--joints", default="7,14,28", metavar="LIST", help="arm sizes" + default)
    bench.add_argument("--backends", metavar="LIST", help="qpsolvers backends (default: all)")
    bench.add_argument("--no-plots", action="store_true", help="write bench.json and .csv only")
    _add_backend(bench, "compiled (default): also time the compiled projector tick; python: not")
    bench.set_defaults(func=_bench)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hqp", description="Strict task hierarchies for torque-controlled surgical robot arms."
    )
    parser.add_argument("--version", action="version", version=f"hqp {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    check = sub.add_parser("check", help="validate scenario files")
    check.add_argument("configs", nargs="+", metavar="CONFIG")
    check.set_defaults(func=_check)

    run = sub.add_parser(
        "run", help="simulate a scenario in MuJoCo and write its log, summary and figures"
    )
    run.add_argument("config", metavar="CONFIG")
    run.add_argument("--out", metavar="DIR", help="output folder (default: runs/<scenario name>)")
    run.add_argument("--solver", type=_solver_name, help="override controller.solver")
    run.add_argument("--duration", type=float, metavar="S", help="override simulation.duration [s]")
    run.add_argument("--no-figures", action="store_true", help="write summary and log only")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_backend(run, "override controller.backend (where the tick runs)")
    _add_video(run, "video.mp4 in the output folder")
    run.set_defaults(func=_run)

    comp = sub.add_parser("compare", help="run the projector and the cascade QP on one scenario")
    comp.add_argument("config", metavar="CONFIG")
    comp.add_argument("--out", metavar="DIR", help="output folder (default: runs/<name>_compare)")
    comp.add_argument("--duration", type=float, metavar="S", help="override simulation.duration")
    comp.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_backend(comp, "override controller.backend (where the tick runs)")
    _add_video(comp, "compare.mp4 in the output folder: both solvers side by side")
    comp.set_defaults(func=_compare)

    view = sub.add_parser(
        "view", help="run a scenario live in MuJoCo's interactive viewer (needs a display)"
    )
    view.add_argument("config", metavar="CONFIG")
    view.add_argument("--solver", type=_solver_name, help="override controller.solver")
    view.add_argument("--duration", type=float, metavar="S", help="override simulation.duration")
    _add_camera(view)
    _add_backend(view, "override controller.backend (where the tick runs)")
    view.set_defaults(func=_view)

    sweep = sub.add_parser(
        "sweep", help="run N randomized variants of a scenario in parallel (robustness)"
    )
    sweep.add_argument("config", metavar="CONFIG")
    sweep.add_argument("--runs", type=int, required=True, metavar="N", help="number of variants")
    sweep.add_argument(
        "--workers", type=int, metavar="W", help="local processes (default: the CPUs; 1: serial)"
    )
    sweep.add_argument("--out", metavar="DIR", help="output folder (default: runs/<name>_sweep)")
    sweep.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the variants")
    sweep.add_argument("--duration", type=float, metavar="S", help="override simulation.duration")
    sweep.add_argument(
        "--dask", metavar="ADDRESS", help="run on this Dask scheduler instead (tcp://host:8786)"
    )
    sweep.add_argument("--solver", type=_solver_name, help="override controller.solver")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_backend(sweep, "override controller.backend (where the tick runs)")
    real = sweep.add_argument_group(
        "real-arm conditions (each drawn per run; none by default: the sweep is the one before "
        "they existed)"
    )
    real.add_argument(
        "--real-arm", action="store_true",
        help="a real link and drives: --latency-ms 0,3 --packet-loss 0.01 --burst 3 --coulomb 1 "
        "--payload-error 0.2 (the options below override it)",
    )  # fmt: skip
    real.add_argument(
        "--latency-ms", type=_range, metavar="LO,HI",
        help="command latency, whole control periods uniform in [LO, HI] ms",
    )  # fmt: skip
    real.add_argument("--packet-loss", type=_non_negative_float, metavar="MAX",
                      help="packet loss U(0, MAX), a fraction, its seed per run")  # fmt: skip
    real.add_argument("--burst", type=int, metavar="N",
                      help="lost packets in bursts of 1..N (default: 3)")  # fmt: skip
    real.add_argument("--coulomb", type=_non_negative_float, metavar="MAX",
                      help="each joint's Coulomb friction U(0, MAX) [N m]")  # fmt: skip
    real.add_argument(
        "--payload-error", type=_non_negative_float, metavar="FRAC",
        help="the plant's payload mass: robot.payload.mass x (1 + U(-FRAC, FRAC))",
    )  # fmt: skip
    sweep.set_defaults(func=_sweep)

    _add_margins(sub)
    _add_bench(sub)
    return parser


def _add_margins(sub) -> None:
    margins = sub.add_parser(
        "margins",
        help="the largest command latency, packet loss and payload mass error a scenario "
        "stands (bisection on closed-loop runs)",
    )
    default = " (default: %(default)s)"
    margins.add_argument("config", metavar="CONFIG")
    margins.add_argument(
        "--out", metavar="DIR", help="output folder (default: runs/<name>_margins)"
    )
    criteria = margins.add_argument_group("what passes: stable, and")
    criteria.add_argument("--d-max-mm", type=_positive_float, default=1.0, metavar="MM",
                          help="D max (the RCM distance) at most this" + default)  # fmt: skip
    criteria.add_argument("--tip-error-mm", type=_positive_float, default=2.0, metavar="MM",
                          help="the tool tip's error max at most this" + default)  # fmt: skip
    ranges = margins.add_argument_group("the searches")
    ranges.add_argument("--latency-max", type=int, default=20, metavar="N",
                        help="command latency range 0..N control periods" + default)  # fmt: skip
    ranges.add_argument("--loss-max", type=_positive_float, metavar="F",
                        help="packet loss range 0..F (a fraction; default: the most bursts of "
                        "--burst can give, a burst after every delivered packet)")  # fmt: skip
    ranges.add_argument("--loss-tol", type=_positive_float, default=1e-3, metavar="F",
                        help="stop the packet loss's bisection within this" + default)  # fmt: skip
    ranges.add_argument("--payload-max", type=_positive_float, default=5.0, metavar="KG",
                        help="payload mass error range -KG..KG (lighter: down to no payload)"
                        + default)  # fmt: skip
    ranges.add_argument("--payload-tol", type=_positive_float, default=0.01, metavar="KG",
                        help="stop the payload error's bisection within this [kg]"
                        + default)  # fmt: skip
    ranges.add_argument("--burst", type=int, default=3, metavar="N",
                        help="lost packets in bursts of 1..N" + default)  # fmt: skip
    ranges.add_argument("--seed", type=int, default=0, metavar="S",
                        help="the losses' seed" + default)  # fmt: skip
    ranges.add_argument("--points", type=int, default=1, metavar="K",
                        help="values each search evaluates a round (1: bisection)"
                        + default)  # fmt: skip
    margins.add_argument("--duration", type=float, metavar="S", help="override simulation.duration")
    margins.add_argument("--workers", type=int, metavar="W",
                         help="local processes (default: the CPUs; 1: serial)")  # fmt: skip
    margins.add_argument("--scheduler", "--dask", dest="scheduler", metavar="ADDRESS",
                         help="run on this Dask scheduler instead (tcp://host:8786)")  # fmt: skip
    margins.add_argument("--solver", type=_solver_name, help="override controller.solver")
    margins.add_argument("--quiet", action="store_true", help="no progress lines")
    _add_backend(margins, "override controller.backend (where the tick runs)")
    margins.set_defaults(func=_margins)


def _version() -> str:
    """The installed distribution's version (the package's own if it is not installed)."""
    from importlib import metadata

    try:
        return metadata.version("hqp")
    except metadata.PackageNotFoundError:
        from hqp import __version__

        return __version__


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except HqpError as error:
        print(f"hqp {args.command}: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as error:  # (the outputs of a finished run that could not be written)
        print(f"hqp {args.command}: {error}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print(f"hqp {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
