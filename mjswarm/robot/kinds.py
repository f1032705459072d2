"""The registry of kinds: every potential field and every speed controller is one module that
registers itself here with its name, its parameter dataclass and its kernels.

A kind's parameter dataclass is frozen, in SI units, validated once in ``__post_init__`` (raising
:class:`mjswarm.checks.ConfigError`), and *is* the scenario's ``[field]`` or ``[controller]``
section: ``kind = "smc"`` selects :class:`~mjswarm.robot.controllers.smc.SlidingMode`, whose
fields are the section's keys. CLI choices, sweeps, reports and docs read :func:`names` and
:func:`get`. Adding a kind is one module that calls :func:`register`, plus its test.

Kernels:

- the parameter object's own methods are the plain NumPy kernels (the readable reference
  backend): a field's ``reference(pos, vel, target, obstacles, *, d_des)``, a controller's
  ``initial_state(n)`` and ``force(state, vel, v_ref, dv_ref, dt)``;
- ``pack(params, context) -> (code, floats)`` gives the compiled law (:mod:`mjswarm.robot.law`)
  the kernel's number and its parameters as flat float64; a kind without it (``pack=None``) has
  no compiled kernel and runs on the NumPy backend only.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from mjswarm.checks import ConfigError

FAMILIES = ("field", "controller")


@dataclass(frozen=True)
class Kind:
    """One registered field or controller.

    Attributes:
        family: ``"field"`` or ``"controller"``.
        name: the ``kind`` key of its scenario section (``"elkilany2020"``, ``"pid"``).
        params: the frozen parameter dataclass (the scenario section); ``params()`` is the default.
        summary: one line for ``--help`` and reports.
        doc: the docs page with its equations, readings and numbers.
        pack: ``pack(params, context) -> (code, floats)``: the compiled law's kernel number and
            parameters (``context`` is the formation's ``d_des`` [m] for a field, the plant for a
            controller); ``None`` for a kind with no compiled kernel.
    """

    family: str
    name: str
    params: type
    summary: str
    doc: str
    pack: Callable | None = None


_KINDS: dict[str, dict[str, Kind]] = {family: {} for family in FAMILIES}


def register(kind: Kind) -> Kind:
    """Add ``kind`` to the registry (its module calls this on import).

    Raises:
        ValueError: an unknown family, or a name already taken by other parameters.
    """
    if kind.family not in FAMILIES:
        raise ValueError(f"kind family must be one of {FAMILIES}, got {kind.family!r}")
    table = _KINDS[kind.family]
    old = table.get(kind.name)
    if old is not None and old.params is not kind.params:
        raise ValueError(f"{kind.family} kind {kind.name!r} is registered already")
    table[kind.name] = kind
    return kind


def unregister(family: str, name: str) -> None:
    """Remove a kind (for tests that register a toy kind)."""
    _KINDS[family].pop(name, None)


def names(family: str) -> tuple[str, ...]:
    """The registered kind names of ``family``, in registration order."""
    _load_builtin()
    return tuple(_KINDS[family])


def get(family: str, name: object) -> Kind:
    """The kind ``name`` of ``family``, or a :class:`ConfigError` listing the registered ones."""
    _load_builtin()
    kind = _KINDS[family].get(name) if isinstance(name, str) else None
    if kind is None:
        allowed = ", ".join(repr(n) for n in _KINDS[family])
        raise ConfigError(f"{family}.kind must be one of {allowed}, got {name!r}")
    return kind


def of(params: object) -> Kind:
    """The registered kind whose parameter dataclass ``params`` is an instance of."""
    _load_builtin()
    for table in _KINDS.values():
        for kind in table.values():
            if type(params) is kind.params:
                return kind
    raise TypeError(f"{type(params).__name__} is not a registered kind's parameters")


def _load_builtin() -> None:
    """Import the built-in kinds (each module registers itself)."""
    import mjswarm.robot.controllers  # noqa: F401
    import mjswarm.robot.fields  # noqa: F401
