"""Every robot's on-board loop as scalar loops over one float64 array, the world's memory: what
MuJoCo's C callbacks run (:mod:`mjswarm.sim.engine` compiles them with numba ``@cfunc``).

The NumPy kernels of the kind modules are the readable reference; this loop computes the same
equations per robot and per pair with the kinds' scalar gains (``target_gain``, ``obstacle_gain``,
``neighbour_gain``, ``scalar_force``), and the tests hold the two to agree within 1e-9 m on full
runs. Scalar loops allocate nothing and compile in seconds.

The world's memory (``MjData.userdata``, float64) holds everything the loop needs, so that the
callbacks are reentrant (many worlds on threads): a header of :data:`HEADER` words (names below;
integers stored exactly as floats), then the packed field and controller parameters, the
obstacles (M, 2), the committed and the pending controller state (S, N, 2 each), the last
reference velocity and force (N, 2 each), scratch space for the field (N, 4), with a finite
sensing range the cell grids (below), and the held rows (N, 4) that replace the field when the
header word ``SOURCE`` says so (:func:`hold`). :func:`layout` computes the offsets, :func:`write`
fills it. Sensing within a finite range uses the cell grids of :mod:`mjswarm.robot.grid`.

An imperfect world (sensing noise, dropout, update period, latency, the drive's bias and factor,
faults: :mod:`mjswarm.robot.impaired`) adds its block at the end, at the offset header word
``IMPERFECT`` holds (0: a perfect world, which runs the same arithmetic as before). Then the field
sees the sensed positions and velocities, each link's factor, and the drive the impaired force.

Per call at time ``t`` (MuJoCo also calls the callbacks from ``mj_forward``): when ``t`` differs
from the time of the committed state, the pending state of the previous step is committed first;
then ``v_ref = clip(field)``, ``u = drive(controller)`` from the committed state into the pending
one. So the state advances exactly once per physics step and repeated calls are idempotent.
Non-finite forces or references set bit :data:`STATUS_NONFINITE` of the status word, which the
simulation checks after every chunk of steps (a C callback cannot raise).
"""

from __future__ import annotations

import math

import numpy as np

from mjswarm.robot import dispatch, impaired, walls
from mjswarm.robot.fields.common import NO_SHAPES, SHAPE_WORDS
from mjswarm.robot.grid import (  # noqa: F401 - the grid's names, as before the split
    BUCKETS,
    CELL,
    CELL_LIMIT,
    CELL_MARGIN,
    D_MIN,
    HASH_X,
    HASH_Y,
    NO_BLOCK,
    O_BUCKETS,
    OBSTACLE_GRID_MIN,
    OFF_GRID,
    _pair_terms,
    bucket_of,
    buckets,
    build_grid,
    cell_of,
    field_grid,
)
from mjswarm.robot.jit import jit

MAGIC_VALUE = 7170675.0  # "mjs": the header was written by write() and not reset by MuJoCo
STATUS_NONFINITE = 1  # a force or reference velocity was not finite
# set by the callbacks around the loop (mjswarm.sim._cfuncs):
STATUS_OVERFLOW = 2  # a sample did not fit the buffer (never, when the simulation sizes chunks)
STATUS_VARIANT = 4  # the callbacks in place are another variant's (never, under World.callbacks)

# header words
MAGIC, STATUS, N, M, FIELD_CODE, CTRL_CODE, DT, STATE_TIME = range(8)
SENSING, FRICTION, MASS, MAX_FORCE, MAX_SPEED, SPEED_LIMIT, TARGET_X, TARGET_Y = range(8, 16)
S_ROWS, OFF_FIELD_P, OFF_CTRL_P, OFF_OBST, OFF_STATE, OFF_PENDING, OFF_VREF, OFF_U = range(16, 24)
OFF_SCRATCH = 24
USER = 25  # words 25..31 belong to the simulation (recording buffer, sample counter)
# words 32..35 are the cell grids' (mjswarm.robot.grid: OFF_GRID, BUCKETS, O_BUCKETS, CELL)
SOURCE, OFF_HELD = 36, 37  # where v_ref comes from (below) and the held array (N, 4)
IMPERFECT = 38  # the imperfect world's block (mjswarm.robot.impaired), 0 for a perfect one
PLANT = 39  # the wheels' block (mjswarm.robot.wheels), 0 for the point mass
K_SHAPES = 40  # walls and boxes (K, 6) after the obstacles (mjswarm.robot.walls), 0: none
HEADER = 41

