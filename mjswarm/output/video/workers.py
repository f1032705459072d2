"""Videos drawn and encoded by worker processes, one contiguous range of frames each.

Frames depend only on their index, so the frames ``0 .. F-1`` are cut into ``W`` contiguous
ranges; worker ``w`` draws its range with its own copy of the frame maker and encodes it into
an H.264 segment, and the segments are joined in order without re-encoding
(:func:`~.encode.concat_segments`). Drawing and encoding both run in the workers, so both scale
with the cores (pickling raw frames back to one encoder cost more than drawing them, and left
that encoder as the bottleneck). Workers are ``spawn`` processes: no state is inherited, and
each opens its own EGL context if it renders with MuJoCo; llvmpipe is told to use one thread
per worker (``LP_NUM_THREADS=1``) so that they do not oversubscribe the cores. A daemonic
process (the OpenGL fallback's child) cannot start workers and draws every frame itself.

The worker's frames are those of one process: a maker sent to a worker starts from its bare
background and draws the paths up to its first frame (:class:`~.panels.FixedPanel`).
"""

from __future__ import annotations

import os
import queue as queue_mod
import tempfile
import time

from mjswarm.environ import environ
from mjswarm.output.video import encode
from mjswarm.output.video.encode import ProgressFn
from mjswarm.output.video.gl import GLUnavailable

MIN_FRAMES = 16  # fewest frames worth a worker of their own


def cpu_count() -> int:
    """CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def resolve_workers(workers: int | None, n_frames: int) -> int:
    """Worker processes to use: ``workers`` (``None``: one per CPU), at most one per
    ``MIN_FRAMES`` frames, and 1 in a daemonic process."""
    import multiprocessing as mp

    n = cpu_count() if workers is None else workers
    n = min(n, max(1, n_frames // MIN_FRAMES))
    return 1 if mp.current_process().daemon else max(1, n)


def frame_ranges(n_frames: int, workers: int) -> list[range]:
    """``workers`` contiguous ranges covering ``0 .. n_frames-1``, sizes differing by <= 1."""
    edges = [round(n_frames * w / workers) for w in range(workers + 1)]
    return [range(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def _worker_main(maker, frames: range, path: str, fps: float, index: int, queue) -> None:
    """Draw and encode ``frames`` into the segment ``path``; report progress and the outcome."""

    def progress(fraction: float, note: str = "") -> None:
        queue.put(("progress", index, fraction))

    try:
        encode.write_frames(path, frames, maker.frame, fps=fps, progress=progress)
    except GLUnavailable as e:
        queue.put(("gl", index, str(e)))
    except BaseException as e:
        queue.put(("error", index, f"{type(e).__name__}: {' '.join(str(e).split())}"))
    else:
        queue.put(("done", index, 1.0))
    finally:
        maker.close()


def encode_in_workers(
    maker, path: str, *, n_frames: int, fps: float, workers: int, progress: ProgressFn | None
) -> None:
    """Encode frames ``0 .. n_frames-1`` of ``maker`` into ``path`` with ``workers`` processes.

    Raises:
        GLUnavailable: A worker could not open an OpenGL context.
        RuntimeError: A worker failed or died, or joining the segments failed.
    """
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    ranges = frame_ranges(n_frames, workers)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="mjswarm-video-") as tmp:
        segments = [os.path.join(tmp, f"part{w}.mp4") for w in range(workers)]
        q = ctx.Queue()
        procs = []
        try:
            with environ(LP_NUM_THREADS="1"):
                for w, frames in enumerate(ranges):
                    args = (maker, frames, segments[w], fps, w, q)
                    p = ctx.Process(target=_worker_main, args=args, daemon=True)
                    p.start()
                    procs.append(p)
            _wait(procs, q, ranges, progress, start)
        finally:
            for p in procs:
                if p.is_alive():
                    p.terminate()
                p.join(timeout=10)
            q.close()
            q.cancel_join_thread()
        encode.concat_segments(path, segments, n_frames, fps=fps, progress=progress, start=start)


def _wait(procs, q, ranges, progress: ProgressFn | None, start: float) -> None:
    """Forward the workers' progress until every one is done."""
    done = [0.0] * len(procs)
    finished = set()
    n = sum(len(r) for r in ranges)
    while len(finished) < len(procs):
        try:
            kind, w, payload = q.get(timeout=0.5)
        except queue_mod.Empty:
            for w, p in enumerate(procs):
                if w not in finished and not p.is_alive():
                    raise RuntimeError(f"video worker {w} died (exit code {p.exitcode})") from None
            continue
        if kind == "gl":
            raise GLUnavailable(payload)
        if kind == "error":
            raise RuntimeError(f"video worker {w} failed: {payload}")
        if kind == "done":
            finished.add(w)
            payload = 1.0
        done[w] = float(payload)
        if progress is not None:
            frames = sum(d * len(r) for d, r in zip(done, ranges, strict=True))
            rate = frames / max(time.perf_counter() - start, 1e-9)
            note = f"frame {frames:.0f}/{n}, {rate:.1f} frames/s ({len(procs)} workers)"
            progress(0.97 * frames / n, note)
