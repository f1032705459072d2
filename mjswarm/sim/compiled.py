"""The compiled backend: :func:`mjswarm.robot.law.control_law` and the plant's friction compiled
by numba as they are (``numba.njit``; every kernel they call is marked with
:func:`mjswarm.robot.jit.jit`, numba's ``register_jitable``), so the NumPy and compiled backends
run one source.

Cache: numba's on-disk cache checks only the source file of the function it compiles, while the
law also inlines every kernel of :mod:`mjswarm.robot`. So the cache lives in a folder named after
a digest of all of :mod:`mjswarm.robot`'s sources, ``$XDG_CACHE_HOME/mjswarm/numba-<digest>``
(``~/.cache`` by default; under ``$NUMBA_CACHE_DIR`` when that is set): an edit of any hot-path
file compiles afresh, and the folders of other digests are deleted.
"""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
import sys
import threading
from pathlib import Path

import numpy as np

from mjswarm.robot import jit, law, plant

BACKENDS = ("numba", "numpy")
COLD_NOTICE_AFTER = 3.0  # [s] a compile that takes longer than this says so on stderr


def available() -> bool:
    """Whether numba imports (the ``"numba"`` backend needs it)."""
    return jit.available()


@functools.cache
def source_digest() -> str:
    """Digest of every source file of :mod:`mjswarm.robot` (the compiled law's whole source)."""
    root = Path(law.__file__).parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """The numba cache folder of this source digest."""
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "mjswarm"
    )
    return Path(base) / f"numba-{source_digest()}"


def _prune(current: Path) -> None:
    """Delete the cache folders of other source digests (our own naming)."""
    try:
        for old in current.parent.glob("numba-*"):
            if old != current and old.is_dir():
                shutil.rmtree(old, ignore_errors=True)
    except OSError:
        pass  # a read-only cache: nothing to prune


@functools.cache
def compiled_functions():
    """``(control_law, friction_force)`` compiled with numba, cached under :func:`cache_dir`."""
    import numba

    directory = cache_dir()
    _prune(directory)
    previous = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = str(directory)  # read when a caching dispatcher is created
    try:
        options = {"cache": True, "error_model": "numpy"}
        return numba.njit(**options)(law.control_law), numba.njit(**options)(plant.friction_force)
    finally:
        numba.config.CACHE_DIR = previous


def compiled_law(field, controller, plant_params, d_des, target, obstacles) -> law.Law:
    """The scenario's :class:`~mjswarm.robot.law.Law` on the compiled functions, compiled now (or
    loaded from the disk cache) so that a run never stalls on its first step."""
    function, friction = compiled_functions()
    result = law.Law(field, controller, plant_params, d_des, target, obstacles,
                     function=function, friction=friction)  # fmt: skip
    timer = threading.Timer(COLD_NOTICE_AFTER, _notice)
    timer.daemon = True
    timer.start()
    try:
        zeros = np.zeros((2, 2))
        result.control(result.initial_state(2), 0.0, zeros, zeros, 1e-3)
        result.friction(zeros)
    finally:
        timer.cancel()
    return result


def _notice() -> None:
    print(
        "mjswarm: compiling the numba kernels (first run on this machine or after an update; "
        "cached afterwards)",
        file=sys.stderr,
        flush=True,
    )
