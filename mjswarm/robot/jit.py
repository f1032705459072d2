"""The hot path's one compile marker: :func:`jit` registers a plain function with numba so that
the compiled C callbacks can call it (``numba.extending.register_jitable``), and leaves it a
plain Python function for the tests. Without numba it is the identity.

Functions marked with it (the scalar loop of :mod:`mjswarm.robot.onboard` and the kinds' scalar
gains) take floats and float arrays only: no Python objects, dicts, strings or exceptions, and
numpy's floating-point semantics (division by zero gives inf).
"""

from __future__ import annotations

import functools


@functools.cache
def available() -> bool:
    """Whether numba imports (the compiled backend needs it)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def jit(function):
    """Mark ``function`` as callable from compiled code; it stays the same Python function."""
    if not available():
        return function
    from numba.extending import register_jitable

    return register_jitable(function)
