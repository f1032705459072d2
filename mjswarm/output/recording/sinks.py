"""Where a recording goes: :class:`Recording` owns one ``rerun.RecordingStream`` and its sinks (an
``.rrd`` file, a running viewer or ``rerun --serve-grpc`` proxy, a viewer spawned here), checks
paths and peers before anything starts, and flushes on close. :func:`view` opens a saved file in
the viewer.

The ``.rrd`` is written like every output (:mod:`mjswarm.output.files`): under an exclusive
temporary name beside it, renamed onto it when the recording closes complete; a recording whose
run failed goes to ``NAME_partial.rrd`` instead, and one that could not be written completely
(a full disk) is removed, so a good recording is never replaced by a broken one. A peer is
checked to speak gRPC before the run (:mod:`~mjswarm.output.recording.peers`), and
``viewer=True`` reuses only this user's viewer on port 9876, else starts its own on a free
loopback port. rerun's own log lines are off unless ``RUST_LOG`` is set: its failures reach the
user as one line each, from here.

rerun is imported when a :class:`Recording` is made, never when this module is imported.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import socket
import subprocess
import sys
import time
import urllib.parse
import uuid
from pathlib import Path
from typing import TYPE_CHECKING

from mjswarm.output.files import os_reason, temporary_beside
from mjswarm.output.recording.blueprint import bounds, default_blueprint
from mjswarm.output.recording.logger import RunLogger
from mjswarm.output.recording.peers import free_port, grpc_answers, listener_uid
from mjswarm.output.recording.scale import log_scale

if TYPE_CHECKING:
    from mjswarm.scenarios.config import Scenario

VIEWER_PORT = 9876  # rerun's default viewer port, used by viewer=True
CONNECT_TIMEOUT = 2.0  # [s] to reach a viewer or proxy given by connect=
VIEWER_START_TIMEOUT = 20.0  # [s] for a spawned viewer to start listening
FLUSH_TIMEOUT = 30.0  # [s] for the sinks to take the last data on close()

_RUN_NAME = re.compile(r"^[A-Za-z0-9_.-]+$")
_URL = re.compile(r"^(rerun|rerun\+http|rerun\+https)://[^/]+/proxy$")


def _no_display_reason() -> str | None:
    """Why no viewer window can open here (None if one can, as far as we can tell)."""
    if sys.platform == "darwin" or sys.platform.startswith("win"):
        return None
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return None
    return "no display: neither DISPLAY nor WAYLAND_DISPLAY is set"


def _rerun_executable() -> str:
    """The rerun CLI binary bundled with rerun-sdk (``rerun_cli/rerun``), else ``rerun`` on PATH."""
    import importlib.util

    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin is not None:
        exe = Path(spec.origin).parent / (
            "rerun.exe" if sys.platform.startswith("win") else "rerun"
        )
        if exe.is_file():
            return str(exe)
    found = shutil.which("rerun")
    if found is None:
        raise RuntimeError("the rerun viewer executable was not found (is rerun-sdk installed?)")
    return found


def _listening(host: str, port: int, timeout: float) -> bool:
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return True
    except OSError:
        return False


def _check_rrd_path(rrd: str | os.PathLike) -> Path:
    from mjswarm.output.files import check_output_file

    return check_output_file(rrd, what="recording")  # creates missing folders, as every output


def _check_url(url: str) -> tuple[str, str, int]:
    """Validate a viewer/proxy URL; returns (url, host, port)."""
    if not isinstance(url, str) or not _URL.match(url):
        raise ValueError(
            f"bad rerun URL {url!r}: expected rerun+http://HOST:PORT/proxy "
            "(schemes rerun://, rerun+http://, rerun+https://; path /proxy)"
        )
    scheme, rest = url.split("://", 1)
    parts = urllib.parse.urlsplit("http://" + rest)
    try:
        port = parts.port
    except ValueError:
        raise ValueError(f"bad rerun URL {url!r}: the port is not a number") from None
    if port is None:
        port = VIEWER_PORT if scheme == "rerun+http" else 443  # rerun:// is rerun+https://
    return url, parts.hostname or "127.0.0.1", port


def _start_viewer() -> str:
    """Reuse this user's viewer on 127.0.0.1:VIEWER_PORT (one that answers gRPC), or spawn one
    (bound to loopback only, unlike ``rr.spawn``, whose viewer listens on every interface) on
    that port if it is free, else on a free one. Returns its URL."""
    port = VIEWER_PORT
    if _listening("127.0.0.1", port, 0.5):
        if listener_uid(port) == os.getuid() and grpc_answers("127.0.0.1", port, 2.0) is None:
            return f"rerun+http://127.0.0.1:{port}/proxy"
        port = free_port()  # another user's, or not a viewer: never stream to it
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    cmd = [_rerun_executable(), "--bind", "127.0.0.1", "--port", str(port)]
    proc = subprocess.Popen(
        [*cmd, "--expect-data-soon"],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # the viewer outlives this process
        env={**os.environ, "RERUN_APP_ONLY": "true"},
    )
    deadline = time.monotonic() + VIEWER_START_TIMEOUT
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(
                f"the rerun viewer exited at start (code {proc.returncode}); run "
                f"`{' '.join(cmd)}` to see why"
            )
        if _listening("127.0.0.1", port, 0.2) and listener_uid(port) in (os.getuid(), None):
            return url
        time.sleep(0.05)
    raise RuntimeError(
        f"the rerun viewer did not start listening on {url} within {VIEWER_START_TIMEOUT:g} s"
    )


def _viewer_urls(connect: str | None, viewer: bool) -> list[str]:
    """The gRPC URLs to stream to: ``connect`` (checked to answer gRPC, over TLS for
    ``rerun+https`` and ``rerun``) and a local viewer (this user's, reused, or spawned) if
    ``viewer``."""
    urls: list[str] = []
    if connect is not None:
        url, host, port = _check_url(connect)
        if not _listening(host, port, CONNECT_TIMEOUT):
            raise RuntimeError(
                f"nothing is listening at {url}: start a viewer (`rerun`) or a proxy "
                f"(`rerun --serve-grpc`) there first"
            )
        tls = not url.startswith("rerun+http:")  # rerun:// is an alias of rerun+https://
        why = grpc_answers(host, port, CONNECT_TIMEOUT, tls=tls)
        if why is not None:
            raise RuntimeError(
                f"no rerun viewer at {url}: {why}; start a viewer (`rerun`) or a proxy "
                f"(`rerun --serve-grpc`) there"
            )
        urls.append(url)
    if viewer:
        reason = _no_display_reason()
        if reason is not None:
            raise RuntimeError(
                f"cannot open a rerun viewer: {reason}; write a file with rrd= (then "
                f"`mjswarm view FILE` on a machine with a display) or use connect=URL"
            )
        url = _start_viewer()
        if url not in urls:
            urls.append(url)
    return urls


class Recording:
    """One rerun recording, written to a file and/or sent to a viewer; a context manager.

    Each run gets a :class:`~mjswarm.output.recording.logger.RunLogger` under its own entity
    prefix ``runs/<name>``, so several runs share one recording and one timeline::

        with Recording(rrd="out.rrd") as rec:
            logger = rec.run_logger("pid", scenario)
            result = run_scenario(scenario, chunk_observers=[logger])
            logger.finish(result)

    Args:
        rrd: path of an ``.rrd`` file to write (its directory must exist).
        connect: URL of a running viewer or ``rerun --serve-grpc`` proxy, such as
            ``rerun+http://127.0.0.1:9876/proxy``; it must be listening already.
        viewer: spawn a local viewer (bound to 127.0.0.1) and stream to it. Needs a display.
        application_id: rerun's application id. The viewer keeps one active blueprint per
            application id, so two files of one id open with the layout of the first one
            opened; the default, ``mjswarm-<first 8 hex digits of the recording id>``, gives
            every recording its own (pass a fixed id to share one layout on purpose).

    Raises:
        ValueError: no sink given, a bad path or URL.
        RuntimeError: nothing listens at ``connect``; ``viewer=True`` without a display, or the
            viewer did not start.
    """

    def __init__(
        self,
        *,
        rrd: str | os.PathLike | None = None,
        connect: str | None = None,
        viewer: bool = False,
        application_id: str | None = None,
    ):
        if rrd is None and connect is None and not viewer:
            raise ValueError(
                "a Recording needs somewhere to go: give rrd=, connect= or viewer=True"
            )
        path = _check_rrd_path(rrd) if rrd is not None else None
        urls = _viewer_urls(connect, viewer)

        os.environ.setdefault("RUST_LOG", "off")  # rerun's failures are reported here, once
        import rerun as rr

        self.path = path
        self.urls = tuple(urls)
        recording_id = uuid.uuid4()
        self.application_id = application_id or f"mjswarm-{recording_id.hex[:8]}"
        self.stream = rr.RecordingStream(self.application_id, recording_id=recording_id)
        self._tmp = temporary_beside(path) if path is not None else None
        sinks = []
        if self._tmp is not None:
            sinks.append(rr.FileSink(str(self._tmp)))
        sinks.extend(rr.GrpcSink(u) for u in urls)
        try:
            self.stream.set_sinks(*sinks)
        except RuntimeError as e:
            self._discard()
            raise ValueError(f"cannot record to {str(path) if path else urls}: {e}") from None
        self._runs: list[RunLogger] = []
        self._closed = False
        self.saved: Path | None = None  # where close() put the file

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
            return
        try:  # do not let a failing close hide the error that got us here
            self.close(failed=True)
        except Exception:
            pass

    def __del__(self) -> None:
        self._discard()

    @property
    def runs(self) -> tuple[RunLogger, ...]:
        return tuple(self._runs)

    def run_logger(self, name: str, scenario: Scenario, *, every: int | None = None) -> RunLogger:
        """A logger for one run under ``runs/<name>``; also (re)sends the default blueprint
        so that it shows every run of this recording.

        Args:
            name: entity-path-safe run name (letters, digits, ``_ . -``), unique here.
            scenario: the run's scenario (reference geometry, metadata).
            every: log every ``every``-th sample [-]; default one per ``DEFAULT_INTERVAL``.

        Raises:
            ValueError: a bad or repeated name, or ``every < 1``.
        """
        if self._closed:
            raise RuntimeError("this Recording is closed")
        if not isinstance(name, str) or not _RUN_NAME.match(name):
            raise ValueError(
                f"bad run name {name!r}: use letters, digits, '_', '.' or '-' (it becomes the "
                "entity path runs/<name>)"
            )
        if any(r.name == name for r in self._runs):
            raise ValueError(f"run name {name!r} is already used in this recording")
        logger = RunLogger(self, name, scenario, index=len(self._runs), every=every)
        self._runs.append(logger)
        if len(self._runs) > 1:  # several runs: one colour family each (the first one too)
            for run in self._runs if len(self._runs) == 2 else [logger]:
                run.set_family(run.index)
        log_scale(self.stream, *bounds(self._runs))
        self.stream.send_blueprint(
            default_blueprint(self._runs), make_active=True, make_default=True
        )
        return logger

    def close(self, *, failed: bool = False) -> None:
        """Flush and close every sink (writes the file's footer), then rename the file onto
        its path (``NAME_partial.rrd`` if ``failed``: a run failed). Idempotent.

        Raises:
            RuntimeError: the data could not be delivered (e.g. the viewer went away, the disk
                is full); a file that cannot be complete is removed.
        """
        if self._closed:
            return
        self._closed = True
        try:
            self.stream.flush(timeout_sec=FLUSH_TIMEOUT)
        except RuntimeError as e:
            self.stream.disconnect()
            file_failed = self._file_failed(str(e))
            if file_failed is not None:
                self._discard()
                raise RuntimeError(
                    f"--rrd {str(self.path)!r} was not written: {file_failed}"
                ) from None
            self._publish(failed)
            raise RuntimeError(
                f"recording not fully delivered to {', '.join(self.urls)}: "
                f"{' '.join(str(e).split())}"
                + (f" (the file {str(self.saved)!r} is complete)" if self.saved else "")
            ) from None
        self.stream.disconnect()
        self._publish(failed)

    def _file_failed(self, error: str) -> str | None:
        """Why the file sink failed (``None``: it did not), from the error and a probe of its
        folder (a full disk shows there)."""
        if self._tmp is None:
            return None
        from mjswarm.output.files import check_output_dir

        try:
            check_output_dir(self._tmp.parent, what="--rrd")
        except ValueError as e:
            return str(e).rsplit(": ", 1)[-1]
        return "the file writer failed" if "file" in error.lower() or not self.urls else None

    def _publish(self, failed: bool) -> None:
        if self._tmp is None:
            return
        assert self.path is not None
        target = self.path.with_name(f"{self.path.stem}_partial{self.path.suffix}")
        target = target if failed else self.path
        try:
            os.replace(self._tmp, target)
        except OSError as e:
            self._discard()
            raise RuntimeError(f"--rrd {str(target)!r} was not written: {os_reason(e)}") from None
        self._tmp, self.saved = None, target

    def _discard(self) -> None:
        tmp, self._tmp = getattr(self, "_tmp", None), None
        if tmp is not None:
            with contextlib.suppress(OSError):
                tmp.unlink(missing_ok=True)


def view(path: str) -> int:
    """Open a saved recording in the rerun viewer (``mjswarm view out.rrd``); blocks until the
    viewer is closed and returns its exit code. Without a display, or without the file, prints
    a one-line error and returns 2 at once."""
    p = Path(path)
    if not p.is_file():
        print(f"mjswarm: error: no recording at {str(p)!r}", file=sys.stderr)
        return 2
    reason = _no_display_reason()
    if reason is not None:
        print(
            f"mjswarm: error: cannot open the viewer: {reason}; copy {str(p)!r} to a machine "
            f"with a display and run `mjswarm view` or `rerun` there",
            file=sys.stderr,
        )
        return 2
    try:
        exe = _rerun_executable()
    except RuntimeError as e:
        print(f"mjswarm: error: {e}", file=sys.stderr)
        return 2
    return subprocess.call([exe, "--bind", "127.0.0.1", str(p.resolve())])  # never an option
