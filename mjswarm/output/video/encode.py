"""Encoding frames into an mp4 file, atomically.

Frames are streamed to ``imageio``'s ffmpeg writer (libx264, yuv420p, 16-pixel macro blocks)
into ``NAME.partial.mp4`` beside the target (:func:`mjswarm.output.files.atomic_path`); the
encoded file is decoded and its frames counted, and only then renamed onto ``path``. Counting
matters: an odd frame height with ``macro_block_size=1`` leaves a 0-byte file and raises
nothing. Any failure removes the temporary file and raises ``RuntimeError``; an existing file at
``path`` is left as it was.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from mjswarm.output.files import atomic_path
from mjswarm.output.video.camera import MACRO_BLOCK
from mjswarm.output.video.gl import GLUnavailable

ProgressFn = Callable[[float, str], None]


def check_path(path: Any) -> str:
    """``path`` as a string.

    Raises:
        ValueError: ``path`` is empty or an existing folder.
    """
    path = os.fspath(path)
    if not path or os.path.isdir(path):
        raise ValueError(f"video path must name a file, got {path!r}")
    return path


def open_writer(path: str, fps: float):
    """The ffmpeg writer (imageio + imageio-ffmpeg): H.264, yuv420p, 16-pixel macro blocks.

    x264's ``veryfast`` preset: a third of the default's CPU time per frame here (the encoder
    shares the CPU with llvmpipe), and for these flat scenes even smaller files."""
    import imageio.v2 as iio

    return iio.get_writer(
        path,
        format="FFMPEG",
        mode="I",
        fps=fps,
        codec="libx264",
        pixelformat="yuv420p",
        macro_block_size=MACRO_BLOCK,
        ffmpeg_log_level="error",
        output_params=["-preset", "veryfast"],
    )


def count_frames(path: str) -> int:
    """Frames in the video file at ``path``, decoded by ffmpeg."""
    import imageio_ffmpeg

    return int(imageio_ffmpeg.count_frames_and_secs(path)[0])


def encode_video(
    path: str,
    n_frames: int,
    make_frame: Callable[[int], np.ndarray],
    *,
    fps: float,
    progress: ProgressFn | None,
) -> None:
    """Encode frames ``make_frame(0 .. n_frames-1)`` into ``path``, atomically.

    Raises:
        RuntimeError: Writing, encoding or the frame count failed (``path`` is untouched).
        GLUnavailable: As raised by ``make_frame``.
    """
    start = time.perf_counter()
    try:
        with atomic_path(path) as tmp:
            frames = range(n_frames)
            _write(str(tmp), frames, make_frame, fps=fps, progress=progress, start=start)
            _check_frames(str(tmp), n_frames, progress)
        if progress is not None:
            rate = n_frames / max(time.perf_counter() - start, 1e-9)
            progress(1.0, f"{n_frames} frames, {rate:.1f} frames/s")
    except GLUnavailable:
        raise
    except Exception as e:
        message = " ".join(str(e).split()) or type(e).__name__
        raise RuntimeError(f"could not write video {path!r}: {message}") from e


def write_frames(
    path: str,
    frames: range,
    make_frame: Callable[[int], np.ndarray],
    *,
    fps: float,
    progress: ProgressFn | None,
) -> None:
    """Stream frames ``make_frame(k)`` for ``k`` in ``frames`` into ``path`` (no checks; a
    worker's segment)."""
    _write(path, frames, make_frame, fps=fps, progress=progress, start=time.perf_counter())


def concat_segments(
    path: str,
    segments: list[str],
    n_frames: int,
    *,
    fps: float,
    progress: ProgressFn | None,
    start: float | None = None,
) -> None:
    """Join the H.264 ``segments`` in order into ``path`` without re-encoding (ffmpeg's concat
    demuxer), atomically, and check that it holds ``n_frames`` frames.

    Raises:
        RuntimeError: ffmpeg failed or the frame count differs (``path`` is untouched).
    """
    import subprocess

    import imageio_ffmpeg

    try:
        with atomic_path(path) as tmp:
            listing = os.path.join(os.path.dirname(segments[0]), "segments.txt")
            with open(listing, "w") as f:
                f.writelines(f"file '{s}'\n" for s in segments)
            cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-y", "-f", "concat",
                   "-safe", "0", "-r", f"{fps:g}", "-i", listing, "-c", "copy", "-movflags",
                   "+faststart", str(tmp)]  # fmt: skip
            out = subprocess.run(cmd, capture_output=True, text=True)
            if out.returncode != 0:
                raise RuntimeError(f"ffmpeg could not join the segments: {out.stderr.strip()}")
            _check_frames(str(tmp), n_frames, progress)
        if progress is not None:
            rate = n_frames / max(time.perf_counter() - (start or time.perf_counter()), 1e-9)
            progress(1.0, f"{n_frames} frames, {rate:.1f} frames/s")
    except Exception as e:
        message = " ".join(str(e).split()) or type(e).__name__
        raise RuntimeError(f"could not write video {path!r}: {message}") from e


def _check_frames(path: str, n_frames: int, progress: ProgressFn | None) -> None:
    """Decode the file at ``path`` and refuse it unless it holds ``n_frames`` frames (a writer
    can leave a short or empty file without raising)."""
    if progress is not None:
        progress(0.99, "checking the encoded file")
    count = count_frames(path)
    if count != n_frames:
        raise RuntimeError(f"the encoded file holds {count} frames, {n_frames} were written")


def _write(
    tmp: str,
    frames: range,
    make_frame: Callable[[int], np.ndarray],
    *,
    fps: float,
    progress: ProgressFn | None,
    start: float,
) -> None:
    """Stream the frames through the writer into ``tmp``; the writer is closed either way."""
    writer = open_writer(tmp, fps)
    n_frames = len(frames)
    step = max(1, n_frames // 100)
    try:
        for i, k in enumerate(frames):
            writer.append_data(make_frame(k))
            done = i + 1
            if progress is not None and (done % step == 0 or done == n_frames):
                rate = done / max(time.perf_counter() - start, 1e-9)
                progress(0.98 * done / n_frames, f"frame {done}/{n_frames}, {rate:.1f} frames/s")
    except BaseException:
        try:
            writer.close()
        except Exception:  # the original error is the one to report
            pass
        raise
    writer.close()
