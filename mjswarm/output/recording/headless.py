"""The real rerun viewer on a private X display, for tests and screenshots (no GPU, no screen).

:class:`HeadlessViewer` starts ``Xvfb`` on a free display and ``rerun --renderer vulkan --bind
127.0.0.1 --port <free>`` on it, with Mesa's software Vulkan driver (lavapipe), a private ``HOME``
and rerun's analytics off; :meth:`HeadlessViewer.open` loads an ``.rrd`` and waits until it has
loaded; ``client`` is a ``rerun.experimental.ViewerClient`` (``get_state``, ``set_time``,
``take_screenshot``). Both processes are stopped, by their ids, on exit.

Needs the Debian packages ``xvfb xauth mesa-vulkan-drivers libvulkan1`` (:func:`missing` says
which part is absent). The viewer's X window reads back black (a depth-32 window), so screenshots
come from the viewer's own read-back (``take_screenshot``), never from the X root window.
"""

from __future__ import annotations

import glob
import os
import shutil
import socket
import subprocess
import tempfile
import time
from pathlib import Path

from mjswarm.output.children import stop_process
from mjswarm.output.recording.sinks import _rerun_executable

PACKAGES = ("xvfb", "xauth", "mesa-vulkan-drivers", "libvulkan1")  # Debian package names
WINDOW_SIZE = (1600, 1000)  # [px] the viewer's window and the X screen
START_TIMEOUT = 60.0  # [s] for Xvfb and the viewer to start (lavapipe compiles shaders first)
LOAD_TIMEOUT = 120.0  # [s] for an opened recording to finish loading
_LAVAPIPE_ICDS = ("/usr/share/vulkan/icd.d/lvp_icd.*.json", "/etc/vulkan/icd.d/lvp_icd.*.json")
_VULKAN_LOADERS = (
    "/usr/lib/*/libvulkan.so.1",
    "/usr/lib/libvulkan.so.1",
    "/usr/lib64/libvulkan.so.1",
)


def _lavapipe_icd() -> str | None:
    for pattern in _LAVAPIPE_ICDS:
        found = sorted(glob.glob(pattern))
        if found:
            return found[0]
    return None


