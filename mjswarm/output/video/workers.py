"""Videos drawn and encoded by worker processes, one contiguous range of frames each.

Frames depend only on their index, so the frames ``0 .. F-1`` are cut into ``W`` contiguous
ranges; worker ``w`` draws its range with its own copy of the frame maker and encodes it into
an H.264 segment, and the segments are joined in order without re-encoding
(:func:`~.encode.concat_segments`).

A worker is one process on one core: it draws a frame, then encodes it in the same thread
(:class:`~.encode.H264Writer`), and llvmpipe is told to use one thread (``LP_NUM_THREADS=1``)
if it renders with MuJoCo. So ``W`` workers use ``W`` cores, frames/s scale with them, and the
default (one per CPU) fills the machine without oversubscribing it. Pickling raw frames back to
one encoder cost more than drawing them and left that encoder as the bottleneck.

Workers are fresh interpreters that call :func:`worker_main` (not ``multiprocessing``): they
do not import the caller's ``__main__`` (a script needs no ``if __name__ == "__main__"``
guard, and its imports do not delay every worker), and they start together: the frame maker
is pickled once into a file that each reads, rather than piped to each in turn. A worker
reports on its standard output, one line at a time: ``progress F``, then ``done``,
``gl MESSAGE`` (no OpenGL context) or ``error MESSAGE``; its standard error goes to a file
whose last line is quoted if it dies.

The worker's frames are those of one process: a maker sent to a worker starts from its bare
background and draws the paths up to its first frame (:class:`~.panels.FixedPanel`).
"""

from __future__ import annotations

import os
import pickle
import queue as queue_mod
import subprocess
import sys
import tempfile
import threading
import time

from mjswarm.output.video import encode
from mjswarm.output.video.encode import ProgressFn
from mjswarm.output.video.gl import GLUnavailable

MIN_FRAMES = 16  # fewest frames worth a worker of their own
WORKER = (
    "import sys; from mjswarm.output.video.workers import worker_main; "
    "raise SystemExit(worker_main(sys.argv[1:]))"
)


def cpu_count() -> int:
    """CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def resolve_workers(workers: int | None, n_frames: int) -> int:
    """Worker processes to use: ``workers`` (``None``: one per CPU), at most one per
    ``MIN_FRAMES`` frames."""
    n = cpu_count() if workers is None else workers
    return max(1, min(n, n_frames // MIN_FRAMES))


def frame_ranges(n_frames: int, workers: int) -> list[range]:
    """``workers`` contiguous ranges covering ``0 .. n_frames-1``, sizes differing by <= 1."""
    edges = [round(n_frames * w / workers) for w in range(workers + 1)]
    return [range(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def encode_in_workers(
    maker, path: str, *, n_frames: int, fps: float, workers: int, progress: ProgressFn | None
) -> None:
    """Encode frames ``0 .. n_frames-1`` of ``maker`` into ``path`` with ``workers`` processes.

    Raises:
        GLUnavailable: A worker could not open an OpenGL context.
        RuntimeError: A worker failed or died, or joining the segments failed.
    """
    ranges = frame_ranges(n_frames, workers)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="mjswarm-video-") as tmp:
        maker_path = os.path.join(tmp, "maker.pickle")
        with open(maker_path, "wb") as f:
            pickle.dump(maker, f, protocol=pickle.HIGHEST_PROTOCOL)
        segments = [os.path.join(tmp, f"part{w}.mp4") for w in range(workers)]
        logs = [os.path.join(tmp, f"part{w}.log") for w in range(workers)]
        q: queue_mod.Queue = queue_mod.Queue()
        procs: list[subprocess.Popen] = []
        try:
            env = {**os.environ, "LP_NUM_THREADS": "1", "PYTHONPATH": _python_path()}
            for w, frames in enumerate(ranges):
                cmd = [sys.executable, "-c", WORKER, maker_path, str(frames.start),
                       str(frames.stop), segments[w], repr(float(fps))]  # fmt: skip
                with open(logs[w], "wb") as log:
                    p = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                         stderr=log, env=env, text=True)  # fmt: skip
                procs.append(p)
                threading.Thread(target=_forward, args=(p, w, q), daemon=True).start()
            _wait(procs, logs, q, ranges, progress, start)
        finally:
            for p in procs:
                if p.poll() is None:
                    p.terminate()
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
                if p.stdout is not None:
                    p.stdout.close()
        encode.concat_segments(path, segments, n_frames, fps=fps, progress=progress, start=start)


def _python_path() -> str:
    """The caller's import path, so that a worker unpickles the same modules."""
    paths = [p or os.getcwd() for p in sys.path]
    return os.pathsep.join(dict.fromkeys(paths))


def _forward(p: subprocess.Popen, w: int, q: queue_mod.Queue) -> None:
    """Put worker ``w``'s report lines on ``q`` as ``(kind, w, payload)``; ``("eof", w, "")``
    when its output ends."""
    assert p.stdout is not None
    for line in p.stdout:
        kind, _, payload = line.rstrip("\n").partition(" ")
        q.put((kind, w, payload))
    q.put(("eof", w, ""))


def _wait(procs, logs, q, ranges, progress: ProgressFn | None, start: float) -> None:
    """Forward the workers' progress until every one is done."""
    done = [0.0] * len(procs)
    finished: set[int] = set()
    n = sum(len(r) for r in ranges)
    while len(finished) < len(procs):
        kind, w, payload = q.get()
        if kind == "eof":
            if w not in finished:
                code = procs[w].wait()
                raise RuntimeError(f"video worker {w} died (exit code {code}){_tail(logs[w])}")
            continue
        if kind == "gl":
            raise GLUnavailable(payload)
        if kind == "error":
            raise RuntimeError(f"video worker {w} failed: {payload}")
        if kind == "done":
            finished.add(w)
            payload = "1.0"
        done[w] = float(payload)
        if progress is not None:
            frames = sum(d * len(r) for d, r in zip(done, ranges, strict=True))
            rate = frames / max(time.perf_counter() - start, 1e-9)
            note = f"frame {frames:.0f}/{n}, {rate:.1f} frames/s ({len(procs)} workers)"
            progress(0.97 * frames / n, note)


def _tail(log: str, n_chars: int = 300) -> str:
    """``": "`` and the last line of a worker's standard error, or ``""``."""
    try:
        with open(log, errors="replace") as f:
            lines = [line.strip() for line in f.read()[-n_chars:].splitlines() if line.strip()]
    except OSError:
        return ""
    return f": {lines[-1]}" if lines else ""


def worker_main(argv: list[str]) -> int:
    """A worker: ``MAKER_PICKLE START STOP SEGMENT FPS``; report lines on standard output."""
    maker_path, first, stop, path, fps = argv
    frames = range(int(first), int(stop))

    def report(line: str) -> None:
        sys.stdout.write(" ".join(line.split()) + "\n")
        sys.stdout.flush()

    maker = None
    try:
        with open(maker_path, "rb") as f:
            maker = pickle.load(f)

        def progress(fraction: float, note: str = "") -> None:
            report(f"progress {fraction:.6f}")

        encode.write_frames(path, frames, maker.frame, fps=float(fps), progress=progress)
    except GLUnavailable as e:
        report(f"gl {e}")
    except Exception as e:
        report(f"error {type(e).__name__}: {e}")
    else:
        report("done")
    finally:
        if maker is not None:
            maker.close()
    return 0
