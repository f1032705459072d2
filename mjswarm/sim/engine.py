"""The compiled engine: the on-board loop (:mod:`mjswarm.robot.onboard`) and the friction as
numba ``@cfunc(void(intp, intp))`` C callbacks, installed in MuJoCo from their ctypes pointers,
so MuJoCo calls them without the GIL and without Python per step.

Reentrant: a callback reads everything from the ``(m, d)`` it is given. The pointer fields it
needs (``qpos, qvel, ctrl, qfrc_passive, userdata, contact``) and the scalars (``time``, ``ncon``)
are located in ``mjData`` once per process by value on probe models (:func:`offsets`; MuJoCo has
no C-level reflection from Python) and checked again on every world before it runs
(:func:`check_offsets`). The law, its state and the recording buffer's address live in the
world's ``userdata`` (:mod:`mjswarm.robot.onboard`), so many worlds step at once on threads. What
stays process-global is MuJoCo's one slot per callback: the pointers installed here serve every
world, whatever its kinds (the law dispatches on the codes in each world's memory).

Recording: on every new time the control callback appends one row to the world's buffer (a
NumPy array whose address is in ``userdata``): ``t, pos (2N), vel (2N), v_ref (2N), u (2N),
ncon, (geom1, geom2) x CONTACTS``; ``record_every`` keeps one sample in so many. The simulation
reads the buffer after each chunk of steps (:class:`mjswarm.sim.simulation.Simulation`).

Cache: the compiled callbacks are cached by numba on disk in a folder named after a digest of
every source of :mod:`mjswarm.robot` and of this file (:func:`cache_dir`), so an edit of any of
them compiles afresh; the folders of other digests are deleted.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import shutil
import sys
import threading
from pathlib import Path

import mujoco
import numpy as np

from mjswarm.robot import jit, onboard
from mjswarm.sim import samples

# words of the simulation's part of the header (onboard.USER ..)
BUF_ADDR, BUF_ROWS, EVERY, SAMPLE, SIZE = (onboard.USER + k for k in range(5))
CONTACTS = samples.CONTACTS
COLD_NOTICE_AFTER = 3.0  # [s] a compile that takes longer says so on stderr


def available() -> bool:
    """Whether numba imports (the compiled engine needs it)."""
    return jit.available()


# --- where mjData keeps what the callbacks read -----------------------------------------------

_PROBE_XML = """<mujoco><option integrator="Euler"/><size nuserdata="3"/><worldbody>{}</worldbody>
<actuator><motor joint="x0"/></actuator></mujoco>"""
_PROBE_BODY = """<body pos="{x} 0 0.2"><joint name="x{i}" type="slide" axis="1 0 0"/>
<joint type="slide" axis="0 1 0"/><geom type="sphere" size="0.2" mass="1"/></body>"""


def _probe(n_spheres: int) -> tuple[mujoco.MjModel, mujoco.MjData]:
    bodies = "".join(_PROBE_BODY.format(x=0.1 * i, i=i) for i in range(n_spheres))
    m = mujoco.MjModel.from_xml_string(_PROBE_XML.format(bodies))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    return m, d


@functools.cache
def _struct_bytes(address: int) -> int:
    """The bytes allocated for the ``mjData`` struct at ``address`` (glibc's
    ``malloc_usable_size``): the scan must not read past it (the struct is large enough to be
    its own memory mapping, and reading beyond it faults)."""
    libc = ctypes.CDLL(None)
    usable = libc.malloc_usable_size
    usable.restype, usable.argtypes = ctypes.c_size_t, [ctypes.c_void_p]
    return int(usable(address))


def _words(d: mujoco.MjData, dtype) -> np.ndarray:
    n = _struct_bytes(d._address) // 8 * 8
    raw = np.ctypeslib.as_array((ctypes.c_char * n).from_address(d._address))
    return raw.view(dtype)


def _offset_of(datas, dtype, value_of) -> int:
    """The byte offset in ``mjData`` that holds ``value_of(d)`` in every probe ``d``.

    Where several do, the last one is the field: the ones before it hold the same address
    because they point at the same memory (``buffer`` at its first array ``qpos``, ``arena`` at
    its first array ``contact``, an empty array at the next one); :func:`check_offsets` checks
    every world before it runs.
    """
    common = None
    for d in datas:
        found = set(np.flatnonzero(_words(d, dtype) == value_of(d)) * np.dtype(dtype).itemsize)
        common = found if common is None else common & found
    if not common:
        raise RuntimeError("could not locate an mjData field: unsupported MuJoCo build")
    return int(max(common))


def offsets() -> dict[str, int]:
    """Byte offsets of the fields the callbacks read (see :func:`_offsets`), located once."""
    with _offsets_lock:
        return _offsets()


_offsets_lock = threading.Lock()


@functools.cache
def _offsets() -> dict[str, int]:
    """Byte offsets of the fields the callbacks read, located on probe models of 2, 3 and 4
    touching spheres (different ``ncon`` and array addresses)."""
    datas = [_probe(k)[1] for k in (2, 3, 4)]
    for k, d in enumerate(datas):
        d.time = 1234.5 + k
    out = {
        name: _offset_of(datas, np.int64, lambda d, name=name: getattr(d, name).ctypes.data)
        for name in ("qpos", "qvel", "ctrl", "qfrc_passive", "userdata")
    }
    out["time"] = _offset_of(datas, np.float64, lambda d: d.time)
    out["ncon"] = _offset_of(datas, np.int32, lambda d: d.ncon)
    out["contact"] = _offset_of(datas, np.int64, lambda d: d.contact.dist.ctypes.data)
    c = datas[-1].contact
    base = c.dist.ctypes.data  # dist is mjContact's first field
    out["contact_stride"] = int(c.geom1.strides[0])
    out["contact_geom1"] = c.geom1.ctypes.data - base
    out["contact_geom2"] = c.geom2.ctypes.data - base
    return out


def _read(d: mujoco.MjData, offset: int, ctype):
    return ctype.from_address(d._address + offset).value


def check_offsets(d: mujoco.MjData) -> None:
    """Check on a world ``d`` that every located field holds what it should.

    Raises:
        RuntimeError: a field is not where it was located (an unsupported MuJoCo build).
    """
    o = offsets()
    pointers = {k: getattr(d, k).ctypes.data for k in ("qpos", "qvel", "ctrl", "qfrc_passive")}
    if d.userdata.size:
        pointers["userdata"] = d.userdata.ctypes.data
    bad = [k for k, v in pointers.items() if _read(d, o[k], ctypes.c_int64) != v]
    if _read(d, o["time"], ctypes.c_double) != d.time or _read(d, o["ncon"], ctypes.c_int32) != (
        d.ncon
    ):
        bad.append("time/ncon")
    if bad:
        raise RuntimeError(f"mjData fields not where they were located: {', '.join(bad)}")


# --- the callbacks --------------------------------------------------------------------------


def source_digest() -> str:
    """Digest of every source of :mod:`mjswarm.robot`, of this module and of the callbacks'."""
    root = Path(onboard.__file__).parent
    h = hashlib.sha256()
    here = Path(__file__).parent
    for path in [*sorted(root.rglob("*.py")), here / "engine.py", here / "_cfuncs.py"]:
        h.update(path.name.encode())
        h.update(path.read_bytes())
    h.update(repr(sorted(offsets().items())).encode())  # baked into the compiled code
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """The numba cache folder of this source digest: ``$NUMBA_CACHE_DIR`` or
    ``$XDG_CACHE_HOME/mjswarm`` (``~/.cache/mjswarm``), then ``numba-<digest>``."""
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "mjswarm"
    )
    return Path(base) / f"numba-{source_digest()}"


