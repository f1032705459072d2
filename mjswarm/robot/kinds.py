"""The registry of kinds: every potential field, speed controller and plant is one module that
registers its name, its parameter dataclass and its kernels here, whether it ships with mjswarm
or comes from a plugin (an entry point of group ``mjswarm.kinds``, a scenario's ``plugins``,
``--plugin`` or ``$MJSWARM_PLUGINS``). The contract a kind fulfils, with a walk-through:
``docs/extending.md``.

The built-in kinds register themselves when :mod:`mjswarm.robot` is imported, plugins when
:mod:`mjswarm.robot.plugins` imports them (the first time the registry is read, for entry
points and ``$MJSWARM_PLUGINS``).
"""

from __future__ import annotations

import dataclasses
import types
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from mjswarm.checks import ConfigError
from mjswarm.robot.jit import jit
from mjswarm.robot.plugins import (  # noqa: F401 - part of the registry's interface
    ENTRY_POINT_GROUP,
    PLUGINS_VARIABLE,
    load_plugin,
    load_plugins,
    plugin_path,
)

FAMILIES = ("field", "controller", "plant")

# What a kind of each family brings: its parameters' fields, their methods (the NumPy
# reference) and the scalar kernels of the compiled law, with their signatures.
# A plant brings the point-mass words of the compiled law (``pack``) and no generated kernels:
# the drive of a wheeled plant is its own branch of the C callbacks (mjswarm.robot.wheels).
PARAMS = {
    "field": ("kind", "sensing_range", "d_lim_obstacle"),
    "controller": ("kind",),
    "plant": ("kind", "mass", "radius", "friction", "max_force", "max_speed", "speed_limit"),
}
METHODS = {"field": ("reference",), "controller": ("initial_state", "force"), "plant": ("pack",)}
KERNELS = {
    "field": {
        "target_gain": "(d, p) -> (g, dg)",
        "obstacle_gain": "(d, p) -> (g, dg, active)",
        "neighbour_gain": "(d, p) -> (g, dg)",
    },
    "controller": {"force": "(vx, vy, rx, ry, dx, dy, state, pending, i, dt, p) -> (ux, uy)"},
    "plant": {},
}


@dataclass(frozen=True)
class Kind:
    """One registered field, controller or plant.

    Attributes:
        family: ``"field"``, ``"controller"`` or ``"plant"``.
        name: the ``kind`` key of its scenario section (``"elkilany2020"``, ``"pid"``).
        params: the frozen parameter dataclass (the scenario section); ``params()`` is the default.
        summary: one line for ``--help`` and reports.
        doc: the docs page with its equations, readings and numbers (``docs/...md``).
        pack: ``pack(params, context) -> floats``: the parameters of the compiled law, flat
            (``context`` is the formation's ``d_des`` [m] for a field, the plant for a
            controller); ``None`` for a kind that runs on the NumPy backend only.
        kernels: the scalar kernels of the compiled law by name (:data:`KERNELS`), plain
            functions that numba compiles; ``None`` together with ``pack``.
        code: the kind's number in the compiled law's dispatch, given by :func:`register`.
    """

    family: str
    name: str
    params: type
    summary: str
    doc: str
    pack: Callable | None = None
    kernels: Mapping[str, Callable] | None = None
    code: int = -1

    @property
    def compiled(self) -> bool:
        """Whether the kind has compiled kernels (else: NumPy backend only)."""
        return self.kernels is not None


_KINDS: dict[str, dict[str, Kind]] = {family: {} for family in FAMILIES}
_CODES: dict[tuple[str, str], int] = {}  # codes are never reused within a process


def register(kind: Kind) -> Kind:
    """Check ``kind`` and add it to the registry (its module calls this on import); returns it
    with its :attr:`Kind.code` and its kernels marked for compilation.

    Raises:
        ConfigError: a missing or mistyped attribute (named with the kind), or a name taken by
            other parameters.
    """
    where = f"{kind.family} kind {kind.name!r}"
    if kind.family not in FAMILIES:
        raise ConfigError(f"kind {kind.name!r}: family must be one of {FAMILIES}, got "
                          f"{kind.family!r}")  # fmt: skip
    if not isinstance(kind.name, str) or not kind.name.isidentifier():
        raise ConfigError(f"{kind.family} kind name must be an identifier, got {kind.name!r}")
    _check_params(where, kind)
    kernels = _check_kernels(where, kind)
    table = _KINDS[kind.family]
    old = table.get(kind.name)
    if old is not None and not _same_class(old.params, kind.params):  # a reload is the same
        raise ConfigError(f"{where} is registered already (by {old.params.__module__})")
    code = _CODES.setdefault((kind.family, kind.name), len(
        [k for k in _CODES if k[0] == kind.family]))  # fmt: skip
    kind = dataclasses.replace(kind, kernels=kernels, code=code)
    table[kind.name] = kind
    return kind


