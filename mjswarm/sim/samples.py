"""The samples a world records during a chunk of steps, row by row, and what the simulation makes
of them after the chunk: trajectory samples, contact onsets, divergence.

A row is ``t, pos (2N), vel (2N), v_ref (2N), u (2N), ncon, (geom1, geom2) x CONTACTS`` (floats),
then, for a wheeled plant, the N headings [rad] (header word :data:`HEADING`: their count, 0 for
the point mass, whose rows stay as they were); a buffer is ``[count, rows...]``. The compiled
callbacks (:mod:`mjswarm.sim.engine`) and the Python reference callbacks
(:class:`mjswarm.sim.world.PythonWorld`, :class:`mjswarm.sim.wheels.WheeledWorld`) write
the same rows.
"""

from __future__ import annotations

import mujoco
import numpy as np

from mjswarm.robot import onboard

# words of the simulation's part of a world's memory header (onboard.USER ..): the recording
# buffer's address and rows, keep one sample in EVERY, the sample counter, the memory's size
BUF_ADDR, BUF_ROWS, EVERY, SAMPLE, SIZE = (onboard.USER + k for k in range(5))
HEADING = onboard.USER + 5  # heading words at the end of a row: N for a wheeled plant, else 0
CONTACTS = 8  # contact pairs kept per recorded sample (onsets are logged from them)
FLOOR = 0  # the floor's geom id (the arena's first geom): its contacts are not collisions
DIVERGENCE_LIMIT = 1e6  # [m], [m/s]: a robot farther or faster than this has diverged
BAD_STATE = (  # MuJoCo warnings after which it silently resets the state or zeroes controls
    int(mujoco.mjtWarning.mjWARN_BADQPOS),
    int(mujoco.mjtWarning.mjWARN_BADQVEL),
    int(mujoco.mjtWarning.mjWARN_BADQACC),
    int(mujoco.mjtWarning.mjWARN_BADCTRL),
)


def row_width(n_robots: int, heading: int = 0) -> int:
    """Floats per recorded sample (``heading``: the heading words, N or 0)."""
    return 1 + 8 * n_robots + 1 + 2 * CONTACTS + heading


def kept_samples(n_steps: int, record_every: int) -> int:
    """Samples a run of ``n_steps`` keeps: ``t_0`` and every ``record_every``-th step, plus the
    last one."""
    return n_steps // record_every + 1 + (n_steps % record_every > 0)


def available_memory() -> int | None:
    """The memory this process may still take [bytes]: the smallest of :func:`memory_bounds`;
    ``None`` where none can be read."""
    bounds = memory_bounds()
    return min(bounds.values()) if bounds else None


def memory_bounds() -> dict[str, int]:
    """What bounds this process's memory [bytes], by name: the free memory (``MemAvailable`` of
    ``/proc/meminfo``) and the room left under the process's limits (``resource.getrlimit``):
    the address-space limit (``RLIMIT_AS``, ``ulimit -v``) minus ``VmSize`` and the data limit
    (``RLIMIT_DATA``, ``ulimit -d``) minus ``VmData``. Unreadable or unlimited ones are left
    out."""
    out: dict[str, int] = {}
    meminfo = _proc_fields("/proc/meminfo", ("MemAvailable",))
    if "MemAvailable" in meminfo:
        out["free memory (MemAvailable)"] = meminfo["MemAvailable"]
    try:
        import resource
    except ImportError:  # not Unix
        return out
    status = _proc_fields("/proc/self/status", ("VmSize", "VmData"))
    for limit, used, name in (
        (resource.RLIMIT_AS, "VmSize", "the address-space limit (RLIMIT_AS, ulimit -v)"),
        (resource.RLIMIT_DATA, "VmData", "the data limit (RLIMIT_DATA, ulimit -d)"),
    ):
        soft = resource.getrlimit(limit)[0]
        if soft != resource.RLIM_INFINITY and soft >= 0:
            out[name] = max(0, soft - status.get(used, 0))
    return out


def _proc_fields(path: str, names: tuple[str, ...]) -> dict[str, int]:
    """``NAME: value kB`` lines of a ``/proc`` file, in bytes (empty where unreadable)."""
    out = {}
    try:
        with open(path) as f:
            for line in f:
                key, _, rest = line.partition(":")
                if key in names:
                    out[key] = int(rest.split()[0]) * 1024
    except (OSError, ValueError, IndexError):
        return {}
    return out


def new_buffer(rows: int, n_robots: int, heading: int = 0) -> np.ndarray:
    """An empty buffer for ``rows`` samples."""
    return np.zeros(1 + rows * row_width(n_robots, heading))


def write_row(buf: np.ndarray, n: int, t, pos, vel, v_ref, u, ncon: int, geoms,
              heading=None) -> bool:  # fmt: skip
    """Append one sample to ``buf`` (the Python callbacks' twin of the compiled recorder);
    ``geoms`` is a sequence of (geom1, geom2), without the floor's; ``heading`` (N,) [rad] for a
    buffer with heading words. False when the buffer is full."""
    width = row_width(n, 0 if heading is None else n)
    row = int(buf[0])
    if 1 + (row + 1) * width > buf.size:
        return False
    r = buf[1 + row * width : 1 + (row + 1) * width]
    r[0] = t
    r[1 : 1 + 2 * n] = pos.ravel()
    r[1 + 2 * n : 1 + 4 * n] = vel.ravel()
    r[1 + 4 * n : 1 + 6 * n] = v_ref.ravel()
    r[1 + 6 * n : 1 + 8 * n] = u.ravel()
    r[1 + 8 * n] = ncon
    for c, (g1, g2) in enumerate(geoms[:CONTACTS]):
        r[2 + 8 * n + 2 * c], r[3 + 8 * n + 2 * c] = g1, g2
    if heading is not None:
        r[row_width(n) :] = heading
    buf[0] = row + 1
    return True