def prune(current: Path) -> None:
    """Delete the cache folders of other source digests (our own naming only)."""
    try:
        for old in current.parent.glob("numba-*"):
            if old != current and old.is_dir():
                shutil.rmtree(old, ignore_errors=True)
    except OSError:
        pass  # a read-only cache: nothing to prune


_compile_lock = threading.Lock()


def callbacks():
    """``(control, passive)``: the compiled C callbacks (numba ``CFunc``; install ``.ctypes``),
    compiled now or loaded from the disk cache (once per process, whatever the threads)."""
    with _compile_lock:
        return _callbacks()


@functools.cache
def _callbacks():
    import numba

    directory = cache_dir()
    prune(directory)
    previous = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = str(directory)  # read when a caching function is created
    timer = threading.Timer(COLD_NOTICE_AFTER, _notice)
    timer.daemon = True
    timer.start()
    try:
        from mjswarm.sim import _cfuncs  # compiles (or loads) the callbacks on import

        return _cfuncs.build(offsets(), CONTACTS)
    finally:
        timer.cancel()
        numba.config.CACHE_DIR = previous


def _notice() -> None:
    print("mjswarm: compiling the C callbacks (first run on this machine or after an update, "
          "about 10 s; cached afterwards)", file=sys.stderr, flush=True)  # fmt: skip


def pointers() -> tuple[ctypes._CFuncPtr, ctypes._CFuncPtr]:
    """The ctypes pointers of the compiled control and passive callbacks."""
    control, passive = callbacks()
    return control.ctypes, passive.ctypes


class World:
    """One world's memory for the compiled callbacks: the law in ``d.userdata`` and the
    recording buffer (``rows`` samples) whose address ``userdata`` holds.

    Args:
        law: the packed :class:`mjswarm.robot.law.Law`.
        d: the world's data; its model must reserve :func:`mjswarm.robot.onboard.size` words.
        rows: samples per chunk; record_every: keep one sample in so many.
    """

    def __init__(self, law, d: mujoco.MjData, n_robots: int, dt: float, *, rows: int,
                 record_every: int = 1):  # fmt: skip
        size = onboard.size(law, n_robots)
        if d.userdata.size < size:
            raise ValueError(
                f"the model reserves {d.userdata.size} userdata words, the compiled law needs "
                f"{size}: build it with mjswarm.sim.model.build_model(scenario)"
            )
        check_offsets(d)
        self.buffer = samples.new_buffer(rows, n_robots)
        ud = d.userdata
        onboard.write(ud[:size], law, n_robots, dt)
        ud[BUF_ADDR] = float(self.buffer.ctypes.data)
        ud[BUF_ROWS], ud[EVERY], ud[SAMPLE], ud[SIZE] = rows, record_every, 0, size
        self.d = d

    def callbacks(self):
        """The compiled callbacks' ctypes pointers (to install)."""
        return pointers()

    def status(self) -> int:
        """The law's status word (0: fine; see :mod:`mjswarm.robot.onboard`); 0 after MuJoCo
        reset the world's memory (its warning says so)."""
        ud = self.d.userdata
        return int(ud[onboard.STATUS]) if ud[onboard.MAGIC] == onboard.MAGIC_VALUE else 0

    def record_all(self) -> None:
        """Record every sample from now on (the final one)."""
        self.d.userdata[EVERY] = 1
