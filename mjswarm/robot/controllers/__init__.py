"""Speed controllers of Section IV: one module per kind, each registered in
:mod:`mjswarm.robot.kinds`: :mod:`~mjswarm.robot.controllers.pid` (eq. 13) and
:mod:`~mjswarm.robot.controllers.smc` (eqs. 14-21). What they share (the protocol, input checks)
is in :mod:`~mjswarm.robot.controllers.common`.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any

from mjswarm.robot import kinds
from mjswarm.robot.controllers.common import SpeedController
from mjswarm.robot.controllers.pid import (
    DERIVATIVE_STARTS,
    DERIVATIVES,
    PID,
    TableIRow,
    pid_force,
)
from mjswarm.robot.controllers.smc import (
    SWITCHING_NORMS,
    SWITCHINGS,
    SlidingMode,
    TableIIRow,
    smc_force,
    switching_force,
    switching_value,
)

__all__ = [
    "DERIVATIVES",
    "DERIVATIVE_STARTS",
    "PID",
    "SWITCHINGS",
    "SWITCHING_NORMS",
    "SlidingMode",
    "SpeedController",
    "TableIRow",
    "TableIIRow",
    "make_controller",
    "pid_force",
    "smc_force",
    "switching_force",
    "switching_value",
]


def make_controller(kind: str, **params: Any):
    """Build a registered controller by name (``"pid"``, ``"smc"``, ...).

    Raises:
        ConfigError: unknown ``kind`` or a bad parameter value.
        TypeError: keyword arguments the chosen controller does not take (named in the message).
    """
    cls = kinds.get("controller", kind).params
    allowed = [f.name for f in fields(cls) if f.name != "kind"]
    unknown = [k for k in params if k not in allowed]
    if unknown:
        raise TypeError(
            f"make_controller({kind!r}) got unexpected keyword argument(s) "
            f"{', '.join(repr(k) for k in unknown)}; allowed: {', '.join(allowed)}"
        )
    return cls(**params)
