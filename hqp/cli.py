"""The ``hqp`` command line: check, run, compare, bench.

Exit status: 0 success, 1 a run that failed (diverged, solver failure), 2 bad input (a config
that does not validate, a missing file); bad input never prints a traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from .errors import ConfigError, HqpError

EXIT_BAD_INPUT = 2


def _check(args: argparse.Namespace) -> int:
    from .config import load_scenario

    status = 0
    for path in args.configs:
        try:
            scenario = load_scenario(path)
        except ConfigError as error:
            print(error, file=sys.stderr)
            status = EXIT_BAD_INPUT
            continue
        levels = " > ".join(f"{t.name} ({t.type})" for t in scenario.controller.stack)
        print(f"{path}: ok: {scenario.name}, solver {scenario.controller.solver}, stack {levels}")
    return status


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hqp", description="Strict task hierarchies for torque-controlled surgical robot arms."
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    check = sub.add_parser("check", help="validate scenario files")
    check.add_argument("configs", nargs="+", metavar="CONFIG")
    check.set_defaults(func=_check)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except HqpError as error:
        print(f"hqp {args.command}: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
