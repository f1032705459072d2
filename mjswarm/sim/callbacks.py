"""MuJoCo's global callbacks, installed only around a run and always restored.

Callbacks are one global slot per process (``mjcb_control``, ``mjcb_passive``); a model cannot be
compiled while a Python callback is installed (see ``../shared/NOTES.md``).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator

import mujoco


@contextlib.contextmanager
def installed_callbacks(
    control: Callable | None = None, passive: Callable | None = None
) -> Iterator[None]:
    """Install MuJoCo's global control and passive callbacks for the duration of a block and
    restore whatever was installed before, also when the block raises."""
    previous = (mujoco.get_mjcb_control(), mujoco.get_mjcb_passive())
    mujoco.set_mjcb_control(control)
    mujoco.set_mjcb_passive(passive)
    try:
        yield
    finally:
        mujoco.set_mjcb_control(previous[0])
        mujoco.set_mjcb_passive(previous[1])
