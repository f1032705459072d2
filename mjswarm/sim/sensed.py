"""What the robots of an imperfect world sensed, rebuilt from a run's recorded true states.

Every draw of the imperfect world is a pure function of ``(seed, stream, step, robot)``
(:mod:`mjswarm.robot.noise`), so an observer (the rerun recording, the video, the environment's
observations) recomputes what the loop sensed instead of the loop storing it
(``docs/robustness.md``). At step ``k`` the sensors' last update is ``k_s = P floor(k / P)``
and robot ``i`` is sensed at its true position of step ``max(k_s - L, 0)`` plus ``sigma z``
(``z`` its two normals of ``k_s``); a stuck sensor reports what it sensed at the first update
at or after its failure; a vanished robot (from that update on) is sensed by no one; a link
(a pair within the sensing range, on sensed positions) is dropped with the update's draw.

The true state of step ``max(k_s - L, 0)`` is the recorded sample at or before it: exact when
every step is recorded (``record_every = 1``), else up to ``record_every - 1`` steps older.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mjswarm.robot import noise
from mjswarm.robot.fields.common import D_MIN
from mjswarm.robot.imperfection import MODES, Imperfection, fault_schedule

VANISH, STUCK = MODES.index("vanish") + 1, MODES.index("stuck_sensor") + 1
ALL_PAIRS_MAX = 400  # robots: beyond, the links are searched with a k-d tree


@dataclass(frozen=True)
class Sensed:
    """The sensed world at samples ``ks`` (K,) of a trajectory."""

    pos: np.ndarray  # (K, N, 2) [m] sensed positions
    failed: np.ndarray  # (K, N) bool: the robot's failure has happened (its motors)
    hidden: np.ndarray  # (K, N) bool: vanished from sensing
    dropped: list[np.ndarray]  # per sample, (D, 2) int: the links lost this update
    update: np.ndarray  # (K,) int: the sensors' update step k_s
    vel: np.ndarray | None = None  # (K, N, 2) [m/s] sensed velocities (when asked for)


class SensedWorld:
    """The sensing of one scenario's imperfect world (``None`` from :meth:`of` when perfect)."""

    def __init__(self, scenario, imp: Imperfection):
        self.imp, self.scenario = imp, scenario
        self.key = noise.key_of(imp.seed)
        self.when, self.mode = fault_schedule(imp.faults, imp.n_robots, imp.seed, imp.dt)
        self.range = float(getattr(scenario.field, "sensing_range", math.inf))

    @classmethod
    def of(cls, scenario) -> SensedWorld | None:
        imp = Imperfection.of(scenario)
        return None if imp is None else cls(scenario, imp)

    def failed_at(self, t: np.ndarray) -> np.ndarray:
        """(K, N) bool: which robots have failed by the times ``t`` (K,) [s]."""
        steps = np.floor(np.asarray(t, float) / self.imp.dt + 0.5)
        return steps[:, None] >= self.when[None, :]

    def _source(self, ks: np.ndarray, t_all: np.ndarray) -> np.ndarray:
        """The sample of the true state sensed at update steps ``ks``: at or before
        ``max(k_s - L, 0)``."""
        steps_all = np.floor(t_all / self.imp.dt + 0.5).astype(np.int64)
        src = np.maximum(ks - self.imp.latency, 0)
        return np.clip(np.searchsorted(steps_all, src, side="right") - 1, 0, len(t_all) - 1)

    def _positions(self, ks: np.ndarray, t_all: np.ndarray, pos_all: np.ndarray) -> np.ndarray:
        """Sensed positions (K, N, 2) at update steps ``ks`` from the samples (T,), (T, N, 2)."""
        sigma = self.imp.sensing.position_noise
        out = pos_all[self._source(ks, t_all)].astype(float)  # copies
        if sigma > 0:
            out += sigma * _normals(self.key, ks.astype(np.int64), out.shape[1])
        return out

    def sense(self, t_all: np.ndarray, pos_all: np.ndarray, ks: np.ndarray,
              vel_all: np.ndarray | None = None) -> Sensed:  # fmt: skip
        """What was sensed at the samples ``ks`` (indices into the recorded times ``t_all``
        (T,) [s], positions ``pos_all`` (T, N, 2) [m] and, for the sensed velocities,
        ``vel_all`` (T, N, 2) [m/s])."""
        imp = self.imp
        t_all = np.asarray(t_all, float)
        steps = np.floor(t_all[ks] / imp.dt + 0.5).astype(np.int64)
        update = (steps // imp.period) * imp.period
        spos = self._positions(update, t_all, pos_all)
        sensing_failed = update[:, None] >= self.when[None, :]
        for i in np.flatnonzero(self.mode == STUCK):
            first = int(math.ceil(self.when[i] / imp.period) * imp.period)
            stuck = sensing_failed[:, i]
            if stuck.any():
                spos[stuck, i] = self._positions(np.array([first]), t_all, pos_all)[0, i]
        hidden = sensing_failed & (self.mode == VANISH)[None, :]
        dropped = [self._dropped(spos[r], hidden[r], int(update[r])) for r in range(len(ks))]
        failed = steps[:, None] >= self.when[None, :]
        svel = None
        if vel_all is not None:
            svel = vel_all[self._source(update, t_all)].astype(float)
            svel[sensing_failed & (self.mode == STUCK)[None, :]] = 0.0
        return Sensed(spos, failed, hidden, dropped, update, svel)

    def _dropped(self, spos: np.ndarray, hidden: np.ndarray, ks: int) -> np.ndarray:
        """(D, 2) the pairs within the sensing range whose link is lost at update ``ks``."""
        n, p = len(spos), self.imp.sensing.dropout
        if n < 2 or (p <= 0 and not hidden.any()):
            return np.zeros((0, 2), np.int64)
        if n <= ALL_PAIRS_MAX:
            i, j = np.triu_indices(n, 1)
            d = np.hypot(*(spos[i] - spos[j]).T)
            keep = (d > D_MIN) & (d <= self.range)
            i, j = i[keep], j[keep]
        else:
            from scipy.spatial import cKDTree

            pairs = cKDTree(spos).query_pairs(self.range, output_type="ndarray")
            i, j = pairs[:, 0], pairs[:, 1]
        lost = hidden[i] | hidden[j]
        if p > 0:
            lost |= _dropout(self.key, ks, i.astype(np.int64), j.astype(np.int64)) < p
        return np.stack([i[lost], j[lost]], axis=1).astype(np.int64)


def _normals_py(key, ks, n):
    out = np.empty((len(ks), n, 2))
    for r in range(len(ks)):
        for i in range(n):
            zx, zy = noise.normals(key, noise.POSITION, ks[r], i)
            out[r, i, 0], out[r, i, 1] = zx, zy
    return out


def _dropout_py(key, ks, i, j):
    out = np.empty(len(i))
    for m in range(len(i)):
        out[m] = noise.uniform(key, noise.DROPOUT, ks, noise.pair(i[m], j[m]))
    return out


def _compiled(function):
    """``function`` compiled with numba (cached on disk) when it imports, else as it is."""
    from mjswarm.robot.jit import available

    if not available():
        return function
    import numba

    return numba.njit(cache=True)(function)


_CACHE: dict = {}


def _normals(key, ks, n):
    f = _CACHE.setdefault("normals", _compiled(_normals_py))
    return f(np.uint64(key), ks, n) if f is not _normals_py else f(key, ks, n)


def _dropout(key, ks, i, j):
    f = _CACHE.setdefault("dropout", _compiled(_dropout_py))
    return f(np.uint64(key), ks, i, j) if f is not _dropout_py else f(key, ks, i, j)
