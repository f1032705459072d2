"""Robot–robot distances of one sample, every pair or through a k-d tree, for the phases.

The phases (:mod:`mjswarm.analysis.phases`) and the online tracker
(:mod:`mjswarm.analysis.tracker`) measure the same robot pairs with the same floats, which come
from here:

* up to :data:`ALL_PAIRS_MAX_ROBOTS` robots every pair ``i < j`` (``np.triu_indices(N, 1)``
  order) is measured, ``N (N - 1) / 2`` distances a sample;
* above it, a k-d tree (``scipy.spatial.cKDTree``) gives the edges of the proximity graph
  ``d_ij < kappa d_des`` and each robot's nearest neighbour, ``O(N log N)`` a sample; every
  distance is then recomputed with the same formula, so the result does not depend on the
  tree's own arithmetic.

Every distance is ``sqrt(dx*dx + dy*dy)`` of ``p_i - p_j`` (:func:`norms`), the same floats in
both routes. The minimum over pairs equals the minimum over robots of the nearest-neighbour
distance, so both routes give the same ``min_robot_robot`` (up to ties within one rounding).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

ALL_PAIRS_MAX_ROBOTS = 100  # up to this N every pair is measured (and reported) each sample
COMPLETE_MAX_ROBOTS = 3  # up to this N gathering needs every pair in the band (the paper's rule)
_QUERY_SLACK = 1e-9  # relative: the tree is asked slightly wider, the formula decides d < r


def norms(diff: NDArray[np.float64]) -> NDArray[np.float64]:
    """``sqrt(dx*dx + dy*dy)`` [m] over the last axis of ``diff`` (..., 2)."""
    return np.sqrt(diff[..., 0] * diff[..., 0] + diff[..., 1] * diff[..., 1])


def connected(n_robots: int, edges: NDArray[np.int64]) -> bool:
    """Whether the graph on ``n_robots`` nodes with ``edges`` (E, 2) is connected (a graph
    needs at least ``N - 1`` edges for that, checked first because it is free)."""
    if n_robots <= 1:
        return True
    if len(edges) < n_robots - 1:
        return False
    ones = np.ones(len(edges))
    graph = coo_matrix((ones, (edges[:, 0], edges[:, 1])), shape=(n_robots, n_robots))
    return int(connected_components(graph, directed=False)[0]) == 1


def nearest_from_pairs(
    n_robots: int, d_rr: NDArray[np.float64], iu: NDArray[np.int64], ju: NDArray[np.int64]
) -> NDArray[np.float64]:
    """Each robot's nearest-neighbour distance (N,) [m] from every pair's distance ``d_rr``
    (P,) with pair indices ``iu``, ``ju``; ``inf`` for a single robot."""
    nearest = np.full(n_robots, math.inf)
    np.minimum.at(nearest, iu, d_rr)
    np.minimum.at(nearest, ju, d_rr)
    return nearest


def tree_sample(
    pos: NDArray[np.float64], r: float
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """The proximity edges ``d_ij < r`` of one sample through a k-d tree.

    Args:
        pos: Robot positions (N, 2) [m], ``N >= 2``.
        r: Interaction range [m].

    Returns:
        ``(edges (E, 2), edge distances (E,), nearest (N,))``: the edges ``i < j`` in the
        tree's order, their distances and each robot's nearest-neighbour distance [m].
    """
    tree = cKDTree(pos)
    edges = tree.query_pairs(r * (1.0 + _QUERY_SLACK), output_type="ndarray").astype(np.int64)
    d_edges = norms(pos[edges[:, 0]] - pos[edges[:, 1]])
    keep = d_edges < r
    _, idx = tree.query(pos, k=2)
    nearest = norms(pos - pos[idx[:, 1]])
    return edges[keep], d_edges[keep], nearest
