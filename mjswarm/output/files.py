"""The one way every output file is written: atomically, after checking its location.

Every file goes through :func:`atomic_path` (or :func:`atomic_file`): written under an
unpredictable temporary name beside its final name (``tempfile.mkstemp``: ``O_CREAT | O_EXCL``,
so a planted file or symlink is never opened), then renamed onto the final name with
``os.replace`` (which replaces a link, never writes through it). A failure never leaves a
half-written file under its final name, two processes writing the same folder never share a
temporary name, and the temporary file is removed on every exit path. A write that fails
(a full disk, a read-only folder) raises :class:`OutputError`: one line naming the file.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path


class OutputError(OSError):
    """An output could not be written; ``str()`` is one line naming the file and the reason."""


def os_reason(error: OSError) -> str:
    """``error``'s reason in words (``No space left on device``), without the errno or path."""
    return error.strerror or str(error) or type(error).__name__


def _mode() -> int:
    """The permissions a new file gets from the process's umask (``mkstemp`` makes 0600)."""
    umask = os.umask(0o022)
    os.umask(umask)
    return 0o666 & ~umask


def _temporary(path: Path) -> tuple[int, Path]:
    """A new, empty, exclusive temporary file beside ``path``: ``.NAME.XXXXXXXX.partial.SUFFIX``
    (writers that go by the suffix still see it); returns its descriptor and path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(
        prefix=f".{path.stem}.", suffix=f".partial{path.suffix}", dir=path.parent
    )
    try:
        os.fchmod(fd, _mode())
    except OSError:
        os.close(fd)
        os.unlink(name)
        raise
    return fd, Path(name)


def temporary_beside(path: str | os.PathLike) -> Path:
    """A new, empty, exclusive temporary file beside ``path`` (as :func:`atomic_path` makes),
    for a writer that renames it itself (the rerun recording).

    Raises:
        OutputError: it cannot be created.
    """
    path = Path(path)
    try:
        fd, tmp = _temporary(path)
    except OSError as e:
        raise _failed(path, e) from None
    os.close(fd)
    return tmp


def _failed(path: Path, error: OSError) -> OutputError:
    if isinstance(error, OutputError):
        return error
    return OutputError(f"cannot write {str(path)!r}: {os_reason(error)}")


@contextlib.contextmanager
def _replacing(path: Path) -> Iterator[tuple[int, Path]]:
    """``(descriptor, temporary path)``; the caller closes the descriptor. Renamed onto
    ``path`` when the block succeeds, removed on every exit path."""
    try:
        fd, tmp = _temporary(path)
    except OSError as e:
        raise _failed(path, e) from None
    try:
        try:
            yield fd, tmp
            os.replace(tmp, path)
        except OSError as e:
            raise _failed(path, e) from None
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path beside ``path`` (see the module docstring), for writers that open files
    by name; renamed onto ``path`` when the block succeeds and removed when it raises. Missing
    parent folders are created.

    Raises:
        OutputError: the file could not be created, written or renamed (one line).
    """
    with _replacing(Path(path)) as (fd, tmp):
        os.close(fd)
        yield tmp


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike, mode: str = "wb") -> Iterator:
    """As :func:`atomic_path`, but yields the temporary file open (``mode``: ``"wb"`` or
    ``"w"``) on the descriptor that ``mkstemp`` made, so nothing reopens it by name."""
    with _replacing(Path(path)) as (fd, _tmp), open(fd, mode) as f:
        yield f


def check_output_file(path: str | os.PathLike, *, what: str, suffixes=None) -> Path:
    """Check, before any work, that a file can be written at ``path``: the one rule for every
    output is that missing parent folders are created; the path must not be a folder, must have
    one of ``suffixes`` (e.g. ``(".mp4",)``) when given, and its folder must be writable.

    Raises:
        ValueError: one line naming ``what`` (the option, e.g. ``"--video"``) and the path.
    """
    path = Path(path)
    if suffixes and path.suffix.lower() not in suffixes:
        allowed = " or ".join(suffixes)
        raise ValueError(f"{what} must name a {allowed} file, got {str(path)!r}")
    if path.is_dir():
        raise ValueError(f"{what} {str(path)!r} is a directory; it must name a file")
    if path.exists() and not path.is_file():
        raise ValueError(f"{what} {str(path)!r} is not a regular file")
    _check_writable_dir(path.parent, what, path)
    return path


def check_output_dir(path: str | os.PathLike, *, what: str) -> Path:
    """Check, before any work, that files can be written in the folder ``path`` (created with
    its parents when missing).

    Raises:
        ValueError: one line naming ``what`` and the path.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{what} {str(path)!r} exists and is not a directory")
    _check_writable_dir(path, what, path)
    return path


PROBE_BYTES = 4096  # [bytes] the write check writes one page: a full disk fails it


def _check_writable_dir(folder: Path, what: str, path: Path) -> None:
    """Create ``folder`` and write (then remove) a probe file with an unpredictable name in it:
    an exclusive ``mkstemp`` file, so a link planted there is never followed."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".mjswarm-write-check-", dir=folder)
        try:
            os.write(fd, bytes(PROBE_BYTES))
        finally:
            os.close(fd)
            os.unlink(probe)
    except OSError as e:
        raise ValueError(f"{what} {str(path)!r} cannot be written: {os_reason(e)}") from None


def write_text(text: str, path: str | os.PathLike) -> str:
    """Write ``text`` to ``path`` atomically; returns the path."""
    with atomic_file(path, "w") as f:
        f.write(text)
    return str(path)


def write_json(obj, path: str | os.PathLike) -> str:
    """Write ``obj`` as indented JSON (no NaN) to ``path`` atomically; returns the path."""
    return write_text(json.dumps(obj, indent=1, allow_nan=False) + "\n", path)


def write_trajectory(traj, path: str | os.PathLike, progress=None, **extra: float) -> str:
    """Write a trajectory (and ``extra`` scalars) as ``.npz`` atomically; returns the path.
    ``progress(fraction)`` hears the bytes written."""
    with atomic_file(path, "wb") as f:
        traj.save(f, progress=progress, **extra)
    return str(path)
