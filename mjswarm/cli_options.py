"""The argparse types and actions of the ``mjswarm`` command (:mod:`mjswarm.cli`)."""

from __future__ import annotations

import argparse
import sys


def int_(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None


class OldSpelling(argparse.Action):
    """An option's old name, kept as an alias: it stores what the new one stores and says, in
    one line on stderr, which spelling to use."""

    def __init__(self, option_strings, dest, *, use: str, **kwargs):
        super().__init__(option_strings, dest, **kwargs)
        self.use = use

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"mjswarm: {option_string} is an old spelling; use {self.use}", file=sys.stderr)
        setattr(namespace, self.dest, values)


def trail(text: str) -> float:
    """An argparse type: ``--trail`` seconds >= 0 or ``full``."""
    from mjswarm.output.video.trails import check_trail

    try:
        return check_trail(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e).replace("trail must", "must")) from None


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1 (argparse turns the ValueError into a usage error)."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return value


def size(text: str) -> tuple[int, int]:
    """``WxH`` as two integers (``--video-size``)."""
    try:
        width, height = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--video-size must look like 1280x720, got {text!r}") from None
    return width, height
