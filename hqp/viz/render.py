"""Pictures of a run: an MP4 video and PNG stills (``Recorder``), and the live viewer
(``LiveView``), both ``hqp.sim.run.FrameSink``s that watch the closed loop at the ticks they choose.

What they show beyond MuJoCo's own geoms (the arm, the tool's shaft, a collision's obstacle
once its event places it; ``Markers``): the trocar (a disc across the shaft's initial axis), the
tool-tip reference's path over the run and where the reference is now, the tool tip, and every
virtual fixture (a plane as a square, a sphere, an RCM tolerance as a sphere about the trocar;
red while a row is within its activation margin). A video's frames are rendered during the
run at its frame rate (not at every physics step), by MuJoCo's offscreen renderer (headless:
``MUJOCO_GL=egl``), with a text overlay drawn with Pillow (t, the RCM distance D, the tool
tip's error, the solver, an ongoing collision, a fixture's h) and encoded by the ffmpeg binary
of ``imageio-ffmpeg`` (``pip install hqp[video]``). ``side_by_side`` puts the videos of
``hqp compare`` next to each other.

Whatever keeps a video from being made (the extra missing, a renderer that cannot start, a
resolution beyond the offscreen buffer's limits, ffmpeg failing) is a ``RenderError``, an
``HqpError``: one line on the command line, exit status 2.
"""

from __future__ import annotations

import math
import os
import queue
import threading
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from hqp.core.errors import RenderError
from hqp.sim.mujoco_plant import OBSTACLE_RGBA, MujocoPlant
from hqp.sim.runlog import QUANTITY_COLUMNS, segment_distance
from hqp.tasks.fixtures import PlaneFixture, RcmTolerance, SphereFixture

if TYPE_CHECKING:
    from hqp.config.scenario import Scenario
    from hqp.runtime.controller import Controller, ControlOutput
    from hqp.sim.plant import Plant

__all__ = [
    "CAMERAS",
    "DEFAULT_FPS",
    "DEFAULT_SIZE",
    "CameraView",
    "LiveView",
    "Markers",
    "Recorder",
    "RenderError",
    "VideoOptions",
    "display_problem",
    "frame_ticks",
    "parse_camera",
    "parse_resolution",
    "parse_times",
    "require_video",
    "side_by_side",
]

DEFAULT_FPS = 30.0
DEFAULT_SIZE = (640, 480)  # [px] width, height
#: [px] the largest width or height accepted (MuJoCo's offscreen buffer is sized to it)
MAX_SIZE = 4096
#: the live viewer's frame rate [Hz] (it paces the run to the wall clock at each frame)
VIEW_FPS = 60.0
#: how many points of the reference's path are drawn (a segment between each two)
PATH_SAMPLES = 120

_GEOM = mujoco.mjtGeom
TROCAR_RGBA = (0.15, 0.55, 1.0, 0.55)
PATH_RGBA = (1.0, 0.8, 0.1, 0.9)
REFERENCE_RGBA = (1.0, 0.8, 0.1, 0.45)
TIP_RGBA = (0.95, 0.15, 0.15, 1.0)
FIXTURE_RGBA = (1.0, 0.55, 0.1, 0.3)
FIXTURE_ACTIVE_RGBA = (0.95, 0.1, 0.1, 0.5)
FLOOR_RGBA = (0.72, 0.74, 0.78, 1.0)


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


def require_video() -> None:
    """RenderError unless the video extra (imageio-ffmpeg and its ffmpeg binary) is there."""
    try:
        import imageio_ffmpeg
    except ImportError:
        raise RenderError(
            "video: imageio-ffmpeg is not installed; install the video extra: "
            "pip install 'hqp[video]'"
        ) from None
    try:
        imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError as error:
        raise RenderError(f"video: no ffmpeg binary: {_first_line(error)}") from None


def frame_ticks(ticks: int, period: float, fps: float) -> list[int]:
    """The control ticks (of a run of ``ticks`` ticks of ``period`` s) nearest the frames of a
    video at ``fps``: frame i shows tick round(i / (fps · period)), those before the run's end."""
    step = 1.0 / (fps * period)
    frames, i = [], 0
    while (k := round(i * step)) < ticks:
        frames.append(k)
        i += 1
    return frames


