"""Batched pixel drawing with NumPy on ``(H, W, 3)`` uint8 frames: discs stamped at many points
in one fancy-indexed assignment (robot markers, path dots), never one call per robot.

A disc of radius ``r`` [px] is the set of pixel offsets ``(dy, dx)`` with ``dx^2 + dy^2 <= r^2``
(:func:`disc_offsets`); :func:`stamp` writes colours at every point + offset that falls inside
the frame, in the order of the points (a later point wins where discs overlap). Points are
pixel coordinates ``(column, row)`` as :func:`~mjswarm.output.video.camera.project_top` gives
them; the pixel that contains a point is ``floor`` of it.
"""

from __future__ import annotations

import numpy as np

BACKGROUND = (24, 24, 28)  # RGB of the bands around tiles, the plot strip, marker outlines


def disc_offsets(radius: float) -> np.ndarray:
    """Pixel offsets ``(K, 2)`` (row, column) of a filled disc of ``radius`` [px]."""
    r = max(float(radius), 0.5)
    n = int(np.ceil(r))
    dy, dx = np.mgrid[-n : n + 1, -n : n + 1]
    inside = dx * dx + dy * dy <= r * r + 1e-9
    return np.stack([dy[inside], dx[inside]], -1)


def square_offsets(width: int) -> np.ndarray:
    """Pixel offsets ``(width^2, 2)`` (row, column) of a ``width`` pixels square brush (lines
    ``width`` pixels thick when stamped along them)."""
    r = np.arange(width) - width // 2
    dy, dx = np.meshgrid(r, r, indexing="ij")
    return np.stack([dy.ravel(), dx.ravel()], -1)


def pixel_index(
    points: np.ndarray, offsets: np.ndarray, shape, *, offset_index: bool = False
) -> tuple[np.ndarray, ...]:
    """Rows, columns and the point number (and with ``offset_index`` the offset number) of every
    ``points (M, 2)`` + ``offsets (K, 2)`` pixel inside a frame of ``shape (H, W, ...)``,
    ordered point by point."""
    base = np.floor(np.asarray(points, float)).astype(np.int64)  # (M, 2) column, row
    rows = base[:, None, 1] + offsets[None, :, 0]
    cols = base[:, None, 0] + offsets[None, :, 1]
    which = np.broadcast_to(np.arange(len(base))[:, None], rows.shape)
    ok = (rows >= 0) & (rows < shape[0]) & (cols >= 0) & (cols < shape[1])
    if offset_index:
        k = np.broadcast_to(np.arange(len(offsets))[None, :], rows.shape)
        return rows[ok], cols[ok], which[ok], k[ok]
    return rows[ok], cols[ok], which[ok]


def stamp_markers(
    img: np.ndarray, points: np.ndarray, fill: np.ndarray, radius: float, rim: float, rim_rgb
) -> None:
    """Discs of ``radius`` [px] in the colours ``fill (M, 3)`` ringed by ``rim`` pixels of
    ``rim_rgb`` (one ``(3,)`` or one per marker ``(M, 3)``), at ``points (M, 2)``: one
    assignment for all, marker by marker."""
    if len(points) == 0:
        return
    offsets = disc_offsets(radius + rim)
    inside = (offsets**2).sum(axis=1) <= radius * radius + 1e-9  # (K,)
    fill, rim_rgb = np.asarray(fill, np.uint8), np.asarray(rim_rgb, np.uint8)
    flat = _flat_pixels(img)
    base = np.floor(np.asarray(points, float)).astype(np.int64)  # (M, 2) column, row
    reach = int(np.abs(offsets).max())
    if flat is not None and _all_within(base, reach, img.shape):
        # every disc whole in the frame (the usual case): one linear index, no clipping
        pixels, row = flat
        at = (base[:, 1] * row + base[:, 0])[:, None] + (offsets[:, 0] * row + offsets[:, 1])
        ring = rim_rgb[:, None, :] if rim_rgb.ndim == 2 else rim_rgb
        colours = np.where(inside[None, :, None], fill[:, None, :], ring)  # (M, K, 3)
        pixels[at.ravel()] = colours.reshape(-1, 3)
        return
    rows, cols, which, k = pixel_index(points, offsets, img.shape, offset_index=True)
    ring = rim_rgb[which] if rim_rgb.ndim == 2 else rim_rgb
    img[rows, cols] = np.where(inside[k][:, None], fill[which], ring)


def _flat_pixels(img: np.ndarray) -> tuple[np.ndarray, int] | None:
    """``(pixels (P, 3), row)``: ``img (H, W, 3)``, a frame or a tile of a larger one, as one
    pixel axis (pixel ``(r, c)`` at ``r * row + c``), or None if its strides do not allow it."""
    row_stride, pixel_stride, channel_stride = img.strides
    if pixel_stride != 3 or channel_stride != 1 or row_stride % 3 or img.dtype != np.uint8:
        return None
    row = row_stride // 3
    count = (img.shape[0] - 1) * row + img.shape[1]
    return np.lib.stride_tricks.as_strided(img, (count, 3), (3, 1)), row


def _all_within(base: np.ndarray, reach: int, shape) -> bool:
    """Whether every pixel ``base (M, 2)`` (column, row) +- ``reach`` lies in ``shape``."""
    return bool(
        base[:, 0].min() >= reach
        and base[:, 1].min() >= reach
        and base[:, 0].max() < shape[1] - reach
        and base[:, 1].max() < shape[0] - reach
    )


def stamp(img: np.ndarray, points: np.ndarray, colors: np.ndarray, offsets: np.ndarray) -> None:
    """Write ``colors (M, 3)`` (or one ``(3,)``) as discs ``offsets`` at ``points (M, 2)``."""
    if len(points) == 0:
        return
    rows, cols, which = pixel_index(points, offsets, img.shape)
    colors = np.asarray(colors, np.uint8)
    img[rows, cols] = colors[which] if colors.ndim == 2 else colors


def segment_points(
    a: np.ndarray, b: np.ndarray, spacing: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Points ``(P, 2)`` [px] along each segment ``a[i] -> b[i]`` (``a, b (M, 2)``), both ends
    included and at most ``spacing`` pixels apart (at most 512 steps a segment), segment by
    segment, and the segment ``(P,)`` each point belongs to."""
    length = np.linalg.norm(b - a, axis=-1)
    steps = np.clip(np.ceil(length / spacing), 1, 512).astype(np.int64)  # (M,)
    owner = np.repeat(np.arange(len(a)), steps + 1)
    first = np.concatenate([[0], np.cumsum(steps + 1)[:-1]])
    w = ((np.arange(len(owner)) - first[owner]) / steps[owner])[:, None]
    return a[owner] + (b - a)[owner] * w, owner


def stamp_spokes(img: np.ndarray, centres: np.ndarray, tips: np.ndarray, colors: np.ndarray,
                 offsets: np.ndarray) -> None:  # fmt: skip
    """Lines from ``centres (M, 2)`` to ``tips (M, 2)`` [px] in ``colors (M, 3)``, stamped with
    the brush ``offsets`` every half pixel (the heading marks), spoke by spoke."""
    if len(centres) == 0:
        return
    flat, owner = segment_points(np.asarray(centres, float), np.asarray(tips, float), 0.5)
    stamp(img, flat, np.asarray(colors, np.uint8)[owner], offsets)
