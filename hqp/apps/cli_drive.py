"""``hqp drive``: a scenario's controller on a Franka through libfranka (``hqp.arms.drive``)."""

from __future__ import annotations

import argparse
import math

from hqp.apps.cli_commands import _checked, _out, run_status
from hqp.apps.cli_options import positive_float

__all__ = ["add_drive", "drive_command"]


def add_drive(sub) -> None:
    drive = sub.add_parser(
        "drive",
        help="run a scenario's controller on a Franka arm through libfranka (pip install "
        '-e ".[franka]") and write its log and summary',
        description="Run the scenario's stack on the Franka at --host (torque control at 1 kHz, "
        "the compiled tick, the robot's own time as the references' clock). Before any motion "
        "it checks the host, the robot, the controller's model against libfranka's and the "
        "start posture, and refuses (exit 2) what does not fit.",
    )
    default = " (default: %(default)s)"
    drive.add_argument("config", metavar="CONFIG")
    drive.add_argument("--host", required=True, help="the robot's (or simulator's) address")
    drive.add_argument("--out", metavar="DIR", help="output folder (default: runs/<name>_drive)")
    drive.add_argument("--duration", type=float, metavar="S", help="override simulation.duration")
    drive.add_argument("--move-to-start", action="store_true",
                       help="move the arm to the scenario's start posture first (else refuse "
                       "an arm farther than --start-tolerance-deg from it)")  # fmt: skip
    drive.add_argument("--start-tolerance-deg", type=positive_float, default=2.0, metavar="DEG",
                       help="the largest joint error to the start posture" + default)  # fmt: skip
    drive.add_argument("--speed-deg-s", type=positive_float, default=10.0, metavar="DEG_S",
                       help="the fastest joint's peak speed to the start" + default)  # fmt: skip
    drive.add_argument("--model-tolerance", type=positive_float, default=0.05, metavar="F",
                       help="the largest relative difference of the controller's model (mass "
                       "matrix, Coriolis, gravity) from libfranka's" + default)  # fmt: skip
    drive.add_argument("--no-figures", action="store_true", help="write summary and log only")
    drive.add_argument("--quiet", action="store_true", help="no progress bar")
    drive.set_defaults(func=drive_command)


def drive_command(args: argparse.Namespace) -> int:
    from dataclasses import replace
    from pathlib import Path

    from hqp.apps.outdir import write_outputs
    from hqp.apps.tables import run_table
    from hqp.arms.drive import DriveOptions, arm_scenario, drive
    from hqp.arms.preflight import franka_module
    from hqp.config.scenario import load_scenario

    franka_module()  # (refused in one line where pylibfranka is not installed)
    scenario = _checked(arm_scenario(load_scenario(args.config)), args)
    out = _out(args, Path("runs") / f"{scenario.name}_drive", "summary.json")
    options = DriveOptions(move_to_start=args.move_to_start,
                           start_tolerance=math.radians(args.start_tolerance_deg),
                           model_tolerance=args.model_tolerance)  # fmt: skip
    options = replace(options, approach=replace(options.approach,
                                                speed=math.radians(args.speed_deg_s)))  # fmt: skip
    result = drive(scenario, args.host, options, progress=not args.quiet)
    written = write_outputs(result, out, figures=not args.no_figures)
    print(run_table(result.summary))
    print(f"wrote {out}/" + ", ".join(written))
    return run_status("drive", result)
