"""Validation shared by every layer: :class:`ConfigError` and the checks that raise it.

Every message is one line naming the key, the value and what is allowed, e.g.
``controller.kp must be >= 0, got -1``. The parameter dataclasses of the robot layer and the
scenario tree call these in ``__post_init__``, so a value is validated once, where it is defined.

A value in a message is shown by :func:`show`: at most :data:`SHOW_CHARS` characters, so a huge
list or an integer of thousands of digits (whose ``repr`` Python refuses) still gives one short
line.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from typing import Any

import numpy as np

SHOW_CHARS = 80  # a value in a message is cut to this many characters


class ConfigError(ValueError):
    """A bad configuration value; the message is one line naming the key and what is allowed."""


def show(value: Any) -> str:
    """``repr(value)`` on one line, cut to :data:`SHOW_CHARS` characters.

    Integers too long for ``repr`` (Python's 4300-digit limit) are shown by their digit count.
    """
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 1000:
        return f"<an integer of about {int(value.bit_length() * math.log10(2)) + 1} digits>"
    try:
        text = repr(value)
    except (ValueError, RecursionError):  # a huge int inside a list, a deeply nested value
        text = f"<a {type(value).__name__} that cannot be shown>"
    text = text.replace("\n", "\\n")
    return text if len(text) <= SHOW_CHARS else text[: SHOW_CHARS - 3] + "..."


def _is_real(value: Any) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )


def _as_float(value: Any) -> float | None:
    """``value`` as a float, or ``None`` for an integer too large for one (beyond 1.8e308)."""
    try:
        return float(value)
    except OverflowError:
        return None


def number(
    key: str,
    value: Any,
    *,
    low: float | None = None,
    strict: bool = True,
    allow_inf: bool = False,
    high: float | None = None,
) -> float:
    """``value`` as a float, or a :class:`ConfigError` naming ``key``.

    Args:
        key: the dotted key shown in the message (``"controller.kp"``).
        low: the bound (``None``: any finite number); ``strict``: ``> low`` rather than ``>= low``.
        allow_inf: ``+inf`` is allowed (e.g. an unlimited sensing range).
        high: an upper bound, inclusive (``None``: none beyond finiteness); the message then names
            the whole range, e.g. ``duration must be in (0, 1e+06] s``.

    An integer too large for a float (``10**400``) is refused like infinity, never with an
    ``OverflowError``.
    """
    x = _as_float(value) if _is_real(value) else None
    if x is None or math.isnan(x) or (math.isinf(x) and not allow_inf):
        kind = "a number (inf allowed)" if allow_inf else "a finite number"
        if high is not None:
            kind += f" in {_range(low, strict, high)}"
        raise ConfigError(f"{key} must be {kind}, got {show(value)}")
    if low is not None and (x <= low if strict else x < low):
        if high is not None:
            raise ConfigError(f"{key} must be in {_range(low, strict, high)}, got {show(value)}")
        raise ConfigError(f"{key} must be {'>' if strict else '>='} {low:g}, got {show(value)}")
    if high is not None and x > high:
        raise ConfigError(f"{key} must be in {_range(low, strict, high)}, got {show(value)}")
    return x


def _range(low: float | None, strict: bool, high: float) -> str:
    if low is None:
        return f"(-inf, {high:g}]"
    return f"{'(' if strict else '['}{low:g}, {high:g}]"


def integer(key: str, value: Any, *, low: int, high: int) -> int:
    """``value`` as an int in ``[low, high]`` (a bool is not an integer here)."""
    if not isinstance(value, int | np.integer) or isinstance(value, bool | np.bool_):
        raise ConfigError(f"{key} must be an integer, got {show(value)}")
    if not low <= value <= high:
        raise ConfigError(f"{key} must be an integer in [{low}, {high}], got {show(value)}")
    return int(value)


def point(key: str, value: Any, *, bound: float = sys.float_info.max) -> tuple[float, float]:
    """A pair of finite numbers ``[x, y]`` [m] with ``|x|, |y| <= bound``, as floats."""
    if isinstance(value, list | tuple | np.ndarray) and len(value) == 2:
        xy = [_as_float(x) if _is_real(x) else None for x in value]
        if all(x is not None and math.isfinite(x) and abs(x) <= bound for x in xy):
            return (xy[0], xy[1])
    within = "" if bound >= sys.float_info.max else f" with |x|, |y| <= {bound:g}"
    raise ConfigError(
        f"{key} must be a pair of finite numbers [x, y] in m{within}, got {show(value)}"
    )


def choice(key: str, value: Any, allowed: tuple | Mapping) -> Any:
    """``value`` if it is one of ``allowed``; with a mapping, the value it maps to."""
    if isinstance(value, str | int) and not isinstance(value, bool) and value in allowed:
        return allowed[value] if isinstance(allowed, Mapping) else value
    names = ", ".join(repr(a) for a in allowed)
    raise ConfigError(f"{key} must be one of {names}, got {show(value)}")