def _first_line(error: BaseException) -> str:
    text = str(error).strip() or type(error).__name__
    return text.splitlines()[0]


# -- the scene's markers --------------------------------------------------------------------
def _add_geom(scene, kind: int, size, pos, mat, rgba, emission: float = 0.5) -> Any:
    """Append a geom to ``scene`` (an ``MjvScene``), lit by itself by ``emission`` (the model
    has the headlight only: a marker reads the same from every side); None once the scene is
    full."""
    if scene.ngeom >= scene.maxgeom:
        return None
    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(
        geom,
        int(kind),
        np.asarray(size, dtype=float),
        np.asarray(pos, dtype=float),
        np.asarray(mat, dtype=float).ravel(),
        np.asarray(rgba, dtype=np.float32),
    )
    geom.emission = emission
    scene.ngeom += 1
    return geom


def _add_line(scene, a: np.ndarray, b: np.ndarray, width: float, rgba) -> None:
    """A line from a to b [m], ``width`` pixels wide (a line costs far less than a capsule)."""
    geom = _add_geom(scene, _GEOM.mjGEOM_LINE, (1, 0, 0), a, np.eye(3), rgba)
    if geom is not None:
        mujoco.mjv_connector(geom, int(_GEOM.mjGEOM_LINE), width, a, b)


def _frame_along(axis: np.ndarray) -> np.ndarray:
    """A rotation matrix (row-major, 9) whose z axis is ``axis``."""
    quat, mat = np.zeros(4), np.zeros(9)
    mujoco.mju_quatZ2Vec(quat, np.asarray(axis, dtype=float))
    mujoco.mju_quat2Mat(mat, quat)
    return mat


@dataclass
class _Fixture:
    index: int  # in the controller's stack (and the tick's terms)
    kind: str  # "plane", "sphere", "rcm"
    centre: np.ndarray
    size: tuple[float, float, float]
    mat: np.ndarray
    margin: float  # [m] h below this: the fixture is drawn active


def _simulated(plant: Plant) -> MujocoPlant:
    """``plant`` if MuJoCo simulates it (what the renderer draws), else a ``RenderError``."""
    if not isinstance(plant, MujocoPlant):
        raise RenderError(f"pictures need the MuJoCo plant, not a {type(plant).__name__}")
    return plant