def _same_class(a: type, b: type) -> bool:
    return (a.__module__, a.__qualname__) == (b.__module__, b.__qualname__)


def _check_params(where: str, kind: Kind) -> None:
    cls = kind.params
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        raise ConfigError(f"{where}: params must be a dataclass, got {cls!r}")
    if not cls.__dataclass_params__.frozen:
        raise ConfigError(f"{where}: params {cls.__name__} must be frozen "
                          f"(@dataclass(frozen=True))")  # fmt: skip
    names = {f.name for f in dataclasses.fields(cls)}
    for attr in PARAMS[kind.family]:
        if attr not in names:
            need = ", ".join(PARAMS[kind.family])
            raise ConfigError(f"{where}: params {cls.__name__} has no field {attr!r} (every "
                              f"{kind.family}'s parameters need {need})")  # fmt: skip
    for attr in METHODS[kind.family]:
        if not callable(getattr(cls, attr, None)):
            raise ConfigError(f"{where}: params {cls.__name__} has no method {attr!r} (the "
                              f"NumPy reference: docs/extending.md)")  # fmt: skip
    for attr in ("summary", "doc"):
        if not isinstance(getattr(kind, attr), str):
            raise ConfigError(f"{where}: {attr} must be a string, got {getattr(kind, attr)!r}")


def _check_kernels(where: str, kind: Kind) -> dict[str, Callable] | None:
    if kind.kernels is None and kind.pack is None:
        return None
    if kind.kernels is None or kind.pack is None:
        raise ConfigError(f"{where}: give both pack and kernels (compiled), or neither (NumPy "
                          f"backend only)")  # fmt: skip
    if not callable(kind.pack):
        raise ConfigError(f"{where}: pack must be a function, got {kind.pack!r}")
    if not isinstance(kind.kernels, Mapping):
        raise ConfigError(f"{where}: kernels must be a mapping of name to function, got "
                          f"{type(kind.kernels).__name__}")  # fmt: skip
    wanted = KERNELS[kind.family]
    unknown = sorted(set(kind.kernels) - set(wanted))
    if unknown:
        raise ConfigError(f"{where}: unknown kernel {unknown[0]!r}; a {kind.family} has "
                          f"{', '.join(wanted)}")  # fmt: skip
    out = {}
    for name, signature in wanted.items():
        function = kind.kernels.get(name)
        if function is None:
            raise ConfigError(f"{where}: kernels has no {name!r} {signature}")
        if not callable(function) or not hasattr(function, "__code__"):
            raise ConfigError(f"{where}: kernel {name!r} must be a plain Python function "
                              f"{signature}, got {function!r}")  # fmt: skip
        out[name] = _marked(function, set())
    return out


def _marked(function: Callable, seen: set) -> Callable:
    """``function`` marked for compilation, and so are the plain functions of its own module
    that it calls (a kernel's helpers need no decorator either)."""
    seen.add(function)
    for name in function.__code__.co_names:
        helper = function.__globals__.get(name)
        if (isinstance(helper, types.FunctionType) and helper not in seen
                and helper.__module__ == function.__module__):  # fmt: skip
            function.__globals__[name] = _marked(helper, seen)
    return jit(function)


def unregister(family: str, name: str) -> None:
    """Remove a kind (for tests that register a toy kind); its code stays taken."""
    _KINDS[family].pop(name, None)


def names(family: str) -> tuple[str, ...]:
    """The registered kind names of ``family``, in registration order."""
    load_plugins()
    return tuple(_KINDS[family])


def registered(family: str) -> tuple[Kind, ...]:
    """The registered kinds of ``family``, in registration order."""
    load_plugins()
    return tuple(_KINDS[family].values())


def get(family: str, name: object) -> Kind:
    """The kind ``name`` of ``family``, or a :class:`ConfigError` listing the registered ones."""
    load_plugins()
    kind = _KINDS[family].get(name) if isinstance(name, str) else None
    if kind is None:
        allowed = ", ".join(repr(n) for n in _KINDS[family])
        raise ConfigError(f"{family}.kind must be one of {allowed}, got {name!r}")
    return kind


def of(params: object) -> Kind:
    """The registered kind whose parameter dataclass ``params`` is an instance of."""
    for table in _KINDS.values():
        for kind in table.values():
            if type(params) is kind.params:
                return kind
    raise TypeError(f"{type(params).__name__} is not a registered kind's parameters")
