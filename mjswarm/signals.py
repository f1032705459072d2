"""SIGTERM handled like Ctrl-C: :func:`terminate_as_interrupt` makes it raise
:class:`Terminated` (a ``KeyboardInterrupt``) in the main thread, so every ``finally`` runs
(temporary files and helper processes go), a run keeps its partial samples, and the command
exits 130 (``128 + SIGINT``, the shell's status of Ctrl-C) with one line for either, as the
project's error contract says (2 an error, 1 a divergence, 130 an interruption)."""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator


class Terminated(KeyboardInterrupt):
    """The process got SIGTERM (Ctrl-C raises a plain ``KeyboardInterrupt``)."""

    def __init__(self, signum: int):
        super().__init__(f"interrupted ({signal.Signals(signum).name})")
        self.signum = signum


def describe(error: BaseException) -> str:
    """``"interrupted (Ctrl-C)"`` or ``"interrupted (SIGTERM)"`` for an interruption."""
    signum = getattr(error, "signum", signal.SIGINT)
    return "interrupted (Ctrl-C)" if signum == signal.SIGINT else f"interrupted ({_name(signum)})"


def exit_status(error: BaseException) -> int:
    """130 for an interruption, Ctrl-C or SIGTERM (the message says which)."""
    return 128 + int(signal.SIGINT)


def _name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


@contextlib.contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """For the block, SIGTERM raises :class:`Terminated` (once: a second SIGTERM during the
    cleanup is ignored, so the cleanup finishes). Outside the main thread, nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        raise Terminated(signum)

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)
