"""The argument types and the options shared by several ``hqp`` commands (the video's, the
camera, the backend, the solver): argparse types raise ``ArgumentTypeError``, whose message
argparse shows."""

from __future__ import annotations

import argparse


def latency_range(text: str) -> tuple[float, float]:
    """``LO,HI`` as two finite numbers >= 0, LO <= HI (an argparse type)."""
    parts = text.split(",")
    try:
        lo, hi = (float(x) for x in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected LO,HI (two numbers)") from None
    if not (0.0 <= lo <= hi < float("inf")):
        raise argparse.ArgumentTypeError(f"{text!r}: expected 0 <= LO <= HI, finite")
    return lo, hi


def non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (0.0 <= value < float("inf")):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number >= 0")
    return value


def add_video(parser, default: str) -> None:
    """--video [FILE], --fps, --resolution, --camera, --stills."""
    from hqp.viz.render import DEFAULT_FPS, DEFAULT_SIZE

    video = parser.add_argument_group("video (pip install 'hqp[video]'; headless: MUJOCO_GL=egl)")
    video.add_argument(
        "--video", nargs="?", const="", metavar="FILE", help=f"write an MP4 (default: {default})"
    )
    video.add_argument(
        "--fps", type=positive_float, default=DEFAULT_FPS, metavar="N",
        help="frames per simulated second (default: %(default)g)",
    )  # fmt: skip
    video.add_argument(
        "--resolution", type=_resolution, default=DEFAULT_SIZE, metavar="WxH",
        help=f"frame size in pixels (default: {DEFAULT_SIZE[0]}x{DEFAULT_SIZE[1]})",
    )  # fmt: skip
    add_camera(video)
    video.add_argument(
        "--stills", type=_times, metavar="T,...",
        help="also write PNG stills at these times [s] (still_<T>s.png in the output folder)",
    )  # fmt: skip


def add_camera(parser) -> None:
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


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number > 0")
    return value


def add_backend(parser, what: str) -> None:
    """``--backend`` (where the tick runs: ``what``) and ``--qp-engine`` (what solves the
    cascade's level QPs), both overriding the scenario file."""
    parser.add_argument("--backend", choices=("compiled", "python"), help=what)
    parser.add_argument("--qp-engine", choices=("proxsuite", "active_set"),
                        help="override controller.qp.engine: what solves the cascade's level "
                        "QPs (default: the file's, else proxsuite)")  # fmt: skip


def solver_name(name: str) -> str:
    from hqp.solvers.registry import SOLVERS

    if name not in SOLVERS:
        raise argparse.ArgumentTypeError(
            f"unknown solver {name!r}; available: {', '.join(SOLVERS)}"
        )
    return name