# --- the source of v_ref (header word SOURCE), for the environment and the step study --------
# SOURCE_FIELD: the field, clipped to max_speed (written by write()); SOURCE_VELOCITY: the held
# (N, 4) rows (v_ref_x, v_ref_y, dv_ref_x, dv_ref_y) [m/s, m/s^2] written by Python (hold(),
# taken as they are: no clip) and tracked by the controller; SOURCE_FORCE: the held rows' first
# two columns are the force [N], through drive() without the controller (v_ref recorded as 0).
SOURCE_FIELD, SOURCE_VELOCITY, SOURCE_FORCE = 0, 1, 2


def layout(
    n_robots: int,
    n_obstacles: int,
    state_rows: int,
    n_field_p: int,
    n_ctrl_p: int,
    sensing_range: float = math.inf,
    imperfect: int = 0,
    wheels: int = 0,
    n_shapes: int = 0,
):
    """``(offsets, size)``: the offsets of the arrays after the header and the total size of the
    world's memory in float64 words. A finite ``sensing_range`` [m] adds the robots' grid (bucket
    heads, ``next``, cells (N, 2)) and, from :data:`OBSTACLE_GRID_MIN` obstacles on, the
    obstacles' grid (the same three arrays); ``imperfect`` words the imperfect world's block,
    ``wheels`` the wheeled plant's (:mod:`mjswarm.robot.wheels`); ``n_shapes`` walls and boxes
    (K, 6) right after the obstacles."""
    grid = math.isfinite(sensing_range)
    obstacle_grid = grid and n_obstacles >= OBSTACLE_GRID_MIN
    n, m = n_robots, n_obstacles
    offsets, at = {}, HEADER
    for name, size in (
        ("field_p", n_field_p),
        ("ctrl_p", n_ctrl_p),
        ("obstacles", 2 * n_obstacles),
        ("shapes", SHAPE_WORDS * n_shapes),
        ("state", 2 * state_rows * n_robots),
        ("pending", 2 * state_rows * n_robots),
        ("v_ref", 2 * n_robots),
        ("u", 2 * n_robots),
        ("scratch", 4 * n_robots),
        ("head", buckets(n) if grid else 0),
        ("next", n if grid else 0),
        ("cell", 2 * n if grid else 0),
        ("o_head", buckets(m) if obstacle_grid else 0),
        ("o_next", m if obstacle_grid else 0),
        ("o_cell", 2 * m if obstacle_grid else 0),
        ("held", 4 * n),
        ("imperfect", imperfect),
        ("wheels", wheels),
    ):
        offsets[name] = at
        at += size
    return offsets, at


def layout_of(law, n_robots: int):
    """:func:`layout` for the packed law ``law`` (a :class:`mjswarm.robot.law.Law`)."""
    field_p, ctrl_p, _ = law.packed
    state_rows = law.initial_state(n_robots).shape[0]
    imperfect = law.imperfection.size() if law.imperfection is not None else 0
    wheels = law.wheels.size(n_robots) if law.wheels is not None else 0
    return layout(n_robots, len(law.obstacles), state_rows, len(field_p), len(ctrl_p),
                  law.sensing_range, imperfect, wheels, len(law.shapes))  # fmt: skip


def size(law, n_robots: int) -> int:
    """The words of world memory the packed law ``law`` needs for ``n_robots`` robots."""
    return layout_of(law, n_robots)[1]


def offsets_of(law, n_robots: int) -> dict[str, int]:
    """The offsets of the arrays of :func:`layout` for ``law`` and ``n_robots`` robots."""
    return layout_of(law, n_robots)[0]