class Markers:
    """The geoms a picture adds to MuJoCo's scene of the plant, and the overlay's text.

    Built once per run from the plant at t = 0 and the controller's stack; ``add`` appends
    the geoms of tick ``out`` to an ``MjvScene``, ``text`` gives the overlay's lines."""

    def __init__(
        self, plant: MujocoPlant, controller: Controller, scenario: Scenario, duration: float
    ) -> None:
        self.plant, self.scenario = plant, scenario
        self.solver = controller.solver.name
        data = plant.data
        self._flange = plant.model.site("flange").id
        self._tip = plant.tool_tip_site
        tip0 = data.site_xpos[self._tip].copy()
        axis = tip0 - data.site_xpos[self._flange]
        self.axis = axis / max(float(np.linalg.norm(axis)), 1e-12)
        trocar = scenario.scene.trocar
        self.trocar = None if trocar is None else np.array(trocar, dtype=float)
        #: where a camera looks: the trocar (else the tool tip at t = 0), and the robot's base
        self.target = tip0 if self.trocar is None else self.trocar
        self.base = np.array(scenario.robot.base.position, dtype=float)
        self.tool_radius = float(scenario.robot.tool.radius)  # [m] (the tip's marker is larger)
        quantity = QUANTITY_COLUMNS["tooltip_ref"]
        tasks = list(controller.tasks)
        self.tip_task = next((i for i, t in enumerate(tasks) if t.quantity == quantity), None)
        self.path = self._reference_path(tasks, duration)
        self.fixtures = [f for i, task in enumerate(tasks) if (f := self._fixture(i, task))]
        self.fixture_names = [tasks[f.index].name for f in self.fixtures]
        self.events = list(scenario.events)

    def _reference_path(self, tasks: list, duration: float) -> np.ndarray | None:
        """The tool tip's reference over the run (points, (m, 3)), or None without one."""
        if self.tip_task is None:
            return None
        reference = getattr(tasks[self.tip_task], "reference", None)
        if not callable(reference):
            return None
        times = np.linspace(0.0, max(duration, 0.0), PATH_SAMPLES)
        points = np.array([reference(float(t)).value for t in times], dtype=float)
        keep = [0] + [
            i for i in range(1, len(points)) if np.linalg.norm(points[i] - points[i - 1]) > 1e-5
        ]
        return points[keep] if len(keep) > 1 else None

    def _fixture(self, index: int, task) -> _Fixture | None:
        margin = float(getattr(task, "margin", 0.0))
        if isinstance(task, PlaneFixture):
            size = (0.03, 0.03, 0.0004)
            return _Fixture(index, "plane", task.point, size, _frame_along(task.normal), margin)
        if isinstance(task, SphereFixture):
            r = float(task.radius)
            return _Fixture(index, "sphere", task.centre, (r, r, r), np.eye(3).ravel(), margin)
        if isinstance(task, RcmTolerance) and self.trocar is not None:
            r = float(task.tolerance)
            return _Fixture(index, "rcm", self.trocar, (r, r, r), np.eye(3).ravel(), margin)
        return None

    # -- per frame ------------------------------------------------------------------------
    def rcm_distance(self) -> float | None:
        """D [m]: the shaft's distance from the trocar now (None without a trocar)."""
        if self.trocar is None:
            return None
        sites = self.plant.data.site_xpos
        return segment_distance(self.trocar, sites[self._flange], sites[self._tip])

    def reference(self, out: ControlOutput | None) -> np.ndarray | None:
        """The tool tip's reference [m] at this tick, or None."""
        if out is None or self.tip_task is None:
            return None
        return np.asarray(out.terms[self.tip_task].reference, dtype=float)

    def add(self, scene, out: ControlOutput | None) -> None:
        """Append the markers of the tick ``out`` (None: the static ones) to ``scene``."""
        if self.trocar is not None:
            mat = _frame_along(self.axis)
            _add_geom(scene, _GEOM.mjGEOM_CYLINDER, (0.022, 0.0015, 0), self.trocar, mat,
                      TROCAR_RGBA)  # fmt: skip
        if self.path is not None:
            for a, b in zip(self.path[:-1], self.path[1:], strict=True):
                _add_line(scene, a, b, 3.0, PATH_RGBA)
        tip = self.plant.data.site_xpos[self._tip]
        _add_geom(scene, _GEOM.mjGEOM_SPHERE, (1.4 * self.tool_radius, 0, 0), tip, np.eye(3),
                  TIP_RGBA)  # fmt: skip
        reference = self.reference(out)
        if reference is not None:  # (a halo about the tip where it tracks)
            _add_geom(scene, _GEOM.mjGEOM_SPHERE, (2.0 * self.tool_radius, 0, 0), reference,
                      np.eye(3), REFERENCE_RGBA)  # fmt: skip
        for fixture in self.fixtures:
            active = out is not None and float(out.terms[fixture.index].value[0]) < fixture.margin
            kind = _GEOM.mjGEOM_BOX if fixture.kind == "plane" else _GEOM.mjGEOM_SPHERE
            rgba = FIXTURE_ACTIVE_RGBA if active else FIXTURE_RGBA
            _add_geom(scene, kind, fixture.size, fixture.centre, fixture.mat, rgba)

    def add_floor(self, scene) -> None:
        """A floor under the robot's base (the model has none), for depth: a thin box (a
        plane geom costs more to draw)."""
        centre = 0.5 * (self.base + self.target)
        centre[2] = self.base[2] - 0.005
        _add_geom(scene, _GEOM.mjGEOM_BOX, (0.9, 0.9, 0.005), centre, np.eye(3), FLOOR_RGBA, 0.3)

    def text(self, t: float, out: ControlOutput | None, label: str | None = None) -> list[str]:
        """The overlay's lines at time t [s]."""
        lines = [f"{label or f'{self.scenario.name} [{self.solver}]'}    t = {t:6.3f} s"]
        numbers = []
        D = self.rcm_distance()
        if D is not None:
            numbers.append(f"D = {1e3 * D:.3f} mm")
        reference = self.reference(out)
        if reference is not None:
            error = float(np.linalg.norm(reference - self.plant.data.site_xpos[self._tip]))
            numbers.append(f"tip error = {1e3 * error:.2f} mm")
        if numbers:
            lines.append("    ".join(numbers))
        for event in self.events:
            if event.t_start <= t <= event.t_end:
                lines.append(f"collision on {event.link}")
        if out is not None:
            for fixture, name in zip(self.fixtures, self.fixture_names, strict=True):
                h = float(out.terms[fixture.index].value[0])
                state = "active" if h < fixture.margin else "inactive"
                lines.append(f"fixture {name}: h = {1e3 * h:.2f} mm ({state})")
        return lines

    def key(self) -> list[tuple[str, tuple[float, ...]]]:
        """What the markers' colours mean, those in this scene only: (name, RGBA)."""
        entries: list[tuple[str, tuple[float, ...]]] = []
        if self.trocar is not None:
            entries.append(("trocar", TROCAR_RGBA))
        if self.path is not None:
            entries.append(("tip reference", PATH_RGBA))
        entries.append(("tool tip", TIP_RGBA))
        if self.events:
            entries.append(("obstacle", OBSTACLE_RGBA))
        if self.fixtures:
            entries += [("fixture", FIXTURE_RGBA), ("fixture, active", FIXTURE_ACTIVE_RGBA)]
        return entries

    def aim(self, camera, view: CameraView) -> None:
        """Point ``camera`` (an ``MjvCamera``) as ``view`` says."""
        if view.name is not None:
            model = self.plant.model
            if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, view.name) < 0:
                names = [model.camera(i).name for i in range(model.ncam)]
                raise RenderError(
                    f"camera {view.name!r}: no such camera in the model (it has: "
                    f"{', '.join(names) or 'none'}); use {' or '.join(CAMERAS)} or AZ,EL,DIST"
                )
            camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
            camera.fixedcamid = model.camera(view.name).id
            return
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.lookat[:] = self.target + view.toward_base * (self.base - self.target)
        camera.lookat[:] += view.inward * self.axis
        camera.lookat[2] += view.lift
        camera.azimuth, camera.elevation = view.azimuth, view.elevation
        camera.distance = view.distance


