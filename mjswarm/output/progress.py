"""Progress on stderr (tqdm): a live bar on a terminal, one line per 10 % in logs."""

from __future__ import annotations

import sys
import time

from tqdm import tqdm

LINE = "{desc}: {percentage:5.1f}%  {elapsed} elapsed, ETA {remaining}{postfix}"
BAR = "{desc}: {percentage:5.1f}% |{bar:30}| {elapsed} elapsed, ETA {remaining}{postfix}"


class Progress:
    """``with Progress("run paper/pid") as p: p(fraction, note)`` shows done %, elapsed and ETA.

    Args:
        label: what is being done, shown first.
        stream: where to write (default ``sys.stderr``); a live bar if it is a terminal, else a
            line each time ``fraction`` enters a new tenth.
        enabled: ``False`` shows nothing (``--quiet``).
        announce: Show the 0 % line on entering (a stage that says it has begun before its
            first report, so no wait is silent); off by default, where the first line means
            that some work is done.
    """

    def __init__(self, label: str, *, stream=None, enabled: bool = True, announce: bool = False):
        self.label = label
        self.announce = announce
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.tty = getattr(self.stream, "isatty", lambda: False)()
        self.start = time.perf_counter()
        self._bar: tqdm | None = None
        self._last_decile = -1

    def __enter__(self) -> Progress:
        self.start = time.perf_counter()
        if self.enabled and self.tty:
            self._bar = tqdm(total=1.0, desc=self.label, file=self.stream, bar_format=BAR)
        if self.announce:
            self(0.0)
        return self

    def __exit__(self, *exc) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __call__(self, fraction: float, note: str = "") -> None:
        """Report ``fraction`` in [0, 1] of the work done, with an optional ``note``."""
        if self._bar is not None:
            self._bar.set_postfix_str(note, refresh=False)
            self._bar.update(fraction - self._bar.n)  # tqdm counts increments; ours is absolute
        elif self.enabled and not self.tty and int(10 * fraction) > self._last_decile:
            self._last_decile = int(10 * fraction)
            elapsed = time.perf_counter() - self.start
            line = tqdm.format_meter(
                fraction, 1.0, elapsed, prefix=self.label, postfix=note or None, bar_format=LINE
            )
            self.stream.write(line + "\n")
            self.stream.flush()