def collisions(d: mujoco.MjData) -> list[tuple[int, int]]:
    """The contacts of ``d`` as (geom1, geom2), without the floor's (wheels, casters)."""
    g1, g2 = d.contact.geom1[: d.ncon], d.contact.geom2[: d.ncon]
    return [(a, b) for a, b in zip(g1, g2, strict=True) if a != FLOOR and b != FLOOR]


def read_rows(buf: np.ndarray, n: int, heading: int = 0) -> dict[str, np.ndarray]:
    """The rows recorded in ``buf`` as arrays: ``t`` (R,), ``pos, vel, v_ref, u`` (R, N, 2),
    ``ncon`` (R,), ``geoms`` (R, CONTACTS, 2) (ints) and, with heading words, ``heading`` (R, N)
    [rad]."""
    count, width = int(buf[0]), row_width(n, heading)
    rows = buf[1 : 1 + count * width].reshape(count, width)
    out = {"t": rows[:, 0]}
    for k, name in enumerate(("pos", "vel", "v_ref", "u")):
        out[name] = rows[:, 1 + 2 * n * k : 1 + 2 * n * (k + 1)].reshape(count, n, 2)
    out["ncon"] = rows[:, 1 + 8 * n].astype(int)
    out["geoms"] = rows[:, 2 + 8 * n : row_width(n)].reshape(count, CONTACTS, 2).astype(int)
    if heading:
        out["heading"] = rows[:, row_width(n) :]
    return out


def first_diverged(rows: dict[str, np.ndarray]) -> int | None:
    """The first row with a non-finite state, force or reference, or a position or speed beyond
    :data:`DIVERGENCE_LIMIT` (``max |x| <= limit`` is false for NaN and inf)."""
    if all(np.isfinite(rows[k]).all() for k in ("u", "v_ref")) and all(
            rows[k].size == 0 or np.abs(rows[k]).max() <= DIVERGENCE_LIMIT
            for k in ("pos", "vel")):  # fmt: skip
        return None  # the common case, in whole-chunk reductions (per row: 10x the time)
    size = np.maximum(np.abs(rows["pos"]).max(axis=(1, 2)), np.abs(rows["vel"]).max(axis=(1, 2)))
    ok = size <= DIVERGENCE_LIMIT
    ok &= np.isfinite(rows["u"]).all(axis=(1, 2)) & np.isfinite(rows["v_ref"]).all(axis=(1, 2))
    bad = np.flatnonzero(~ok)
    return int(bad[0]) if bad.size else None


def divergence_message(t: float, pos: np.ndarray, vel: np.ndarray, u: np.ndarray, why: str) -> str:
    """One line: when, which robot, where and how fast (the worst robot of a sample)."""
    size = np.maximum(np.abs(pos).max(axis=1), np.abs(vel).max(axis=1) / 1e3)
    bad = ~np.isfinite(pos).all(axis=1) | ~np.isfinite(vel).all(axis=1) | (size > 1e3)
    bad |= ~np.isfinite(u).all(axis=1)
    i = int(np.argmax(bad)) if bad.any() else int(np.argmax(np.abs(vel).max(axis=1)))
    state_ok = np.isfinite(pos[i]).all() and np.isfinite(vel[i]).all()
    force = f" got the non-finite force {u[i].tolist()} N" if state_ok and not (
        np.isfinite(u[i]).all()) else ""  # fmt: skip
    return (
        f"run diverged at t = {t:.3f} s: robot {i} is at {pos[i].tolist()} m moving at "
        f"{vel[i].tolist()} m/s{force}{why}"
    )


def warned(d: mujoco.MjData, before: np.ndarray) -> list[str]:
    """The bad-state warnings MuJoCo raised since the counts ``before``."""
    now = d.warning.number[list(BAD_STATE)]
    return [mujoco.mjtWarning(w).name for w, a, b in zip(BAD_STATE, before, now, strict=True)
            if b > a]  # fmt: skip


def contact_onsets(m, rows, dt: float, touching: set, events: list, *, after_step: bool) -> set:
    """Record the onset of every contact pair (robot-robot or robot-obstacle) in ``events`` as
    ``(time, geom1 name, geom2 name)``; the time is when the step that found it ends
    (``t + dt``; ``t`` for the final sample of ``mj_forward``). Returns the pairs touching now."""
    count, last = len(rows["ncon"]), -1
    for r in np.flatnonzero(rows["ncon"]):  # only the rows with contacts (most have none)
        if r != last + 1:  # a row without contacts came between: nothing is touching
            touching = set()
        last, ncon, t = r, rows["ncon"][r], rows["t"][r]
        pairs = [
            (int(min(a, b)), int(max(a, b))) for a, b in rows["geoms"][r, : min(ncon, CONTACTS)]
        ]
        when = float(t + dt) if after_step else float(t)
        for pair in dict.fromkeys(pairs):  # MuJoCo's order, each pair once
            if pair not in touching:
                events.append((when, m.geom(pair[0]).name, m.geom(pair[1]).name))
        touching = set(pairs)
    return touching if last == count - 1 else set()