def missing() -> str | None:
    """Why the headless viewer cannot run here, in one line (None if it can)."""
    absent = []
    if shutil.which("Xvfb") is None:
        absent.append("Xvfb (package xvfb)")
    if not any(glob.glob(p) for p in _VULKAN_LOADERS):
        absent.append("the Vulkan loader (package libvulkan1)")
    if _lavapipe_icd() is None:
        absent.append("Mesa's software Vulkan driver lavapipe (package mesa-vulkan-drivers)")
    if not absent:
        return None
    return (
        "not found: " + ", ".join(absent) + f"; install with apt-get install {' '.join(PACKAGES)}"
    )


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class HeadlessViewer:
    """The rerun viewer on a private Xvfb display, bound to 127.0.0.1; a context manager.

    Attributes:
        client: the ``rerun.experimental.ViewerClient`` connected to it.
        url: the viewer's ``rerun+http://127.0.0.1:<port>/proxy``.

    Raises:
        RuntimeError: a package is missing (see :func:`missing`) or a process did not start.
    """

    def __init__(self, *, window_size: tuple[int, int] = WINDOW_SIZE):
        reason = missing()
        if reason is not None:
            raise RuntimeError(f"cannot start the headless rerun viewer: {reason}")
        self.window_size = window_size
        self._tmp = tempfile.TemporaryDirectory(prefix="mjswarm-viewer-")
        self._xvfb: subprocess.Popen | None = None
        self._viewer: subprocess.Popen | None = None
        self.client = None
        self.url = ""

    def __enter__(self) -> HeadlessViewer:
        try:
            self._start()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _env(self, display: str) -> dict[str, str]:
        home = Path(self._tmp.name)
        runtime = home / "runtime"
        runtime.mkdir(mode=0o700, exist_ok=True)
        return {
            **os.environ,
            "DISPLAY": display,
            "HOME": str(home),
            "XDG_RUNTIME_DIR": str(runtime),
            "XDG_CONFIG_HOME": str(home / "config"),
            "XDG_DATA_HOME": str(home / "data"),
            "XDG_CACHE_HOME": str(home / "cache"),
            "VK_ICD_FILENAMES": _lavapipe_icd() or "",  # software Vulkan, whatever else exists
            "RERUN_APP_ONLY": "true",
        }

    def _start(self) -> None:
        from rerun.experimental import ViewerClient

        w, h = self.window_size
        read_fd, write_fd = os.pipe()
        # -displayfd: Xvfb picks a free display number and writes it to the pipe when ready.
        # The screen is twice the window, so the pointer (at the screen's centre) is off the
        # window and hovers nothing (no tooltip in the screenshots).
        screen = f"{2 * w + 64}x{2 * h + 64}x24"
        self._xvfb = subprocess.Popen(
            [
                "Xvfb",
                "-displayfd",
                str(write_fd),
                "-screen",
                "0",
                screen,
                "-nolisten",
                "tcp",
            ],
            pass_fds=(write_fd,),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        os.close(write_fd)
        with os.fdopen(read_fd) as pipe:
            number = pipe.readline().strip()
        if not number:
            raise RuntimeError("Xvfb did not start (no display number)")
        env = self._env(f":{number}")
        exe = _rerun_executable()
        subprocess.run(
            [exe, "analytics", "disable"], env=env, capture_output=True, timeout=30, check=False
        )
        port = _free_port()
        self.url = f"rerun+http://127.0.0.1:{port}/proxy"
        log = open(Path(self._tmp.name) / "viewer.log", "wb")  # noqa: SIM115 (kept for errors)
        self._viewer = subprocess.Popen(
            [
                exe,
                "--renderer",
                "vulkan",
                "--bind",
                "127.0.0.1",
                "--port",
                str(port),
                "--window-size",
                f"{w}x{h}",
            ],
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
        )
        log.close()
        deadline = time.monotonic() + START_TIMEOUT
        while True:
            if self._viewer.poll() is not None:
                raise RuntimeError(f"the rerun viewer exited at start: {self.log_tail()}")
            try:
                client = ViewerClient.connect(self.url)
                client.get_state()
                self.client = client
                return
            except Exception:
                if time.monotonic() > deadline:
                    raise RuntimeError(
                        f"the rerun viewer did not answer within {START_TIMEOUT:g} s: "
                        f"{self.log_tail()}"
                    ) from None
                time.sleep(0.5)

    def log_tail(self, n: int = 5) -> str:
        """The last ``n`` lines the viewer printed, on one line."""
        path = Path(self._tmp.name) / "viewer.log"
        lines = path.read_text(errors="replace").splitlines() if path.exists() else []
        return " | ".join(lines[-n:]) or "(no output)"

    def open(self, path: str | os.PathLike, *, settle: float = 2.0):
        """Open an ``.rrd`` file, wait until it has loaded and the views have been drawn
        (``settle`` [s] after loading), and return the viewer's state.

        Raises:
            RuntimeError: it did not load within ``LOAD_TIMEOUT``.
        """
        self.client.open(str(Path(path).resolve()))
        deadline = time.monotonic() + LOAD_TIMEOUT
        while True:
            state = self.client.get_state()
            if not state.loading and state.recordings and state.views:
                break
            if time.monotonic() > deadline:
                raise RuntimeError(f"{path} did not load within {LOAD_TIMEOUT:g} s")
            time.sleep(0.5)
        time.sleep(settle)
        self.client.take_screenshot(max_size=64)  # one painted frame, so views have reported
        return self.client.get_state()

    def close(self) -> None:
        """Stop the viewer and Xvfb (the processes started here, by id). Idempotent."""
        stop_process(self._viewer)
        stop_process(self._xvfb)
        self._viewer = self._xvfb = None
        self._tmp.cleanup()
