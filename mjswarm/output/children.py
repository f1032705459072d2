"""Child processes of the outputs (video helpers, the headless viewer and its display)."""

from __future__ import annotations

import subprocess


def stop_process(proc: subprocess.Popen | None, *, timeout: float = 10.0) -> None:
    """End ``proc`` if it still runs: SIGTERM, then SIGKILL after ``timeout`` [s]; reap it."""
    if proc is None:
        return
    if proc.poll() is None:
        proc.terminate()
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
