"""Validation shared by every layer: :class:`ConfigError` and the checks that raise it.

Every message is one line naming the key, the value and what is allowed, e.g.
``controller.kp must be >= 0, got -1``. The parameter dataclasses of the robot layer and the
scenario tree call these in ``__post_init__``, so a value is validated once, where it is defined.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np


class ConfigError(ValueError):
    """A bad configuration value; the message is one line naming the key and what is allowed."""


def _is_real(value: Any) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )


def number(
    key: str,
    value: Any,
    *,
    low: float | None = None,
    strict: bool = True,
    allow_inf: bool = False,
) -> float:
    """``value`` as a float, or a :class:`ConfigError` naming ``key``.

    Args:
        key: the dotted key shown in the message (``"controller.kp"``).
        low: the bound (``None``: any finite number); ``strict``: ``> low`` rather than ``>= low``.
        allow_inf: ``+inf`` is allowed (e.g. an unlimited sensing range).
    """
    if not _is_real(value) or math.isnan(value) or (math.isinf(value) and not allow_inf):
        kind = "a number (inf allowed)" if allow_inf else "a finite number"
        raise ConfigError(f"{key} must be {kind}, got {value!r}")
    if low is not None and (value <= low if strict else value < low):
        raise ConfigError(f"{key} must be {'>' if strict else '>='} {low:g}, got {value!r}")
    return float(value)


def point(key: str, value: Any) -> tuple[float, float]:
    """A pair of finite numbers ``[x, y]`` [m] as a tuple of floats."""
    if (
        not isinstance(value, list | tuple | np.ndarray)
        or len(value) != 2
        or not all(_is_real(x) and math.isfinite(x) for x in value)
    ):
        raise ConfigError(f"{key} must be a pair of finite numbers [x, y] in m, got {value!r}")
    return (float(value[0]), float(value[1]))


def choice(key: str, value: Any, allowed: tuple | Mapping) -> Any:
    """``value`` if it is one of ``allowed``; with a mapping, the value it maps to."""
    if isinstance(value, str | int) and not isinstance(value, bool) and value in allowed:
        return allowed[value] if isinstance(allowed, Mapping) else value
    names = ", ".join(repr(a) for a in allowed)
    raise ConfigError(f"{key} must be one of {names}, got {value!r}")
