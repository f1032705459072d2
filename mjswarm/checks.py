"""Validation shared by every layer: :class:`ConfigError` and the checks that raise it.

Every message is one line naming the key, the value and what is allowed.
"""

from __future__ import annotations

import math
from typing import Any


class ConfigError(ValueError):
    """A bad configuration value; the message is one line naming the key and what is allowed."""


def _finite(key: str, value: float, *, low: float | None = None, strict: bool = True) -> None:
    if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
        raise ConfigError(f"{key} must be a finite number, got {value!r}")
    if low is not None and (value <= low if strict else value < low):
        sign = ">" if strict else ">="
        raise ConfigError(f"{key} must be {sign} {low:g}, got {value!r}")


def _point(key: str, value: Any) -> tuple[float, float]:
    if (
        not isinstance(value, list | tuple)
        or len(value) != 2
        or not all(
            isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
            for x in value
        )
    ):
        raise ConfigError(f"{key} must be a pair of finite numbers [x, y] in m, got {value!r}")
    return (float(value[0]), float(value[1]))


def _choice(key: str, value: Any, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        names = ", ".join(repr(a) for a in allowed)
        raise ConfigError(f"{key} must be one of {names}, got {value!r}")
