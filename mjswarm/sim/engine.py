"""The compiled engine: the on-board loop (:mod:`mjswarm.robot.onboard`) and the friction as
numba ``@cfunc(void(intp, intp))`` C callbacks, installed in MuJoCo from their ctypes pointers,
so MuJoCo calls them without the GIL and without Python per step.

Reentrant: a callback reads everything from the ``(m, d)`` it is given (the ``mjData`` fields at
the byte offsets of :mod:`mjswarm.sim.offsets`; the law, its state and the recording buffer's
address in the world's ``userdata``), so many worlds step at once on threads under the same
pointers, whatever their kinds: the law dispatches on the codes in each world's memory, through
the dispatch the registry generates (:mod:`mjswarm.robot.dispatch`) for the kinds registered
when the callbacks are first built in a process. They come in variants (:data:`VARIANTS`), each
compiled on first use and holding only the code of its plant and of a perfect or imperfect
world: a world installs its own (:func:`variant_of`). How it works: ``docs/engine.md``.

Cache: numba caches the compiled callbacks on disk in a folder named after a digest of every
source of :mod:`mjswarm.robot`, of the plugins' kinds, of the generated dispatch and of the
callbacks' own modules (:func:`cache_dir`); the least recently used folders beyond
:data:`KEEP_CACHES` are deleted. A cache folder that cannot be written is copied to a private one.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import inspect
import os
import shutil
import sys
import tempfile
import threading
from pathlib import Path

import mujoco

from mjswarm.checks import ConfigError
from mjswarm.robot import dispatch, jit, onboard
from mjswarm.sim import offsets, samples

COLD_NOTICE_AFTER = 3.0  # [s] a compile that takes longer says so on stderr
KEEP_CACHES = 4  # cache folders of other digests kept (e.g. with and without a plugin)


def available() -> bool:
    """Whether numba imports (the compiled engine needs it)."""
    return jit.available()


def kind_sources() -> list[Path]:
    """The source files of the compiled kinds registered now that live outside
    :mod:`mjswarm.robot` (plugins), sorted."""
    root = Path(onboard.__file__).parent.resolve()
    files = set()
    for family in dispatch.compiled_kinds():
        for kind in family:
            objects = [kind.params, kind.pack, *kind.kernels.values()]
            for obj in objects:
                try:
                    path = Path(inspect.getsourcefile(obj) or "").resolve()
                except (TypeError, OSError):
                    continue
                if path.is_file() and root not in path.parents:
                    files.add(path)
    return sorted(files)


def source_digest() -> str:
    """Digest of every source of :mod:`mjswarm.robot`, of the plugins' kinds, of the generated
    dispatch, of this module and of the callbacks'."""
    root = Path(onboard.__file__).parent
    h = hashlib.sha256()
    here = Path(__file__).parent
    sources = [*sorted(root.rglob("*.py")), *kind_sources()]
    for path in [*sources, here / "engine.py", here / "_cfuncs.py", here / "offsets.py"]:
        h.update(path.name.encode())
        h.update(path.read_bytes())
    h.update(dispatch.refresh().encode())
    h.update(repr(sorted(offsets.offsets().items())).encode())  # baked into the compiled code
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """The numba cache folder of this source digest: ``$NUMBA_CACHE_DIR`` or
    ``$XDG_CACHE_HOME/mjswarm`` (``~/.cache/mjswarm``), then ``numba-<digest>``."""
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "mjswarm"
    )
    return Path(base) / f"numba-{source_digest()}"


def prune(current: Path, keep: int = KEEP_CACHES) -> None:
    """Delete the cache folders of other digests (our own naming only) but the ``keep`` most
    recently used ones."""
    try:
        others = [p for p in current.parent.glob("numba-*") if p != current and p.is_dir()]
        others.sort(key=lambda p: p.stat().st_mtime, reverse=True)
        for old in others[keep:]:
            shutil.rmtree(old, ignore_errors=True)
    except OSError:
        pass  # a read-only cache: nothing to prune


