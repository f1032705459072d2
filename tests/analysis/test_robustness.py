"""SwarmLab's and Vicsek's metrics (:mod:`mjswarm.analysis.robustness`) on configurations whose
answers are known by hand: a complete graph, a path, two clusters, head-on and parallel robots."""

import math

import numpy as np
import pytest

from mjswarm.analysis import robustness as rb

R = 6.0  # proximity range [m] (kappa d with d = 5)


def test_safety_counts_overlapping_pairs():
    pos = [[0.0, 0.0], [0.3, 0.0], [10.0, 0.0], [10.1, 0.0], [20.0, 0.0]]  # 2 of 10 pairs touch
    assert rb.safety(pos, 0.2) == pytest.approx(1 - 2 / 10)
    assert rb.safety(pos, 0.01) == 1.0
    assert rb.safety([[0.0, 0.0]], 0.2) == 1.0


def test_order_is_the_mean_cosine_between_neighbours():
    pos = [[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]]  # a path: pairs (0, 1) and (1, 2)
    same = [[1.0, 0.0], [2.0, 0.0], [0.5, 0.0]]
    assert rb.order(pos, same, R) == pytest.approx(1.0)
    quarter = [[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]]  # both neighbour pairs at 90 degrees
    assert rb.order(pos, quarter, R) == pytest.approx(0.0, abs=1e-15)
    head_on = [[1.0, 0.0], [-1.0, 0.0], [1.0, 1.0]]  # cos = -1 and cos(135 deg)
    assert rb.order(pos, head_on, R) == pytest.approx((-1 - math.sqrt(0.5)) / 2)
    assert rb.order(pos, np.zeros((3, 2)), R) is None  # nobody moves: no heading
    assert rb.order([[0.0, 0.0], [50.0, 0.0]], same[:2], R) is None  # no neighbours


def test_union_counts_components():
    cluster = [[0.0, 0.0], [5.0, 0.0], [0.0, 5.0]]
    two = cluster + [[100.0, 0.0], [105.0, 0.0]]
    assert rb.union(cluster, R) == 1.0
    assert rb.union(two, R) == pytest.approx((5 - 2) / 4)
    assert rb.union([[0.0, 0.0], [50.0, 0.0], [100.0, 0.0]], R) == 0.0
    assert rb.union([[0.0, 0.0]], R) == 1.0


def test_algebraic_connectivity_of_known_graphs():
    n = 6
    complete = [[0.1 * math.cos(2 * math.pi * k / n), 0.1 * math.sin(2 * math.pi * k / n)]
                for k in range(n)]  # fmt: skip
    assert rb.connectivity(complete, R) == pytest.approx(1.0)  # lambda_2(K_n) = n
    path = [[5.0 * k, 0.0] for k in range(n)]  # lambda_2 of a path: 2 (1 - cos(pi / n))
    assert rb.connectivity(path, R) == pytest.approx(2 * (1 - math.cos(math.pi / n)) / n)
    assert rb.connectivity(path[:3] + [[100.0, 0.0]], R) == 0.0  # disconnected


def test_vicsek_order_parameter():
    assert rb.vicsek([[1.0, 0.0], [3.0, 0.0]]) == pytest.approx(1.0)
    assert rb.vicsek([[1.0, 0.0], [-1.0, 0.0]]) == pytest.approx(0.0)
    assert rb.vicsek([[1.0, 0.0], [0.0, 1.0]]) == pytest.approx(math.sqrt(2) / 2)
    assert rb.vicsek(np.zeros((4, 2))) is None


def test_run_metrics_over_a_made_up_run():
    t = 11
    pos = np.zeros((t, 3, 2))
    pos[:, 1, 0], pos[:, 2, 0] = 5.0, np.linspace(10.0, 100.0, t)  # robot 2 drifts away
    vel = np.zeros((t, 3, 2))
    vel[:, :, 0] = 1.0
    m = rb.run_metrics(pos, vel, 5.0, radius=0.2)
    assert m["safety"] == 1.0
    assert m["union"]["final"] == pytest.approx(0.5)  # {0, 1} and {2}
    assert m["order"]["mean"] == pytest.approx(1.0) and m["vicsek"]["final"] == pytest.approx(1.0)
    assert m["connectivity"]["final"] == 0.0
    assert m["connectivity"]["mean"] == pytest.approx(np.mean([1 / 3] + [0.0] * 10))


def test_working_robots_formation():
    """Two working robots 5 m apart and a failed one far away: one component; the failed one
    neither counts nor splits the graph; no working robot: 0 components."""
    pos = [[0.0, 0.0], [5.0, 0.0], [100.0, 0.0]]
    out = rb.working(pos, [False, False, True], target=[3.0, 4.0], r=6.0)
    assert out == {"robots": 2, "components": 1, "target_min": math.sqrt(20.0)}  # (5, 0)
    assert rb.working(pos, [False, False, False], [3.0, 4.0], 6.0)["components"] == 2
    assert rb.working(pos, [True, True, True], [0.0, 0.0], 6.0) == {
        "robots": 0, "components": 0, "target_min": None}  # fmt: skip