def write(ud: np.ndarray, law, n_robots: int, dt: float) -> None:
    """Fill the world's memory ``ud`` (from :func:`layout`) for the packed law ``law`` (a
    :class:`mjswarm.robot.law.Law`) of ``n_robots`` robots and physics step ``dt`` [s]."""
    field_p, ctrl_p, plant_p = law.packed
    state = law.initial_state(n_robots)
    offsets, words = layout_of(law, n_robots)
    if ud.shape != (words,):
        raise ValueError(f"userdata must have {words} words for this law, got {ud.shape}")
    ud[:] = 0.0
    ud[N], ud[M], ud[DT], ud[STATE_TIME] = n_robots, len(law.obstacles), dt, -math.inf
    ud[FIELD_CODE], ud[CTRL_CODE], ud[SENSING] = law.field_code, law.ctrl_code, law.sensing_range
    ud[FRICTION : SPEED_LIMIT + 1] = plant_p
    ud[TARGET_X : TARGET_Y + 1] = law.target
    ud[S_ROWS] = state.shape[0]
    for word, name in ((OFF_FIELD_P, "field_p"), (OFF_CTRL_P, "ctrl_p"), (OFF_OBST, "obstacles"),
                       (OFF_STATE, "state"), (OFF_PENDING, "pending"), (OFF_VREF, "v_ref"),
                       (OFF_U, "u"), (OFF_SCRATCH, "scratch")):  # fmt: skip
        ud[word] = offsets[name]
    o = offsets
    ud[o["field_p"] : o["field_p"] + len(field_p)] = field_p
    ud[o["ctrl_p"] : o["ctrl_p"] + len(ctrl_p)] = ctrl_p
    ud[o["obstacles"] : o["shapes"]] = law.obstacles.ravel()
    ud[o["shapes"] : o["state"]] = law.shapes.ravel()
    ud[K_SHAPES] = len(law.shapes)
    ud[o["state"] : o["pending"]] = state.ravel()
    ud[o["pending"] : o["v_ref"]] = state.ravel()
    if math.isfinite(law.sensing_range):
        ud[OFF_GRID], ud[BUCKETS] = o["head"], o["next"] - o["head"]
        ud[CELL] = max(law.sensing_range, D_MIN) * (1.0 + CELL_MARGIN)
        ud[O_BUCKETS] = o["o_next"] - o["o_head"]
        if ud[O_BUCKETS] > 0:  # the obstacles' static grid
            m = len(law.obstacles)
            o_next, o_cell = ud[o["o_next"] : o["o_cell"]], ud[o["o_cell"] : o["o_cell"] + 2 * m]
            build_grid(law.obstacles, 1.0 / ud[CELL], ud[o["o_head"] : o["o_next"]], o_next,
                       o_cell.reshape(m, 2))  # fmt: skip
    ud[SOURCE], ud[OFF_HELD] = SOURCE_FIELD, o["held"]
    if law.imperfection is not None:
        ud[IMPERFECT] = o["imperfect"]
        law.imperfection.write(ud[o["imperfect"] :])
    if law.wheels is not None:
        ud[PLANT] = o["wheels"]
        law.wheels.write(ud[o["wheels"] : words])
    ud[MAGIC] = MAGIC_VALUE


def hold(ud: np.ndarray, source: int, rows) -> None:
    """Make the world's memory ``ud`` (of :func:`write`) take ``v_ref`` from ``source`` with the
    held ``rows`` (N, 4) [m/s, m/s^2 or N] (``None``: zeros)."""
    at, n = int(ud[OFF_HELD]), int(ud[N])
    ud[at : at + 4 * n] = 0.0 if rows is None else np.asarray(rows, dtype=float).reshape(4 * n)
    ud[SOURCE] = source


# --- the field, per robot ---------------------------------------------------------------------


