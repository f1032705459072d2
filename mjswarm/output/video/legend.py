"""The keys drawn on every video tile: a scale bar (bottom right) and, when robots are coloured by
their lattice error, the colour key (top right). Each is a small opaque patch drawn with Pillow
once (the scale bar of a moving camera once per bar length) and pasted on a frame.

The scale bar is the longest of 1, 2 and 5 times a power of ten metres that fits in
``SCALE_FRACTION`` of the tile's width; its pixel length is ``length * px_per_m`` rounded (at the
look-at point in the perspective view).
"""

from __future__ import annotations

import math

import numpy as np

from mjswarm.output.video.style import ERROR_LIMIT, LONE, error_rgb

SCALE_FRACTION = 0.2  # the scale bar is at most this fraction of the tile's width
BOX = (24, 24, 28)  # background of the keys
INK = (255, 255, 255)


def nice_length(most: float) -> float:
    """The longest of ``{1, 2, 5} x 10^k`` metres not above ``most`` [m] (``most > 0``)."""
    k = math.floor(math.log10(most))
    for m in (5.0, 2.0, 1.0):
        if m * 10.0**k <= most * (1 + 1e-9):
            return m * 10.0**k
    return 10.0 ** (k - 1) * 5.0  # unreachable: 1 x 10^k <= most by the choice of k


def _fmt(length: float) -> str:
    return f"{length:g} m" if length >= 1 else f"{100 * length:g} cm"


def _font(size: int):
    from mjswarm.output.video.scene import _load_font

    return _load_font(size)


def scale_patch(length_m: float, length_px: int, size: int) -> np.ndarray:
    """A ``(h, w, 3)`` patch: a bar ``length_px`` pixels long with end ticks, labelled
    ``length_m`` metres, in text of ``size`` pixels."""
    from PIL import Image, ImageDraw

    font, pad = _font(size), max(3, size // 3)
    label = _fmt(length_m)
    probe = ImageDraw.Draw(Image.new("L", (1, 1)))
    _, _, tw, th = probe.textbbox((0, 0), label, font=font)
    thick = max(2, size // 6)
    w = max(length_px, tw) + 2 * pad
    h = th + 3 * pad + 2 * thick
    img = Image.new("RGB", (w, h), BOX)
    d = ImageDraw.Draw(img)
    d.text(((w - tw) // 2, pad), label, font=font, fill=INK)
    x0, y = (w - length_px) // 2, h - pad - thick
    d.rectangle([x0, y, x0 + length_px - 1, y + thick - 1], fill=INK)
    for x in (x0, x0 + length_px - thick):
        d.rectangle([x, y - 2 * thick, x + thick - 1, y + thick - 1], fill=INK)
    return np.asarray(img)


def error_key_patch(size: int) -> np.ndarray:
    """A ``(h, w, 3)`` patch: the lattice-error colours from ``-ERROR_LIMIT`` to
    ``+ERROR_LIMIT`` with their meaning, in text of ``size`` pixels."""
    from PIL import Image, ImageDraw

    font, small, pad = _font(size), _font(max(8, round(size * 0.8))), max(3, size // 3)
    title = "robot colour: lattice error (d_ij - d) / d"
    probe = ImageDraw.Draw(Image.new("L", (1, 1)))
    _, _, tw, th = probe.textbbox((0, 0), title, font=font)
    bar_w, bar_h = tw, max(6, size // 2)
    labels = (f"-{ERROR_LIMIT:.0%} too close", "0", f"too far +{ERROR_LIMIT:.0%}")
    _, _, _, sh = probe.textbbox((0, 0), labels[0], font=small)
    w, h = tw + 2 * pad, th + bar_h + 2 * sh + 5 * pad
    img = Image.new("RGB", (w, h), BOX)
    d = ImageDraw.Draw(img)
    d.text((pad, pad), title, font=font, fill=INK)
    y = th + 2 * pad
    ramp = error_rgb(np.linspace(-ERROR_LIMIT, ERROR_LIMIT, bar_w))
    bar = np.broadcast_to(ramp[None], (bar_h, bar_w, 3))
    img.paste(Image.fromarray(np.ascontiguousarray(bar)), (pad, y))
    ty = y + bar_h + pad
    for text, anchor_x, anchor in zip(labels, (pad, pad + bar_w // 2, pad + bar_w),
                                      ("la", "ma", "ra"), strict=True):  # fmt: skip
        d.text((anchor_x, ty), text, font=small, fill=INK, anchor=anchor)
    d.text((pad, ty + sh + pad), "grey: no neighbour", font=small, fill=LONE)
    return np.asarray(img)


def paste(frame: np.ndarray, patch: np.ndarray, corner: str, margin: int = 0
          ) -> tuple[int, int, int, int]:  # fmt: skip
    """Copy ``patch`` into ``frame`` at the top-right (``"tr"``) or bottom-right (``"br"``)
    corner, ``margin`` pixels in; returns the box ``(x, y, w, h)`` [px] (clipped to the frame)."""
    h = min(patch.shape[0], frame.shape[0] - margin)
    w = min(patch.shape[1], frame.shape[1] - margin)
    x = frame.shape[1] - margin - w
    y = margin if corner == "tr" else frame.shape[0] - margin - h
    frame[y : y + h, x : x + w] = patch[:h, :w]
    return x, y, w, h


class ScaleBar:
    """Scale-bar patches for tiles ``width x height`` pixels, cached by bar length."""

    def __init__(self, width: int, height: int):
        self.width, self.size = width, max(10, round(height / 40))
        self._cache: dict[tuple[float, int], np.ndarray] = {}

    def patch(self, px_per_m: float) -> np.ndarray:
        length = nice_length(SCALE_FRACTION * self.width / px_per_m)
        key = (length, max(1, round(length * px_per_m)))
        if key not in self._cache:
            self._cache[key] = scale_patch(key[0], key[1], self.size)
        return self._cache[key]

    def draw(self, frame: np.ndarray, px_per_m: float) -> tuple[int, int, int, int]:
        """Paste the bar for ``px_per_m`` at the frame's bottom right; returns its box."""
        return paste(frame, self.patch(px_per_m), "br")