# -- the overlay ----------------------------------------------------------------------------
class _Overlay:
    """Text drawn onto a frame (MuJoCo's Python renderer has no text overlay): white on a
    darkened box in the top left corner, the font's size a 30th of the frame's height; and a
    key to the markers' colours in the bottom left corner, drawn once and blended into each
    frame. Only the boxes go through Pillow (a whole frame's round trip costs more than the
    drawing)."""

    def __init__(self, height: int, key: Sequence[tuple[str, tuple[float, ...]]] = ()) -> None:
        from PIL import ImageFont

        self.size = max(11, height // 30)
        self.font = ImageFont.load_default(size=self.size)
        self.small = ImageFont.load_default(size=max(9, round(0.8 * self.size)))
        self.key = list(key)
        self._key: tuple[np.ndarray, np.ndarray] | None = None  # (RGB, alpha), once drawn

    def __call__(self, frame: np.ndarray, lines: Sequence[str]) -> np.ndarray:
        from PIL import Image, ImageDraw

        text, pad = "\n".join(lines), self.size // 2
        probe = ImageDraw.Draw(Image.new("RGB", (1, 1)))
        _, _, right, bottom = probe.multiline_textbbox(
            (pad, pad), text, font=self.font, spacing=pad // 2
        )
        height, width = frame.shape[:2]
        box = (slice(pad, min(height, bottom + 2 * pad)), slice(pad, min(width, right + 2 * pad)))
        frame = frame.copy() if not frame.flags.writeable else frame
        region = (frame[box] * 0.35).astype(np.uint8)  # (darkened: the text reads on anything)
        image = Image.fromarray(region)
        ImageDraw.Draw(image).multiline_text(
            (pad, pad), text, font=self.font, fill=(255, 255, 255), spacing=pad // 2
        )
        frame[box] = np.asarray(image)
        if self.key:
            self._blend_key(frame)
        return frame

    def _blend_key(self, frame: np.ndarray) -> None:
        height, width = frame.shape[:2]
        if self._key is None:
            self._key = self._draw_key(width - self.size)
        rgb, alpha = self._key
        h, w = min(rgb.shape[0], height), min(rgb.shape[1], width)
        y, x = height - h - self.size // 2, self.size // 2
        if y < 0:
            return
        region = frame[y : y + h, x : x + w].astype(np.float32)
        a = alpha[:h, :w, None]
        frame[y : y + h, x : x + w] = (0.35 * region * (1 - a) + rgb[:h, :w] * a).astype(np.uint8)

    def _draw_key(self, width: int) -> tuple[np.ndarray, np.ndarray]:
        """The key's patch: each entry a square in its colour and its name, wrapped to
        ``width`` pixels; (RGB float, alpha 0-1 of the ink; the rest darkens the frame)."""
        from PIL import Image, ImageDraw

        pad, square = self.size // 3, round(0.7 * self.size)
        probe = ImageDraw.Draw(Image.new("RGB", (1, 1)))
        rows: list[list[tuple[str, tuple[float, ...], int]]] = [[]]
        used = pad
        for label, rgba in self.key:
            w = square + pad + round(probe.textlength(label, font=self.small)) + 2 * pad
            if rows[-1] and used + w > width:
                rows.append([])
                used = pad
            rows[-1].append((label, rgba, w))
            used += w
        line = self.size + pad
        size = (max(sum(w for *_, w in row) for row in rows) + pad, len(rows) * line + pad)
        image = Image.new("RGBA", size, (0, 0, 0, 0))
        draw = ImageDraw.Draw(image)
        for r, row in enumerate(rows):
            x, y = pad, pad + r * line
            for label, rgba, w in row:
                colour = tuple(round(255 * c) for c in rgba[:3])
                draw.rectangle((x, y + 2, x + square, y + 2 + square), fill=(*colour, 255))
                draw.text((x + square + pad, y), label, font=self.small,
                          fill=(255, 255, 255, 255))  # fmt: skip
                x += w
        array = np.asarray(image).astype(np.float32)
        return array[..., :3], array[..., 3] / 255.0


# -- the offscreen recorder -----------------------------------------------------------------
#: the frames an encoder holds before ``send`` waits for ffmpeg
ENCODER_QUEUE = 8


def _ffmpeg_writer(path: Path, size: tuple[int, int], fps: float):
    """imageio-ffmpeg's frame writer to an H.264 MP4 (started: ffmpeg is running)."""
    import imageio_ffmpeg

    writer = imageio_ffmpeg.write_frames(
        str(path), size, fps=fps, codec="libx264", macro_block_size=2,
        ffmpeg_log_level="error", output_params=["-preset", "veryfast", "-crf", "23"],
    )  # fmt: skip
    try:
        writer.send(None)  # (starts ffmpeg)
    except (OSError, RuntimeError) as error:
        raise RenderError(f"video: ffmpeg did not start: {_first_line(error)}") from None
    return writer


class _Encoder:
    """Frames to ffmpeg from a thread of their own, so that the run does not wait while
    ffmpeg takes a frame (a write to its pipe blocks while it encodes: 2.5 ms of the 10-12 ms
    a 640x480 frame costs here in all); ``send`` waits only with ``ENCODER_QUEUE`` frames
    pending. An error of ffmpeg's is a RenderError at the next ``send`` or at ``close``."""

    def __init__(self, path: Path, size: tuple[int, int], fps: float) -> None:
        self._writer = _ffmpeg_writer(path, size, fps)
        self._queue: queue.Queue[np.ndarray | None] = queue.Queue(ENCODER_QUEUE)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._drain, name="hqp-video", daemon=True)
        self._thread.start()

    def _drain(self) -> None:
        while (frame := self._queue.get()) is not None:
            if self._error is None:
                try:
                    self._writer.send(frame)
                except Exception as error:  # (reported by send or close)
                    self._error = error

    def _raise(self, what: str) -> None:
        if self._error is not None:
            raise RenderError(f"video: ffmpeg {what}: {_first_line(self._error)}") from None

    def send(self, frame: np.ndarray) -> None:
        """Queue a frame (height, width, 3) uint8; the encoder owns it from now on."""
        self._raise("stopped")
        self._queue.put(np.ascontiguousarray(frame))

    def close(self) -> None:
        """Encode what is queued and finish the file."""
        self._queue.put(None)
        self._thread.join()
        if self._error is None:
            try:
                self._writer.close()
            except (OSError, RuntimeError) as error:
                self._error = error
        self._raise("failed")