@jit
def field(code, pos, vel, tx, ty, obstacles, n_obstacles, sensing, p, out, imp=NO_BLOCK,
          shapes=NO_SHAPES):  # fmt: skip
    """Every robot's reference velocity [m/s] and its derivative along the current velocities
    [m/s^2] into ``out`` (N, 4) as ``(vx, vy, dvx, dvy)``: the radial sums of
    ``mjswarm.robot.fields.common``, each neighbour pair evaluated once (its gain is symmetric)
    and added to both robots, so every robot still sums its neighbours in index order. An
    imperfect world's block ``imp`` scales every sensed distance and drops lost links. Walls
    and boxes ``shapes`` (K, 6) are sensed at their nearest points (:mod:`mjswarm.robot.walls`)."""
    dispatch.field_all(code, pos, vel, tx, ty, obstacles, n_obstacles, sensing, p, out, imp, shapes)


@jit  # one copy per kind: dispatch.specialise
def field_all(code, pos, vel, tx, ty, obstacles, n_obstacles, sensing, p, out, imp, shapes):
    """:func:`field`, one copy per kind."""
    n = pos.shape[0]
    for i in range(n):
        px, py, vx, vy = pos[i, 0], pos[i, 1], vel[i, 0], vel[i, 1]
        v0 = v1 = w0 = w1 = 0.0
        for j in range(n_obstacles + 1):
            if j == 0:
                rx, ry = px - tx, py - ty
            else:
                rx, ry = px - obstacles[j - 1, 0], py - obstacles[j - 1, 1]
            d = math.sqrt(rx * rx + ry * ry)
            if d <= D_MIN or (j > 0 and d > sensing):
                continue
            if imp is not None:
                f = impaired.point(imp, min(j, 1), i, max(j - 1, 0))
                rx, ry, d = f * rx, f * ry, f * d
            g, dg, active = dispatch.point_gain(0 if j == 0 else 1, code, d, p)
            if active:
                radial = dg * (rx * vx + ry * vy) / d
                v0 += g * rx
                v1 += g * ry
                w0 += g * vx + radial * rx
                w1 += g * vy + radial * ry
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = v0, v1, w0, w1
    if shapes.shape[0] > 0:  # walls and boxes (h8-walls)
        walls.add_shapes(code, pos, vel, shapes, n_obstacles, sensing, p, out, imp)
    for i in range(n):
        px, py, vx, vy = pos[i, 0], pos[i, 1], vel[i, 0], vel[i, 1]
        v0, v1, w0, w1 = out[i, 0], out[i, 1], out[i, 2], out[i, 3]
        for j in range(i + 1, n):
            rx, ry = px - pos[j, 0], py - pos[j, 1]
            d = math.sqrt(rx * rx + ry * ry)
            if d <= D_MIN or d > sensing:
                continue
            if imp is not None:
                f = impaired.link(imp, i, j)
                if f == 0.0:
                    continue
                rx, ry, d = f * rx, f * ry, f * d
            ax, ay, bx, by = _pair_terms(code, rx, ry, vx - vel[j, 0], vy - vel[j, 1], d, p)
            v0 += ax
            v1 += ay
            w0 += bx
            w1 += by
            out[j, 0] -= ax
            out[j, 1] -= ay
            out[j, 2] -= bx
            out[j, 3] -= by
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = v0, v1, w0, w1


@jit
def clip_speed(vx, vy, dx, dy, v_max):
    """A reference velocity clipped to ``v_max`` and its derivative (``fields.clip_speed``)."""
    speed = math.sqrt(vx * vx + vy * vy)
    if speed <= v_max:
        return vx, vy, dx, dy
    scale = v_max / speed
    hx, hy = vx / speed, vy / speed
    along = hx * dx + hy * dy
    return scale * vx, scale * vy, scale * (dx - along * hx), scale * (dy - along * hy)


# --- the drive -----------------------------------------------------------------------------------


