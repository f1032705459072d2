"""A small progress display on stderr: a redrawn bar on a terminal, a line every 10 % in logs."""

from __future__ import annotations

import sys
import time


class Progress:
    """``with Progress("run paper/pid") as p: p(fraction)`` shows done %, elapsed and ETA."""

    def __init__(self, label: str, *, stream=None, enabled: bool = True):
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.tty = getattr(self.stream, "isatty", lambda: False)()
        self.start = time.perf_counter()
        self._last_decile = -1

    def __enter__(self) -> Progress:
        self.start = time.perf_counter()
        return self

    def __exit__(self, *exc) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()

    def __call__(self, fraction: float, note: str = "") -> None:
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.start
        eta = elapsed * (1 - fraction) / fraction if fraction > 0 else float("nan")
        text = f"{self.label}: {100 * fraction:5.1f}%  {elapsed:6.1f} s elapsed, ETA {eta:5.1f} s"
        if note:
            text += f"  {note}"
        if self.tty:
            bar = "#" * int(30 * fraction)
            self.stream.write(f"\r[{bar:<30}] {text}")
            self.stream.flush()
        else:
            decile = int(10 * fraction)
            if decile > self._last_decile:
                self._last_decile = decile
                self.stream.write(text + "\n")
                self.stream.flush()
