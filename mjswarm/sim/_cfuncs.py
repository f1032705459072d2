"""The C callbacks themselves, in variants (:data:`BUILDERS`: the point mass or the wheels, in
a perfect or an imperfect world), each compiled when first built (by
:func:`mjswarm.sim.engine.callbacks`, which binds the registry's dispatch and points numba's
cache at the right folder first): a variant holds only its own world's code, so that the
first run of the paper's scenario compiles the point mass in a perfect world alone.

The byte offsets of ``mjData``'s fields are module constants, baked into the compiled code (their
values are part of the cache folder's digest).
"""

from __future__ import annotations

import functools

import numba
from numba import carray, types
from numba.core.extending import intrinsic

from mjswarm.robot import onboard, wheels
from mjswarm.robot.jit import jit
from mjswarm.sim import offsets, samples

_O = offsets.offsets()
QPOS, QVEL, CTRL, QFRC, USERDATA = (_O[k] for k in ("qpos", "qvel", "ctrl", "qfrc_passive",
                                                    "userdata"))  # fmt: skip
TIME, NCON, CONTACT = _O["time"], _O["ncon"], _O["contact"]
STRIDE, GEOM1, GEOM2 = _O["contact_stride"], _O["contact_geom1"], _O["contact_geom2"]
CONTACTS, HEADING = samples.CONTACTS, samples.HEADING
BUF_ADDR, BUF_ROWS, EVERY, SAMPLE, SIZE = (samples.BUF_ADDR, samples.BUF_ROWS, samples.EVERY,
                                           samples.SAMPLE, samples.SIZE)  # fmt: skip


def _pointer(to):
    @intrinsic
    def cast(typingctx, address):
        sig = types.CPointer(to)(types.intp)

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(types.CPointer(to)))

        return sig, codegen

    return cast


_f64 = _pointer(types.float64)
_i64 = _pointer(types.int64)
_i32 = _pointer(types.int32)


@numba.njit(cache=True)
def _address(d, offset):
    return carray(_i64(d + offset), 1)[0]


@numba.njit(cache=True)
def _userdata(d):
    """The world's memory, or an empty array when it is not ours (never written, or reset by
    MuJoCo after a bad state)."""
    base = _address(d, USERDATA)
    head = carray(_f64(base), onboard.HEADER)
    if head[onboard.MAGIC] != onboard.MAGIC_VALUE:
        return head[:0]
    return carray(_f64(base), int(head[SIZE]))


@numba.njit(cache=True)
def _record(ud, d, t, pos, vel, n):
    k = int(ud[SAMPLE])
    ud[SAMPLE] = k + 1
    if k % int(ud[EVERY]) != 0:
        return
    headings = int(ud[HEADING])  # N for a wheeled plant (its headings end the row), else 0
    width = 1 + 8 * n + 1 + 2 * CONTACTS + headings
    rows = int(ud[BUF_ROWS])
    buf = carray(_f64(int(ud[BUF_ADDR])), 1 + rows * width)
    row = int(buf[0])
    if row >= rows:
        ud[onboard.STATUS] = float(int(ud[onboard.STATUS]) | onboard.STATUS_OVERFLOW)
        return
    at = 1 + row * width
    buf[at] = t
    at += 1
    v_last = int(ud[onboard.OFF_VREF])
    u_last = int(ud[onboard.OFF_U])
    for i in range(n):
        for a in range(2):
            buf[at + 2 * i + a] = pos[i, a]
            buf[at + 2 * n + 2 * i + a] = vel[i, a]
            buf[at + 4 * n + 2 * i + a] = ud[v_last + 2 * i + a]
            buf[at + 6 * n + 2 * i + a] = ud[u_last + 2 * i + a]
    at += 8 * n
    ncon = carray(_i32(d + NCON), 1)[0]
    contacts = _address(d, CONTACT)
    kept = 0  # contacts with the floor (geom 0: wheels, casters) are not collisions
    for c in range(ncon):
        g1 = carray(_i32(contacts + c * STRIDE + GEOM1), 1)[0]
        g2 = carray(_i32(contacts + c * STRIDE + GEOM2), 1)[0]
        if g1 == samples.FLOOR or g2 == samples.FLOOR:
            continue
        if kept < CONTACTS:
            buf[at + 1 + 2 * kept] = g1
            buf[at + 2 + 2 * kept] = g2
        kept += 1
    buf[at] = kept
    if headings:  # what wheels.sense found in this call
        yaw = wheels.array_at(ud, n, 6)
        at += 1 + 2 * CONTACTS
        for i in range(n):
            buf[at + i] = ud[yaw + 2 * i]
    buf[0] = row + 1