@jit
def drive(ux, uy, vx, vy, friction, mass, dt, max_force, max_speed, speed_limit):
    """The force the drive applies for a command ``(ux, uy)`` [N] (``plant.drive_force``)."""
    norm = math.sqrt(ux * ux + uy * uy)
    if norm > max_force:
        if math.isinf(norm):  # the squares overflowed (|u| > 1.3e154 N): measure without them
            norm = math.hypot(ux, uy)
        scale = max_force / max(norm, 1e-300)
        ux, uy = ux * scale, uy * scale
    if not speed_limit:
        return ux, uy
    speed = math.sqrt(vx * vx + vy * vy)
    ax = vx + (dt / mass) * (-friction * speed * vx)
    ay = vy + (dt / mass) * (-friction * speed * vy)
    bx, by = (dt / mass) * ux, (dt / mass) * uy
    bb, ab, aa = bx * bx + by * by, ax * bx + ay * by, ax * ax + ay * ay
    vmax2 = max_speed * max_speed
    if aa > vmax2:
        return 0.0 * ux, 0.0 * uy
    if (ax + bx) ** 2 + (ay + by) ** 2 <= vmax2:
        return ux, uy
    lam = (-ab + math.sqrt(max(ab * ab - bb * (aa - vmax2), 0.0))) / max(bb, 1e-300)
    lam = min(max(lam, 0.0), 1.0)
    if lam < 1.0:
        lam = lam * (1.0 - 1e-12)
    return ux * lam, uy * lam


# --- one step of the whole swarm -----------------------------------------------------------------


@jit
def step(ud, t, pos, vel, ctrl, perfect=True, imperfect=None):
    """One control call at time ``t`` [s]: commit the state if ``t`` is new, then compute every
    robot's force into ``ctrl`` (2N,) and the world's memory. Returns whether ``t`` was new.

    For a perfect world (header word ``IMPERFECT`` 0) ``perfect`` is ``True`` and
    ``imperfect`` ``None``; for an imperfect one the other way round. The compiled callbacks
    pass them as constants, so that numba prunes the branch of the ``None`` one before typing
    (it resolves ``is not None`` on a ``None`` argument only) and each of their variants
    (:mod:`mjswarm.sim.engine`) compiles one of the two paths."""
    n, s_rows = int(ud[N]), int(ud[S_ROWS])
    size, at_state, at_pending = 2 * s_rows * n, int(ud[OFF_STATE]), int(ud[OFF_PENDING])
    new = t != ud[STATE_TIME]
    if new:  # a loop: numba's slice assignment compiles its error message (4 s of compile)
        committed, pending = ud[at_state : at_state + size], ud[at_pending : at_pending + size]
        for k in range(size):  # over views: no negative-index test per word, so LLVM copies
            committed[k] = pending[k]  # in blocks
        ud[STATE_TIME] = t
    if perfect is not None:
        _forces(ud, t, pos, vel, ctrl, new, None)
    if imperfect is not None:
        _forces(ud, t, pos, vel, ctrl, new, ud[int(ud[IMPERFECT]) :])
    return new


