"""How good a formation of N robots is: the metrics of an α-lattice (Olfati-Saber 2006).

R. Olfati-Saber, "Flocking for multi-agent dynamic systems: algorithms and theory", IEEE TAC
51(3), 2006, Section II. With positions ``q_i`` [m], desired distance ``d`` [m] and interaction
range ``r = kappa d`` (``kappa = 1.2`` in the paper, :data:`KAPPA`):

* the **proximity graph** has an edge ``(i, j)`` when ``|q_j - q_i| < r`` (eq. 3, neighbours
  ``N_i``); :func:`proximity_pairs` lists the edges once each, ``i < j``;
* the **deviation energy** (eq. 7) ``E(q) = 1 / (|E| + 1) * sum_i sum_{j in N_i}
  (|q_j - q_i| - d)^2`` sums every edge twice (once from each end); we report ``E / d^2``
  (:func:`deviation_energy`), which is 0 exactly on an α-lattice;
* a **quasi α-lattice** (Definition 1) has ``-delta <= |q_j - q_i| - d <= delta`` on every
  edge; we use the relative band ``delta = tolerance * d`` (``tolerance = 0.1``: ±10 %) and
  report the *fraction* of edges within it;
* **connectivity**: the number of connected components of the proximity graph (1: connected);
* **separation**: the smallest distance between two robots, and the pairs closer than two
  robot radii (collisions of the spheres).

:func:`snapshot` gives all of them for one sample; :func:`over_time` for a ``(T, N, 2)`` record;
:func:`time_to_quasi_lattice` the first time from which the formation stays a connected
quasi-lattice (:data:`ENERGY_MAX`, :data:`WITHIN_MIN`) until the end of the record;
:func:`settle_time` the first time from which every robot stays slower than
:data:`SETTLE_SPEED` for :data:`SETTLE_HOLD`.
:func:`run_report` is the formation part of a run's summary: :func:`over_time` on at most
:data:`REPORT_SAMPLES` of the recorded samples, evenly spaced in index and always holding the
first and the last (so the time to a quasi-lattice is resolved to ``duration / 500`` on a
uniformly recorded run, and the final snapshot is exact). Edges come
from a k-d tree (``scipy.spatial.cKDTree``), so a sample of 1000 robots costs about a
millisecond. Pure NumPy/SciPy: no MuJoCo, no files.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

KAPPA = 1.2  # interaction range / desired distance (Olfati-Saber 2006, Section VIII)
TOLERANCE = 0.1  # relative band of a quasi-lattice edge: |d_ij - d| <= 0.1 d
ENERGY_MAX = 0.01  # E / d^2 of a quasi-lattice (the acceptance of issue 13)
WITHIN_MIN = 0.9  # fraction of edges within the band, ditto
_SMALL_GRAPH = 64  # edges up to which components() runs a Python union-find
REPORT_SAMPLES = 500  # samples of a run that run_report measures (evenly spaced, last included)
SETTLE_SPEED = 0.05  # [m/s] a swarm has settled once every robot stays slower than this ...
SETTLE_HOLD = 5.0  # [s] ... for this long (issue 27)


def _positions(pos: ArrayLike) -> NDArray[np.float64]:
    pos = np.asarray(pos, dtype=float)
    if pos.ndim != 2 or pos.shape[1] != 2:
        raise ValueError(f"pos must have shape (N, 2), got {pos.shape}")
    return pos


def proximity_pairs(pos: ArrayLike, r: float) -> NDArray[np.int64]:
    """The edges ``(i, j)``, ``i < j``, of the proximity graph ``|q_i - q_j| < r`` as (P, 2),
    sorted by ``i`` then ``j``."""
    pos = _positions(pos)
    if len(pos) < 2:
        return np.empty((0, 2), dtype=np.int64)
    # query_pairs keeps d <= r: shrink r by one ulp for the strict inequality of eq. 3
    pairs = cKDTree(pos).query_pairs(np.nextafter(r, 0.0), output_type="ndarray")
    pairs = np.sort(pairs.astype(np.int64), axis=1)
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


def pair_distances(pos: ArrayLike, pairs: NDArray[np.int64]) -> NDArray[np.float64]:
    """``|q_i - q_j|`` [m] of each pair (P,)."""
    pos = _positions(pos)
    diff = pos[pairs[:, 0]] - pos[pairs[:, 1]]
    return np.sqrt(np.sum(diff * diff, axis=1))


def deviation_energy(dist: NDArray[np.float64], d: float) -> float:
    """Olfati-Saber's eq. 7 normalised by ``d^2``: ``2 sum_edges (d_ij - d)^2 / ((|E| + 1) d^2)``
    for the edge lengths ``dist`` (P,) [m]."""
    return float(2.0 * np.sum((dist - d) ** 2) / ((len(dist) + 1) * d * d))


def components(n_robots: int, pairs: NDArray[np.int64]) -> int:
    """The number of connected components of the graph on ``n_robots`` nodes with edges
    ``pairs`` (P, 2); 0 robots have 0 components."""
    if n_robots == 0:
        return 0
    if len(pairs) <= _SMALL_GRAPH:  # union-find: scipy's sparse set-up costs ~0.4 ms a call
        parent = list(range(n_robots))

        def root(i: int) -> int:
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        count = n_robots
        for i, j in pairs.tolist():
            a, b = root(i), root(j)
            if a != b:
                parent[a] = b
                count -= 1
        return count
    ones = np.ones(len(pairs))
    graph = coo_matrix((ones, (pairs[:, 0], pairs[:, 1])), shape=(n_robots, n_robots))
    return int(connected_components(graph, directed=False)[0])


def min_separation(pos: ArrayLike) -> float:
    """The smallest distance [m] between two robots (``inf`` for fewer than two)."""
    pos = _positions(pos)
    if len(pos) < 2:
        return math.inf
    dist, _ = cKDTree(pos).query(pos, k=2)
    return float(np.min(dist[:, 1]))


def collisions(pos: ArrayLike, radius: float) -> int:
    """The pairs of robots of ``radius`` [m] whose spheres overlap (``d_ij < 2 radius``)."""
    pos = _positions(pos)
    if len(pos) < 2 or radius <= 0:
        return 0
    return len(proximity_pairs(pos, 2.0 * radius))


def robot_errors(n_robots: int, pairs, dist, d: float) -> NDArray[np.float64]:
    """Each robot's mean relative neighbour-distance error ``|d_ij - d| / d`` (N,), NaN for a
    robot with no neighbour."""
    err = np.abs(dist - d) / d
    total = np.bincount(pairs[:, 0], err, n_robots) + np.bincount(pairs[:, 1], err, n_robots)
    count = np.bincount(pairs[:, 0], None, n_robots) + np.bincount(pairs[:, 1], None, n_robots)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


@dataclass(frozen=True)
class Snapshot:
    """The formation metrics of one sample (see the module docstring).

    Attributes:
        energy: deviation energy / d^2 (eq. 7).
        mean_error, max_error: mean and largest relative edge error ``|d_ij - d| / d`` over
            the edges (NaN without edges); robot_error_max: the largest per-robot mean error.
        within: fraction of edges with ``|d_ij - d| <= tolerance d`` (NaN without edges).
        edges: edges of the proximity graph; components: its connected components.
        min_separation: smallest distance between two robots [m]; collisions: overlapping pairs.
    """

    energy: float
    mean_error: float
    max_error: float
    robot_error_max: float
    within: float
    edges: int
    components: int
    min_separation: float
    collisions: int

    def is_quasi_lattice(self, energy_max=ENERGY_MAX, within_min=WITHIN_MIN) -> bool:
        """Connected, ``energy <= energy_max`` and ``within >= within_min``."""
        return self.components == 1 and self.energy <= energy_max and self.within >= within_min

    def as_dict(self) -> dict[str, float | int]:
        return asdict(self)


def snapshot(
    pos: ArrayLike,
    d: float,
    *,
    kappa: float = KAPPA,
    radius: float = 0.0,
    tolerance: float = TOLERANCE,
) -> Snapshot:
    """The formation metrics of positions ``pos`` (N, 2) [m] for desired distance ``d`` [m],
    interaction range ``kappa d`` and robots of ``radius`` [m]."""
    pos = _positions(pos)
    n = len(pos)
    pairs = proximity_pairs(pos, kappa * d)
    dist = pair_distances(pos, pairs)
    err = np.abs(dist - d) / d
    has = len(dist) > 0
    per_robot = robot_errors(n, pairs, dist, d)
    return Snapshot(
        energy=deviation_energy(dist, d),
        mean_error=float(np.mean(err)) if has else math.nan,
        max_error=float(np.max(err)) if has else math.nan,
        robot_error_max=float(np.nanmax(per_robot)) if has else math.nan,
        within=float(np.mean(err <= tolerance)) if has else math.nan,
        edges=len(pairs),
        components=components(n, pairs),
        min_separation=min_separation(pos),
        collisions=collisions(pos, radius),
    )


def over_time(pos: ArrayLike, d: float, *, progress=None, **kwargs) -> dict[str, NDArray]:
    """:func:`snapshot` of every sample of ``pos`` (T, N, 2): a dict of (T,) arrays, one per
    :class:`Snapshot` attribute (keyword arguments as :func:`snapshot`); ``progress(fraction)``,
    if given, hears the samples done (every 5 %)."""
    pos = np.asarray(pos, dtype=float)
    if pos.ndim != 3 or pos.shape[2] != 2:
        raise ValueError(f"pos must have shape (T, N, 2), got {pos.shape}")
    every = max(1, len(pos) // 20)
    rows = []
    for k, p in enumerate(pos):
        rows.append(snapshot(p, d, **kwargs).as_dict())
        if progress is not None and (k + 1) % every == 0:
            progress((k + 1) / len(pos))
    keys = rows[0].keys() if rows else Snapshot.__dataclass_fields__.keys()
    return {k: np.array([row[k] for row in rows]) for k in keys}


def time_to_quasi_lattice(
    t: ArrayLike, series: dict[str, NDArray], *, energy_max=ENERGY_MAX, within_min=WITHIN_MIN
) -> float | None:
    """The first sample time [s] from which every later sample is a connected quasi-lattice
    (:meth:`Snapshot.is_quasi_lattice`) up to the end of the record; ``None`` if the last
    sample is not one."""
    t = np.asarray(t, dtype=float)
    ok = (
        (series["components"] == 1)
        & (series["energy"] <= energy_max)
        & (np.nan_to_num(series["within"], nan=0.0) >= within_min)
    )
    if len(ok) == 0 or not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    return float(t[bad[-1] + 1]) if len(bad) else float(t[0])


def settle_time(
    t: ArrayLike, vel: ArrayLike, *, speed: float = SETTLE_SPEED, hold: float = SETTLE_HOLD
) -> float | None:
    """The first sample time [s] from which the largest robot speed stays below ``speed``
    [m/s] for at least ``hold`` [s] of the record (samples ``t`` (T,), velocities ``vel``
    (T, N, 2) [m/s]); ``None`` if it never does."""
    t = np.asarray(t, dtype=float)
    vel = np.asarray(vel, dtype=float)
    fast = np.sqrt(np.max(np.sum(vel * vel, axis=-1), axis=-1)) >= speed  # (T,)
    start = None
    for k in range(len(t)):
        if fast[k]:
            start = None
            continue
        start = t[k] if start is None else start
        if t[k] - start >= hold:
            return float(start)
    return None


def report_samples(n_samples: int, max_samples: int = REPORT_SAMPLES) -> NDArray[np.int64]:
    """Indices of at most ``max_samples`` of ``n_samples`` samples, evenly spaced in index,
    the first and the last included (every sample when there are no more)."""
    if n_samples <= max_samples:
        return np.arange(n_samples)
    return np.unique(np.round(np.linspace(0, n_samples - 1, max_samples)).astype(np.int64))


def _json_number(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def run_report(
    t: ArrayLike,
    pos: ArrayLike,
    d: float,
    *,
    kappa: float = KAPPA,
    radius: float = 0.0,
    tolerance: float = TOLERANCE,
    max_samples: int = REPORT_SAMPLES,
    progress=None,
) -> tuple[dict, dict[str, NDArray]]:
    """The formation of a recorded run: ``(report, series)`` (``progress(fraction)``: as
    :func:`over_time`).

    Args:
        t: Sample times (T,) [s]; pos: positions (T, N, 2) [m]; ``d``, ``kappa``, ``radius``,
            ``tolerance`` as :func:`snapshot`; max_samples: see :func:`report_samples`.

    Returns:
        ``report`` (JSON-ready, NaN and inf as ``None``): the parameters, ``final`` (the
        :class:`Snapshot` of the last sample), ``collisions_max`` (most overlapping pairs in one
        measured sample), ``time_to_quasi_lattice`` [s] or ``None``, ``samples`` (measured);
        ``series``: :func:`over_time` of the measured samples plus their ``t``.
    """
    t = np.asarray(t, dtype=float)
    pos = np.asarray(pos, dtype=float)
    keep = report_samples(len(t), max_samples)
    series = over_time(pos[keep], d, kappa=kappa, radius=radius, tolerance=tolerance,
                       progress=progress)  # fmt: skip
    series["t"] = t[keep]
    final = {k: v[-1].item() for k, v in series.items() if k != "t"}
    report = {
        "desired_distance": d,
        "kappa": kappa,
        "tolerance": tolerance,
        "radius": radius,
        "energy_max": ENERGY_MAX,
        "within_min": WITHIN_MIN,
        "final": {k: _json_number(v) if isinstance(v, float) else v for k, v in final.items()},
        "collisions_max": int(series["collisions"].max()),
        "time_to_quasi_lattice": time_to_quasi_lattice(series["t"], series),
        "samples": len(keep),
    }
    return report, series
