"""The text overlay of a video's frames and the key to the markers' colours, drawn with
Pillow."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


# -- the overlay ----------------------------------------------------------------------------
class Overlay:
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
