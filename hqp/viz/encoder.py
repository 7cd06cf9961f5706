"""Videos written by the ffmpeg binary of ``imageio-ffmpeg`` (``pip install hqp[video]``):
the check that it is there (``require_video``), an encoder fed from a thread of its own
(``Encoder``), and ``side_by_side``, the videos of ``hqp compare`` next to each other."""

from __future__ import annotations

import queue
import threading
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from hqp.core.errors import RenderError
from hqp.viz.options import DEFAULT_FPS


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
        raise RenderError(f"video: no ffmpeg binary: {first_line(error)}") from None


def first_line(error: BaseException) -> str:
    text = str(error).strip() or type(error).__name__
    return text.splitlines()[0]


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
        raise RenderError(f"video: ffmpeg did not start: {first_line(error)}") from None
    return writer


class Encoder:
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
            raise RenderError(f"video: ffmpeg {what}: {first_line(self._error)}") from None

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