def _renderer(model, size: tuple[int, int]):
    """MuJoCo's offscreen renderer for frames of ``size`` (width, height), without
    multisampling (MuJoCo's default of 4 samples costs 5x the frame in a software OpenGL such
    as Mesa's llvmpipe: 27 against 5.6 ms at 640x480); RenderError if it cannot start (no
    OpenGL: headless, set MUJOCO_GL=egl or osmesa)."""
    width, height = size
    model.vis.quality.offsamples = 0
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # (GLFW's own warnings: the error says it all)
            return mujoco.Renderer(model, height=height, width=width)
    except Exception as error:
        backend = os.environ.get("MUJOCO_GL")
        backend = f"MUJOCO_GL={backend}" if backend else "MUJOCO_GL unset (GLFW)"
        raise RenderError(
            f"the offscreen renderer cannot start with {backend}: "
            f"{_first_line(error)} (headless, set MUJOCO_GL=egl or osmesa)"
        ) from None


class Recorder:
    """A ``FrameSink`` that writes a run's video and stills (``VideoOptions``).

    After the run: ``frames`` (the video's), ``stills`` (the PNGs written), ``seconds`` (the
    wall time spent rendering and encoding, the renderer's start included), ``startup`` (the
    renderer's and the encoder's start, of those seconds) and ``rendered`` (how many frames
    were rendered: the video's and the stills', a still at a video frame's tick shared)."""

    def __init__(self, options: VideoOptions) -> None:
        self.options = options
        self.frames = 0
        self.stills: list[Path] = []
        self.seconds = 0.0
        self.startup = 0.0
        self.rendered = 0
        self._renderer: Any = None
        self._writer: Any = None
        self._schedule: list[int] = []
        self._video_ticks: set[int] = set()
        self._still_ticks: dict[int, list[float]] = {}
        self._next = 0
        self._ticks = 0

    def start(self, plant: Plant, controller: Controller, scenario: Scenario, ticks: int) -> int:
        begin = time.perf_counter()
        plant = _simulated(plant)
        options, period = self.options, scenario.simulation.control_period
        if options.path is not None and options.fps * period > 1.0 + 1e-9:
            raise RenderError(
                f"video: {options.fps:g} fps is more than one frame a control tick (at most "
                f"{1.0 / period:g} fps with a control period of {period:g} s)"
            )
        self._ticks = ticks
        if options.path is not None:
            self._video_ticks = set(frame_ticks(ticks, period, options.fps))
        late = [t for t in options.stills if t > ticks * period + 1e-9]
        if late:
            raise RenderError(
                f"stills at {', '.join(f'{t:g}' for t in late)} s: after the run's end "
                f"({ticks * period:g} s)"
            )
        for t in options.stills:
            k = min(round(t / period), ticks - 1)
            self._still_ticks.setdefault(k, []).append(t)
        self._schedule = sorted(self._video_ticks | set(self._still_ticks))
        self.markers = Markers(plant, controller, scenario, ticks * period)
        self._renderer = _renderer(plant.model, options.size)
        self._camera = mujoco.MjvCamera()
        self.markers.aim(self._camera, options.camera)
        self._overlay = _Overlay(options.size[1], self.markers.key())
        if options.path is not None:
            self._writer = self._open_writer(options.path)
        self.startup = time.perf_counter() - begin
        self.seconds += self.startup
        return self._schedule[0] if self._schedule else ticks

    def _open_writer(self, path: Path) -> _Encoder:
        require_video()
        path.parent.mkdir(parents=True, exist_ok=True)
        return _Encoder(path, self.options.size, self.options.fps)

    def render(self, t: float, out: ControlOutput | None) -> np.ndarray:
        """The frame of the plant now (time t [s], the tick's output ``out``), overlay drawn."""
        renderer = self._renderer
        renderer.update_scene(self.markers.plant.data, self._camera)
        if self.options.camera.floor:
            self.markers.add_floor(renderer.scene)
        self.markers.add(renderer.scene, out)
        frame = renderer.render()
        return self._overlay(frame, self.markers.text(t, out, self.options.label))

    def __call__(self, k: int, t: float, out: ControlOutput) -> int:
        begin = time.perf_counter()
        frame = self.render(t, out)
        self.rendered += 1
        if k in self._video_ticks and self._writer is not None:
            self._writer.send(frame)
            self.frames += 1
        for still in self._still_ticks.get(k, []):
            self._write_still(frame, still)
        self._next += 1
        self.seconds += time.perf_counter() - begin
        return self._schedule[self._next] if self._next < len(self._schedule) else self._ticks

    def numbers(self) -> dict:
        """The summary's record of the rendering: frames, stills and wall time [s]."""
        return {
            "video_frames": self.frames,
            "video_stills": len(self.stills),
            "render_time_s": self.seconds,
            "render_startup_s": self.startup,
        }

    def report(self, summary: dict) -> str:
        """One line: what was rendered, in how long, against the run's wall time (``summary``:
        the run's)."""
        options = self.options
        width, height = options.size
        parts = []
        if options.path is not None:
            parts.append(f"{options.path}: {self.frames} frames at {options.fps:g} fps")
        if self.stills:
            parts.append("stills " + ", ".join(str(p) for p in self.stills))
        frames = self.seconds - self.startup
        per = f", {1e3 * frames / self.rendered:.1f} ms a frame" if self.rendered else ""
        return (
            f"video: {'; '.join(parts) or 'nothing rendered'} ({width}x{height}); rendering "
            f"{self.seconds:.2f} s (start {self.startup:.2f} s{per}) of the run's "
            f"{summary['wall_time_s']:.2f} s wall time for {summary['simulated_s']:.2f} s simulated"
        )

    def _write_still(self, frame: np.ndarray, t: float) -> None:
        from PIL import Image

        folder = self.options.stills_dir or Path(".")
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"still_{t:g}s.png"
        Image.fromarray(frame).save(path, optimize=True)
        self.stills.append(path)

    def close(self) -> None:
        begin = time.perf_counter()
        writer, self._writer = self._writer, None
        renderer, self._renderer = self._renderer, None
        try:
            if writer is not None:
                writer.close()
        finally:
            if renderer is not None:
                renderer.close()
            self.seconds += time.perf_counter() - begin


