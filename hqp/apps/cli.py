"""The ``hqp`` command line: check, run, compare, view, bench, sweep, margins, drive, schema.

Exit status: 0 success, 1 a run that failed (diverged, solver failure, outputs that could not
be written: one line names the file, its folder and why), 2 bad input (a config that does not
validate, a missing file, a --duration or --out that cannot be used; all found before anything
runs), 130 interrupted (Ctrl-C or SIGTERM: the commands stop as on Ctrl-C and write what they
have); bad input never prints a traceback.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

from hqp.apps.cli_commands import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    bench_command,
    check_command,
    compare_command,
    margins_command,
    run_command,
    sweep_command,
    view_command,
)
from hqp.apps.cli_drive import add_drive
from hqp.apps.cli_options import (
    add_backend,
    add_camera,
    add_video,
    latency_range,
    non_negative_float,
    positive_float,
    solver_name,
)
from hqp.apps.cli_schema import add_schema
from hqp.core.errors import HqpError, WriteError

__all__ = ["EXIT_BAD_INPUT", "EXIT_FAILED", "EXIT_INTERRUPTED", "build_parser", "main"]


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
        help="folder" + default + "; bench/results updates the record bench/README.md quotes",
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
    add_backend(bench, "compiled (default): also time the compiled projector tick; python: not")
    bench.set_defaults(func=bench_command)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hqp", description="Strict task hierarchies for torque-controlled surgical robot arms."
    )
    parser.add_argument("--version", action="version", version=f"hqp {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    check = sub.add_parser("check", help="validate scenario files")
    check.add_argument("configs", nargs="+", metavar="CONFIG")
    check.set_defaults(func=check_command)
    _add_run(sub)
    _add_compare(sub)
    _add_view(sub)
    _add_sweep(sub)
    _add_margins(sub)
    _add_bench(sub)
    add_drive(sub)
    add_schema(sub)
    return parser


def _add_run(sub) -> None:
    run = sub.add_parser(
        "run", help="simulate a scenario in MuJoCo and write its log, summary and figures"
    )
    run.add_argument("config", metavar="CONFIG")
    run.add_argument("--out", metavar="DIR", help="output folder (default: runs/<scenario name>)")
    run.add_argument("--solver", type=solver_name, help="override controller.solver")
    run.add_argument("--duration", type=float, metavar="S", help="override simulation.duration [s]")
    run.add_argument("--no-figures", action="store_true", help="write summary and log only")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument(
        "--json", action="store_true", help="print what summary.json holds, not the table"
    )
    add_backend(run, "override controller.backend (where the tick runs)")
    add_video(run, "video.mp4 in the output folder")
    run.set_defaults(func=run_command)


def _add_compare(sub) -> None:
    comp = sub.add_parser("compare", help="run the projector and the cascade QP on one scenario")
    comp.add_argument("config", metavar="CONFIG")
    comp.add_argument("--out", metavar="DIR", help="output folder (default: runs/<name>_compare)")
    comp.add_argument("--duration", type=float, metavar="S", help="override simulation.duration")
    comp.add_argument("--quiet", action="store_true", help="no progress bar")
    comp.add_argument(
        "--json", action="store_true", help="print what compare.json holds, not the table"
    )
    add_backend(comp, "override controller.backend (where the tick runs)")
    add_video(comp, "compare.mp4 in the output folder: both solvers side by side")
    comp.set_defaults(func=compare_command)


def _add_view(sub) -> None:
    view = sub.add_parser(
        "view", help="run a scenario live in MuJoCo's interactive viewer (needs a display)"
    )
    view.add_argument("config", metavar="CONFIG")
    view.add_argument("--solver", type=solver_name, help="override controller.solver")
    view.add_argument("--duration", type=float, metavar="S", help="override simulation.duration")
    add_camera(view)
    add_backend(view, "override controller.backend (where the tick runs)")
    view.set_defaults(func=view_command)


def _add_sweep(sub) -> None:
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
    sweep.add_argument("--solver", type=solver_name, help="override controller.solver")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    add_backend(sweep, "override controller.backend (where the tick runs)")
    sweep.add_argument(
        "--elbow", action="store_true",
        help="start each run from a posture along the self-motion at the tool's (moved) pose, "
        "its elbow angle uniform over the range the joint limits leave",
    )  # fmt: skip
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
        "--latency-ms", type=latency_range, metavar="LO,HI",
        help="command latency, whole control periods uniform in [LO, HI] ms",
    )  # fmt: skip
    real.add_argument("--packet-loss", type=non_negative_float, metavar="MAX",
                      help="packet loss U(0, MAX), a fraction, its seed per run")  # fmt: skip
    real.add_argument("--burst", type=int, metavar="N",
                      help="lost packets in bursts of 1..N (default: 3)")  # fmt: skip
    real.add_argument("--coulomb", type=non_negative_float, metavar="MAX",
                      help="each joint's Coulomb friction U(0, MAX) [N m]")  # fmt: skip
    real.add_argument(
        "--payload-error", type=non_negative_float, metavar="FRAC",
        help="the plant's payload mass: robot.payload.mass x (1 + U(-FRAC, FRAC))",
    )  # fmt: skip
    sweep.set_defaults(func=sweep_command)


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
    criteria.add_argument("--d-max-mm", type=positive_float, default=1.0, metavar="MM",
                          help="D max (the RCM distance) at most this" + default)  # fmt: skip
    criteria.add_argument("--tip-error-mm", type=positive_float, default=2.0, metavar="MM",
                          help="the tool tip's error max at most this" + default)  # fmt: skip
    ranges = margins.add_argument_group("the searches")
    ranges.add_argument("--latency-max", type=int, default=20, metavar="N",
                        help="command latency range 0..N control periods" + default)  # fmt: skip
    ranges.add_argument("--loss-max", type=positive_float, metavar="F",
                        help="packet loss range 0..F (a fraction; default: the most bursts of "
                        "--burst can give, a burst after every delivered packet)")  # fmt: skip
    ranges.add_argument("--loss-tol", type=positive_float, default=1e-3, metavar="F",
                        help="stop the packet loss's bisection within this" + default)  # fmt: skip
    ranges.add_argument("--payload-max", type=positive_float, default=5.0, metavar="KG",
                        help="payload mass error range -KG..KG (lighter: down to no payload)"
                        + default)  # fmt: skip
    ranges.add_argument("--payload-tol", type=positive_float, default=0.01, metavar="KG",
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
    margins.add_argument("--solver", type=solver_name, help="override controller.solver")
    margins.add_argument("--quiet", action="store_true", help="no progress lines")
    add_backend(margins, "override controller.backend (where the tick runs)")
    margins.set_defaults(func=margins_command)


def _version() -> str:
    """The installed distribution's version (the package's own if it is not installed)."""
    from importlib import metadata

    try:
        return metadata.version("hqp")
    except metadata.PackageNotFoundError:
        from hqp import __version__

        return __version__


@contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM (a job scheduler's, ``docker stop``'s, a Dask worker's
    shutdown) raises KeyboardInterrupt in the main thread, as Ctrl-C does: a run stops and
    writes what it has, and the command exits 130. The previous handler is restored after it
    (off the main thread, where no handler can be set, nothing changes)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:  # (None: a handler not set from Python, which cannot be restored as such)
        signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        with _sigterm_as_interrupt():
            return args.func(args)
    except WriteError as error:  # (a run's output: the run happened, the file is not there)
        print(f"hqp {args.command}: {error}", file=sys.stderr)
        return EXIT_FAILED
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