@jit
def _forces(ud, t, pos, vel, ctrl, new, imp):
    """:func:`step`'s references and forces, with the imperfect world's block ``imp`` (or
    ``None``: a perfect world, which senses the true state)."""
    n, s_rows = int(ud[N]), int(ud[S_ROWS])
    size, at_state, at_pending = 2 * s_rows * n, int(ud[OFF_STATE]), int(ud[OFF_PENDING])
    state = ud[at_state : at_state + size].reshape((s_rows, n, 2))
    pending = ud[at_pending : at_pending + size].reshape((s_rows, n, 2))
    m = int(ud[M])
    obstacles = ud[int(ud[OFF_OBST]) : int(ud[OFF_OBST]) + 2 * m].reshape((m, 2))
    k_at, n_shapes = int(ud[OFF_OBST]) + 2 * m, int(ud[K_SHAPES])
    shapes = ud[k_at : k_at + SHAPE_WORDS * n_shapes].reshape((n_shapes, SHAPE_WORDS))
    fp = ud[int(ud[OFF_FIELD_P]) : int(ud[OFF_CTRL_P])]
    cp = ud[int(ud[OFF_CTRL_P]) : int(ud[OFF_OBST])]
    v_last = ud[int(ud[OFF_VREF]) : int(ud[OFF_VREF]) + 2 * n]
    u_last = ud[int(ud[OFF_U]) : int(ud[OFF_U]) + 2 * n]
    f_code, c_code, dt = int(ud[FIELD_CODE]), int(ud[CTRL_CODE]), ud[DT]
    friction, mass, max_force, max_speed = ud[FRICTION], ud[MASS], ud[MAX_FORCE], ud[MAX_SPEED]
    limit = ud[SPEED_LIMIT] > 0.0
    refs = ud[int(ud[OFF_SCRATCH]) : int(ud[OFF_SCRATCH]) + 4 * n].reshape((n, 4))
    sensing, tx, ty = ud[SENSING], ud[TARGET_X], ud[TARGET_Y]
    source = int(ud[SOURCE])
    spos, svel, held = pos, vel, False  # a perfect world senses the true state
    if imp is not None:
        spos, svel = impaired.sense(imp, t, pos, vel, new)
        held = impaired.held(imp)  # between sensor updates refs keep the last update's field
    if source != SOURCE_FIELD:  # held rows instead of the field
        refs = ud[int(ud[OFF_HELD]) : int(ud[OFF_HELD]) + 4 * n].reshape((n, 4))
    elif held:
        pass
    elif math.isinf(sensing):
        field(f_code, spos, svel, tx, ty, obstacles, m, sensing, fp, refs, imp, shapes)
    else:
        field_grid(f_code, spos, svel, tx, ty, obstacles, m, sensing, fp, refs, ud, imp, shapes)
    bad = False
    if imp is not None:  # the drive's words and arrays of this call
        k, factor, modes, steps, bias, normals = impaired.drive_arrays(imp, t)
    for i in range(n):
        rx, ry, dx, dy = refs[i, 0], refs[i, 1], refs[i, 2], refs[i, 3]
        if source == SOURCE_FIELD:
            rx, ry, dx, dy = clip_speed(rx, ry, dx, dy, max_speed)
        vx, vy = vel[i, 0], vel[i, 1]
        if source == SOURCE_FORCE:
            ux, uy, rx, ry = rx, ry, 0.0, 0.0
        else:
            ux, uy = dispatch.controller_force(c_code, vx, vy, rx, ry, dx, dy, state, pending,
                                               i, dt, cp)  # fmt: skip
        if imp is not None:  # the drive's bias and factor, and failed motors (impaired.actuate)
            if modes[i] == impaired.WANDER and k >= steps[i]:
                ux, uy = impaired.wander(imp, k, i)
            ux, uy = impaired.actuated(k, factor, modes[i], steps[i], bias[i, 0], bias[i, 1],
                                       normals[i, 0], normals[i, 1], ux, uy)  # fmt: skip
        ux, uy = drive(ux, uy, vx, vy, friction, mass, dt, max_force, max_speed, limit)
        bad = bad or not (math.isfinite(ux) and math.isfinite(uy) and math.isfinite(rx)
                          and math.isfinite(ry))  # fmt: skip
        ctrl[2 * i], ctrl[2 * i + 1] = ux, uy
        u_last[2 * i], u_last[2 * i + 1] = ux, uy
        v_last[2 * i], v_last[2 * i + 1] = rx, ry
    if bad:
        ud[STATUS] = float(int(ud[STATUS]) | STATUS_NONFINITE)


dispatch.specialise("field_all", field_all)


@jit
def friction(ud, vel, qfrc):
    """Add the plant's friction ``-c |v| v`` [N] of every robot to ``qfrc`` (2N,)."""
    c = ud[FRICTION]
    for i in range(int(ud[N])):
        vx, vy = vel[i, 0], vel[i, 1]
        speed = math.sqrt(vx * vx + vy * vy)
        qfrc[2 * i] += -c * speed * vx
        qfrc[2 * i + 1] += -c * speed * vy
