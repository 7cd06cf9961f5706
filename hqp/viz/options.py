"""What a picture of a run is asked for: the camera (``CameraView``, the presets ``CAMERAS``),
a video's and its stills' options (``VideoOptions``), the parsers of the command line's
``--resolution``, ``--camera`` and ``--stills`` (each raises ValueError with what to give), and
the ticks a video's frames show (``frame_ticks``)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

DEFAULT_FPS = 30.0
DEFAULT_SIZE = (640, 480)  # [px] width, height
#: [px] the largest width or height accepted (MuJoCo's offscreen buffer is sized to it)
MAX_SIZE = 4096


# -- options --------------------------------------------------------------------------------
@dataclass(frozen=True)
class CameraView:
    """A free camera looking at the trocar (or, without one, the tool tip at t = 0) from
    ``azimuth`` and ``elevation`` [deg] at ``distance`` [m], its target moved ``toward_base``
    of the way to the robot's base, ``lift`` [m] up (so that the arm is in view) and
    ``inward`` [m] along the tool's initial axis (into the body: where the tip works); or the
    model's camera ``name``. ``floor``: draw a floor under the robot's base."""

    azimuth: float = 0.0
    elevation: float = 0.0
    distance: float = 1.0
    toward_base: float = 0.0
    lift: float = 0.0
    inward: float = 0.0
    floor: bool = True
    name: str | None = None


#: the camera presets of ``--camera``: the arm and the trocar, and the trocar close up
CAMERAS = {
    "overview": CameraView(
        azimuth=20.0, elevation=-15.0, distance=1.7, toward_base=0.45, lift=0.12
    ),
    "closeup": CameraView(azimuth=0.0, elevation=-15.0, distance=0.3, inward=0.03, floor=False),
}


@dataclass(frozen=True)
class VideoOptions:
    """What a ``Recorder`` writes: a video at ``path`` (None: none) at ``fps`` frames a second
    of simulated time, and PNG stills at the run's times ``stills`` [s] into ``stills_dir``,
    each ``size`` = (width, height) pixels, seen by ``camera``."""

    path: Path | None = None
    fps: float = DEFAULT_FPS
    size: tuple[int, int] = DEFAULT_SIZE
    camera: CameraView = field(default_factory=lambda: CAMERAS["overview"])
    stills: tuple[float, ...] = ()
    stills_dir: Path | None = None
    label: str | None = None  # shown first in the overlay (default: scenario [solver])


def parse_resolution(text: str) -> tuple[int, int]:
    """``WIDTHxHEIGHT`` [px] (even numbers, as H.264's 4:2:0 frames need), e.g. ``1280x720``."""
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"resolution {text!r}: give WIDTHxHEIGHT, e.g. 640x480") from None
    for value in (width, height):
        if not 16 <= value <= MAX_SIZE or value % 2:
            raise ValueError(
                f"resolution {text!r}: width and height must be even numbers of pixels in "
                f"[16, {MAX_SIZE}]"
            )
    return width, height


def parse_camera(text: str) -> CameraView:
    """A preset of ``CAMERAS``, ``AZIMUTH,ELEVATION,DISTANCE`` ([deg], [deg], [m], looking at
    the trocar), or the name of a camera in the robot's model (``name:NAME``)."""
    if text in CAMERAS:
        return CAMERAS[text]
    if text.startswith("name:") and len(text) > 5:
        return CameraView(name=text[5:])
    parts = text.split(",")
    try:
        azimuth, elevation, distance = (float(part) for part in parts)
    except ValueError:
        raise ValueError(
            f"camera {text!r}: give {' or '.join(CAMERAS)}, AZIMUTH,ELEVATION,DISTANCE "
            "(deg, deg, m) or name:CAMERA"
        ) from None
    if not (all(map(math.isfinite, (azimuth, elevation, distance))) and distance > 0):
        raise ValueError(f"camera {text!r}: finite angles and a distance > 0 m")
    return CameraView(azimuth=azimuth, elevation=elevation, distance=distance)


def parse_times(text: str) -> tuple[float, ...]:
    """Comma-separated times [s] ≥ 0, e.g. ``0,2,3.5``."""
    try:
        times = tuple(float(part) for part in text.split(","))
    except ValueError:
        raise ValueError(f"times {text!r}: seconds separated by commas, e.g. 0,2,3.5") from None
    if not all(math.isfinite(t) and t >= 0 for t in times):
        raise ValueError(f"times {text!r}: each a finite number of seconds >= 0")
    return times


def frame_ticks(ticks: int, period: float, fps: float) -> list[int]:
    """The control ticks (of a run of ``ticks`` ticks of ``period`` s) nearest the frames of a
    video at ``fps``: frame i shows tick round(i / (fps · period)), those before the run's end."""
    step = 1.0 / (fps * period)
    frames, i = [], 0
    while (k := round(i * step)) < ticks:
        frames.append(k)
        i += 1
    return frames