def writable_cache(directory: Path) -> Path:
    """``directory``, created and marked as used, or, where it cannot be written, a private
    copy of it in a new temporary folder (said on stderr): numba needs to write where it
    caches, even to load what is there."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=directory, prefix=".write-check-", delete=True)
        probe.close()
        os.utime(directory)  # most recently used: kept by prune
        return directory
    except OSError as exc:
        private = Path(tempfile.mkdtemp(prefix="mjswarm-numba-")) / directory.name
        if directory.is_dir():
            shutil.copytree(directory, private, dirs_exist_ok=True)
        else:
            private.mkdir()
        print(f"mjswarm: the compiled callbacks' cache {directory} cannot be written "
              f"({exc.strerror or exc}); using a private copy in {private.parent} "
              f"(set NUMBA_CACHE_DIR to a writable folder to keep it)", file=sys.stderr,
              flush=True)  # fmt: skip
        return private


_compile_lock = threading.Lock()
COMPILED: dict[tuple[str, str], int] = {}  # (family, name) -> code of the kinds compiled here
VARIANTS = ("point_mass", "imperfect", "wheeled", "wheeled_imperfect")  # sim/_cfuncs.py


def variant_of(ud) -> str:
    """The callbacks' variant a world's memory ``ud`` (written by
    :func:`mjswarm.robot.onboard.write`) needs: its plant, and whether its world is imperfect."""
    wheeled, imperfect = ud[onboard.PLANT] > 0.0, ud[onboard.IMPERFECT] > 0.0
    return VARIANTS[2 * wheeled + imperfect]


def callbacks(variant: str = "point_mass"):
    """``(control, passive)``: the compiled C callbacks of ``variant`` (one of
    :data:`VARIANTS`; numba ``CFunc``, install ``.ctypes``), compiled now or loaded from the
    disk cache (once per process and variant, whatever the threads). Every variant of a process
    dispatches the kinds registered when its first one was built."""
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    with _compile_lock:
        return _callbacks(variant)


@functools.cache
def bound_cache_dir() -> Path:
    """The cache folder of this process's compiled code: the registry's dispatch is bound now
    (:func:`source_digest`), the folder made writable and the old ones pruned (once)."""
    directory = writable_cache(cache_dir())
    prune(directory)
    COMPILED.update(dispatch.KINDS)
    return directory


@functools.cache
def _callbacks(variant: str):
    import numba

    directory = bound_cache_dir()
    previous = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = str(directory)  # read when a caching function is created
    timer = threading.Timer(COLD_NOTICE_AFTER, _notice, args=(variant,))
    timer.daemon = True
    timer.start()
    try:
        from mjswarm.sim import _cfuncs

        return _cfuncs.build(variant, offsets.offsets(), samples.CONTACTS)
    finally:
        timer.cancel()
        numba.config.CACHE_DIR = previous


def _notice(variant: str) -> None:
    world = variant.replace("_", " ").replace("wheeled imperfect", "wheeled, imperfect")
    print(f"mjswarm: compiling the C callbacks ({world}: first run on this machine, after an "
          "update or with new kinds, about 20 s; cached afterwards)", file=sys.stderr,
          flush=True)  # fmt: skip


def check_compiled(law) -> None:
    """Check that the compiled callbacks of this process dispatch ``law``'s kinds.

    Raises:
        ConfigError: a kind registered after the callbacks were built in this process.
    """
    bound_cache_dir()
    for kind in law.kinds:
        if COMPILED.get((kind.family, kind.name)) != kind.code:
            raise ConfigError(
                f"{kind.family} kind {kind.name!r} was registered after this process built its "
                f"compiled callbacks: load plugins before the first compiled run (entry point, "
                f"scenario plugins, --plugin or $MJSWARM_PLUGINS), or use --backend numpy"
            )


def pointers(variant: str = "point_mass") -> tuple[ctypes._CFuncPtr, ctypes._CFuncPtr]:
    """The ctypes pointers of the compiled control and passive callbacks of ``variant``."""
    control, passive = callbacks(variant)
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
        offsets.check_offsets(d)
        check_compiled(law)
        ud = d.userdata
        onboard.write(ud[:size], law, n_robots, dt)
        self.heading = n_robots if ud[onboard.PLANT] > 0.0 else 0  # a wheeled plant's headings
        self.variant = variant_of(ud)
        callbacks(self.variant)  # compiled (or loaded) now, before the run
        self.buffer = samples.new_buffer(rows, n_robots, self.heading)
        ud[samples.HEADING] = self.heading
        ud[samples.BUF_ADDR] = float(self.buffer.ctypes.data)
        ud[samples.BUF_ROWS], ud[samples.EVERY] = rows, record_every
        ud[samples.SAMPLE], ud[samples.SIZE] = 0, size
        self.d = d

    def callbacks(self):
        """The ctypes pointers (to install) of the compiled callbacks of this world's variant."""
        return pointers(self.variant)

    def status(self) -> int:
        """The law's status word (0: fine; see :mod:`mjswarm.robot.onboard`); 0 after MuJoCo
        reset the world's memory (its warning says so)."""
        ud = self.d.userdata
        return int(ud[onboard.STATUS]) if ud[onboard.MAGIC] == onboard.MAGIC_VALUE else 0

    def record_all(self) -> None:
        """Record every sample from now on (the final one)."""
        self.d.userdata[samples.EVERY] = 1