@jit
def _control(d, perfect, imperfect, point_mass, wheeled):
    """One control call on the world ``d``. The flags are ``True`` or ``None``, constants of
    the variant, one of each pair ``None``: numba prunes the ``None`` one's branches before
    typing. A world of another variant is left alone, with bit ``onboard.STATUS_VARIANT`` of
    its status."""
    ud = _userdata(d)
    if ud.size == 0:
        return
    if (ud[onboard.IMPERFECT] > 0.0) != (imperfect is not None) or (
            ud[onboard.PLANT] > 0.0) != (wheeled is not None):  # fmt: skip
        ud[onboard.STATUS] = float(int(ud[onboard.STATUS]) | onboard.STATUS_VARIANT)
        return
    n = int(ud[onboard.N])
    ctrl = carray(_f64(_address(d, CTRL)), 2 * n)
    t = carray(_f64(d + TIME), 1)[0]
    if point_mass is not None:
        pos = carray(_f64(_address(d, QPOS)), (n, 2))
        vel = carray(_f64(_address(d, QVEL)), (n, 2))
        new = onboard.step(ud, t, pos, vel, ctrl, perfect, imperfect)
    if wheeled is not None:  # the loop runs on the points ahead (robot.wheels), or held wheels
        base = _address(d, USERDATA)
        qpos = carray(_f64(_address(d, QPOS)), wheels.NQ * n)
        qvel = carray(_f64(_address(d, QVEL)), wheels.NV * n)
        held = wheels.sense(ud, qpos, qvel)
        if held:
            new = wheels.held(ud, t, qvel, ctrl, wheels.arrays(ud, n)[0], n, held)
        else:
            pos = carray(_f64(base + 8 * wheels.array_at(ud, n, 2)), (n, 2))
            vel = carray(_f64(base + 8 * wheels.array_at(ud, n, 3)), (n, 2))
            out = carray(_f64(base + 8 * wheels.array_at(ud, n, 4)), 2 * n)
            new = onboard.step(ud, t, pos, vel, out, perfect, imperfect)
            wheels.torques(ud, qvel, ctrl)
        pos = carray(_f64(base + 8 * wheels.array_at(ud, n, 0)), (n, 2))  # chassis centres
        vel = carray(_f64(base + 8 * wheels.array_at(ud, n, 1)), (n, 2))
    if new:
        _record(ud, d, t, pos, vel, n)


@jit
def _passive(d, point_mass, wheeled):
    ud = _userdata(d)
    if ud.size == 0 or (ud[onboard.PLANT] > 0.0) != (wheeled is not None):
        return
    n = int(ud[onboard.N])
    if point_mass is not None:
        vel = carray(_f64(_address(d, QVEL)), (n, 2))
        onboard.friction(ud, vel, carray(_f64(_address(d, QFRC)), 2 * n))
    if wheeled is not None:  # the chassis drag
        qvel = carray(_f64(_address(d, QVEL)), wheels.NV * n)
        wheels.friction(ud, qvel, carray(_f64(_address(d, QFRC)), wheels.NV * n))


# --- the variants, each compiled (or loaded from the cache) on first use -------------------------
# One function each, spelt out: numba caches a cfunc by its own source lines.
_SIG = types.void(types.intp, types.intp)


def _point_mass():
    @numba.cfunc(_SIG, cache=True, error_model="numpy")
    def control_point_mass(m, d):
        _control(d, True, None, True, None)

    return control_point_mass, _passive_point_mass()


def _imperfect():
    @numba.cfunc(_SIG, cache=True, error_model="numpy")
    def control_imperfect(m, d):
        _control(d, None, True, True, None)

    return control_imperfect, _passive_point_mass()


def _wheeled():
    @numba.cfunc(_SIG, cache=True, error_model="numpy")
    def control_wheeled(m, d):
        _control(d, True, None, None, True)

    return control_wheeled, _passive_wheeled()


def _wheeled_imperfect():
    @numba.cfunc(_SIG, cache=True, error_model="numpy")
    def control_wheeled_imperfect(m, d):
        _control(d, None, True, None, True)

    return control_wheeled_imperfect, _passive_wheeled()


@functools.cache
def _passive_point_mass():
    @numba.cfunc(_SIG, cache=True, error_model="numpy")
    def passive_point_mass(m, d):
        _passive(d, True, None)

    return passive_point_mass


@functools.cache
def _passive_wheeled():
    @numba.cfunc(_SIG, cache=True, error_model="numpy")
    def passive_wheeled(m, d):
        _passive(d, None, True)

    return passive_wheeled


BUILDERS = {"point_mass": _point_mass, "imperfect": _imperfect, "wheeled": _wheeled,
            "wheeled_imperfect": _wheeled_imperfect}  # fmt: skip


def build(variant, offsets, contacts):
    """The compiled ``(control, passive)`` of ``variant`` (a key of :data:`BUILDERS`; the
    arguments are checked against the constants)."""
    assert offsets == _O and contacts == CONTACTS
    return BUILDERS[variant]()
