"""Frames drawn in worker processes and handed to the encoder in order.

Frames depend only on their index, so the video's frames are cut into chunks of ``CHUNK``
frames and chunk ``c`` goes to worker ``c mod W``: every worker is busy all along, and this
process takes the chunks back in order for the encoder. Frames travel through shared memory
(``QUEUE_CHUNKS`` chunk slots per worker; the queues carry only slot numbers): pickled through
a pipe, a 1280 x 720 frame costs more than drawing it. Workers are ``spawn`` processes (no state
inherited from this one: each opens its own EGL context when it renders with MuJoCo), each
given the picklable frame maker; with more than one worker, llvmpipe is told to use one
thread per worker (``LP_NUM_THREADS=1``) so that the workers do not oversubscribe the cores.
A daemonic process (the OpenGL fallback's child) cannot start workers and draws its frames
itself.
"""

from __future__ import annotations

import os

import numpy as np

from mjswarm.environ import environ
from mjswarm.output.video.gl import GLUnavailable

CHUNK = 8  # frames per chunk of work
QUEUE_CHUNKS = 2  # finished chunks a worker may hold before this process takes them


def cpu_count() -> int:
    """CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def resolve_workers(workers: int | None, n_frames: int) -> int:
    """Worker processes to use: ``workers`` (``None``: one per CPU), at most one per chunk, and 1
    in a daemonic process."""
    import multiprocessing as mp

    n = cpu_count() if workers is None else workers
    n = min(n, max(1, -(-n_frames // CHUNK)))
    return 1 if mp.current_process().daemon else max(1, n)


def _worker_main(maker, n_frames: int, workers: int, index: int, shm_name: str, ready, free):
    """Draw chunks ``index, index + workers, ...`` into free slots of the shared buffer and
    announce each on ``ready``, in order."""
    from multiprocessing import shared_memory

    shm = shared_memory.SharedMemory(name=shm_name)
    try:
        slots = _slots(shm, maker)
        for c in range(index, -(-n_frames // CHUNK), workers):
            slot = free.get()
            ks = range(c * CHUNK, min(n_frames, (c + 1) * CHUNK))
            for j, k in enumerate(ks):
                slots[slot, j] = maker.frame(k)
            ready.put(("frames", c, slot))
    except GLUnavailable as e:
        ready.put(("gl", 0, str(e)))
    except BaseException as e:
        ready.put(("error", 0, f"{type(e).__name__}: {' '.join(str(e).split())}"))
    finally:
        maker.close()
        del slots
        shm.close()


def _slots(shm, maker) -> np.ndarray:
    """The ``(QUEUE_CHUNKS, CHUNK, height, width, 3)`` frames of a worker's shared buffer."""
    shape = (QUEUE_CHUNKS, CHUNK, maker.height, maker.width, 3)
    return np.ndarray(shape, np.uint8, buffer=shm.buf)


class ParallelFrames:
    """``frames(k)`` for ``k = 0, 1, ...`` in order, drawn by ``workers`` processes into shared
    memory (``QUEUE_CHUNKS`` chunks per worker; a chunk's slot is handed back once the next
    chunk is asked for, so a returned frame stays valid until then).

    Use as a context manager: leaving it stops the workers and frees the memory.

    Raises (from a call):
        GLUnavailable: A worker could not open an OpenGL context.
        RuntimeError: A worker failed or died.
    """

    def __init__(self, maker, n_frames: int, workers: int):
        import multiprocessing as mp
        from multiprocessing import shared_memory

        ctx = mp.get_context("spawn")
        self.n_frames, self.workers = n_frames, workers
        size = QUEUE_CHUNKS * CHUNK * maker.height * maker.width * 3
        self.shms, self.slots, self.ready, self.free, self.procs = [], [], [], [], []
        try:
            with environ(LP_NUM_THREADS="1"):
                for w in range(workers):
                    shm = shared_memory.SharedMemory(create=True, size=size)
                    self.shms.append(shm)
                    self.slots.append(_slots(shm, maker))
                    ready, free = ctx.Queue(), ctx.Queue()
                    for slot in range(QUEUE_CHUNKS):
                        free.put(slot)
                    self.ready.append(ready)
                    self.free.append(free)
                    args = (maker, n_frames, workers, w, shm.name, ready, free)
                    p = ctx.Process(target=_worker_main, args=args, daemon=True)
                    p.start()
                    self.procs.append(p)
        except BaseException:
            self.__exit__()
            raise
        self._chunk, self._held = -1, None

    def __call__(self, k: int) -> np.ndarray:
        c = k // CHUNK
        if c != self._chunk:
            if self._held is not None:
                self.free[self._held[0]].put(self._held[1])  # the encoder is done with it
            self._held = self._take(c)
            self._chunk = c
        w, slot = self._held
        return self.slots[w][slot, k - c * CHUNK]

    def _take(self, c: int) -> tuple[int, int]:
        import queue as queue_mod

        w = c % self.workers
        while True:
            try:
                kind, got, payload = self.ready[w].get(timeout=0.5)
                break
            except queue_mod.Empty:
                if not self.procs[w].is_alive():
                    code = self.procs[w].exitcode
                    raise RuntimeError(f"video worker {w} died (exit code {code})") from None
        if kind == "gl":
            raise GLUnavailable(payload)
        if kind == "error":
            raise RuntimeError(f"video worker {w} failed: {payload}")
        assert got == c, (got, c)
        return w, payload

    def __enter__(self) -> ParallelFrames:
        return self

    def __exit__(self, *exc) -> None:
        for p in self.procs:
            p.join(timeout=0.5 if exc and exc[0] is None else 0)
            if p.is_alive():
                p.terminate()
        for p in self.procs:
            p.join(timeout=10)
        for q in self.ready + self.free:
            q.close()
            q.cancel_join_thread()
        self.slots.clear()
        for shm in self.shms:
            shm.close()
            shm.unlink()
        self.shms.clear()