def side_by_side(paths: Sequence[Path], out: Path, fps: float = DEFAULT_FPS) -> int:
    """The videos ``paths`` next to each other, left to right, into ``out`` (a shorter one
    holds its last frame); the number of frames written."""
    require_video()
    import imageio_ffmpeg

    readers = [imageio_ffmpeg.read_frames(str(p)) for p in paths]
    sizes = [tuple(next(r)["size"]) for r in readers]  # (each reader first gives its metadata)
    height = max(h for _, h in sizes)
    width = sum(w for w, _ in sizes)
    last: list[np.ndarray | None] = [None] * len(paths)
    writer = _ffmpeg_writer(out, (width, height), fps)
    frames = 0
    try:
        while True:
            ended = 0
            for i, (reader, (w, h)) in enumerate(zip(readers, sizes, strict=True)):
                raw = next(reader, None)
                if raw is None:
                    ended += 1
                    if last[i] is None:
                        last[i] = np.zeros((h, w, 3), dtype=np.uint8)
                    continue
                panel = np.zeros((height, w, 3), dtype=np.uint8)
                panel[:h] = np.frombuffer(raw, dtype=np.uint8).reshape(h, w, 3)
                last[i] = panel
            if ended == len(readers):
                break
            writer.send(np.ascontiguousarray(np.hstack([p for p in last if p is not None])))
            frames += 1
    finally:
        writer.close()
        for reader in readers:
            reader.close()
    return frames


