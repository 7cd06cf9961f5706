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

The parts, one module each: what is asked for (``hqp.viz.options``), the markers
(``hqp.viz.markers``), the overlay (``hqp.viz.overlay``), the encoder (``hqp.viz.encoder``); this
module holds the two sinks and gives every public name of the four.
"""

from __future__ import annotations

import os
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from hqp.core.errors import RenderError
from hqp.core.files import write_atomically
from hqp.sim.mujoco_plant import MujocoPlant
from hqp.viz.encoder import Encoder, first_line, require_video, side_by_side
from hqp.viz.markers import Markers
from hqp.viz.options import (
    CAMERAS,
    DEFAULT_FPS,
    DEFAULT_SIZE,
    CameraView,
    VideoOptions,
    frame_ticks,
    parse_camera,
    parse_resolution,
    parse_times,
)
from hqp.viz.overlay import Overlay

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

#: the live viewer's frame rate [Hz] (it paces the run to the wall clock at each frame)
VIEW_FPS = 60.0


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
            f"{first_line(error)} (headless, set MUJOCO_GL=egl or osmesa)"
        ) from None


def _simulated(plant: Plant) -> MujocoPlant:
    """``plant`` if MuJoCo simulates it (what the renderer draws), else a ``RenderError``."""
    if not isinstance(plant, MujocoPlant):
        raise RenderError(f"pictures need the MuJoCo plant, not a {type(plant).__name__}")
    return plant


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
        plant = _simulated(plant)
        begin = time.perf_counter()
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
        self._overlay = Overlay(options.size[1], self.markers.key())
        if options.path is not None:
            self._writer = self._open_writer(options.path)
        self.startup = time.perf_counter() - begin
        self.seconds += self.startup
        return self._schedule[0] if self._schedule else ticks

    def _open_writer(self, path: Path) -> Encoder:
        require_video()
        path.parent.mkdir(parents=True, exist_ok=True)
        return Encoder(path, self.options.size, self.options.fps)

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
        write_atomically(path, lambda tmp: Image.fromarray(frame).save(tmp, optimize=True))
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
        return f"the viewer needs GLFW: {first_line(error)}"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # (GLFW reports its errors as warnings too)
        try:
            ok = glfw.init()
        except Exception as error:
            return f"GLFW cannot start: {first_line(error)}"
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
            raise RenderError(f"the viewer did not start: {first_line(error)}") from None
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