# -- the live viewer ------------------------------------------------------------------------
def display_problem() -> str | None:
    """Why MuJoCo's interactive viewer cannot open a window here, or None: no DISPLAY or
    WAYLAND_DISPLAY, or GLFW cannot connect to the one they name."""
    names = [v for v in ("DISPLAY", "WAYLAND_DISPLAY") if os.environ.get(v)]
    if not names:
        return "no display (DISPLAY and WAYLAND_DISPLAY are unset)"
    try:
        import glfw
    except ImportError as error:
        return f"the viewer needs GLFW: {_first_line(error)}"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # (GLFW reports its errors as warnings too)
        try:
            ok = glfw.init()
        except Exception as error:
            return f"GLFW cannot start: {_first_line(error)}"
    if not ok:
        shown = ", ".join(f"{v}={os.environ[v]}" for v in names)
        return f"GLFW cannot open the display ({shown})"
    return None


class LiveView:
    """A ``FrameSink`` that shows the run in MuJoCo's interactive viewer
    (``mujoco.viewer.launch_passive``) at ``VIEW_FPS``, paced to the wall clock (real time),
    with the markers and the overlay's text. Closing the window interrupts the run; after a
    run that ends, the window stays until it is closed (``wait``)."""

    def __init__(self, camera: CameraView = CAMERAS["overview"]) -> None:
        self.camera = camera
        self.handle: Any = None
        self._step = 1
        self._ticks = 0
        self._period = 0.0
        self._begin = 0.0

    def start(self, plant: Plant, controller: Controller, scenario: Scenario, ticks: int) -> int:
        plant = _simulated(plant)
        problem = display_problem()
        if problem is not None:
            raise RenderError(f"no viewer: {problem}; `hqp run --video` renders without one")
        import mujoco.viewer

        duration = ticks * scenario.simulation.control_period
        self.markers = Markers(plant, controller, scenario, duration)
        try:
            self.handle = mujoco.viewer.launch_passive(
                plant.model, plant.data, show_left_ui=False, show_right_ui=False
            )
        except Exception as error:
            raise RenderError(f"the viewer did not start: {_first_line(error)}") from None
        with self.handle.lock():
            self.markers.aim(self.handle.cam, self.camera)
        self._period = scenario.simulation.control_period
        self._step = max(1, round(1.0 / (VIEW_FPS * self._period)))
        self._ticks = ticks
        self._begin = time.perf_counter()
        return 0

    def __call__(self, k: int, t: float, out: ControlOutput) -> int:
        handle = self.handle
        if not handle.is_running():
            raise KeyboardInterrupt  # the window was closed: the run stops, as on Ctrl-C
        with handle.lock():
            scene = handle.user_scn
            scene.ngeom = 0
            self.markers.add(scene, out)
        handle.set_texts((None, None, "\n".join(self.markers.text(t, out)), None))
        handle.sync()
        ahead = self._begin + t - time.perf_counter()
        if ahead > 0:
            time.sleep(ahead)
        return k + self._step

    def wait(self) -> None:
        """Keep the window until it is closed."""
        while self.handle is not None and self.handle.is_running():
            self.handle.sync()
            time.sleep(1.0 / VIEW_FPS)

    def close(self) -> None:
        """Nothing: the window stays for ``wait``; ``shut`` closes it."""

    def shut(self) -> None:
        handle, self.handle = self.handle, None
        if handle is not None:
            handle.close()
