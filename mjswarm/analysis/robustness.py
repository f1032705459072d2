"""The swarm metrics robustness studies use, per sample, pure NumPy (time is axis 0 of a run).

SwarmLab (Soria et al. 2020, ``compute_swarm_performance.m``): safety ``1 - collisions / pairs``
(pairs closer than two radii), order (the mean cosine between the velocities of neighbours, the
proximity graph's edges), union ``(N - components) / (N - 1)`` and the algebraic connectivity
``lambda_2 / N`` of the proximity graph's Laplacian (1 for a complete graph, 0 when it is
disconnected). Vicsek et al. 1995: the order parameter ``|sum_i v_i| / sum_i |v_i|`` (1 when every
robot moves the same way). The proximity graph links robots closer than ``kappa d``
(:mod:`mjswarm.analysis.formation`). Spec: ``docs/robustness.md``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from mjswarm.analysis.formation import KAPPA, REPORT_SAMPLES, components, proximity_pairs
from mjswarm.analysis.formation import collisions as collided_pairs
from mjswarm.robot.imperfection import MODES, fault_schedule

SPEED_MIN = 1e-9  # [m/s] a robot slower than this has no heading (left out of the order)
CONNECTIVITY_SAMPLES = 50  # a run's connectivity is measured on at most this many samples
CONNECTIVITY_DENSE_MAX = 300  # beyond this N, on the final sample only (a dense eigenproblem)


def safety(pos: ArrayLike, radius: float) -> float:
    """``1 - collisions / pairs`` of positions (N, 2) [m] of robots of ``radius`` [m]."""
    pos = np.asarray(pos, dtype=float)
    n = len(pos)
    pairs = n * (n - 1) // 2
    return 1.0 if pairs == 0 else 1.0 - collided_pairs(pos, radius) / pairs


def order(pos: ArrayLike, vel: ArrayLike, r: float) -> float | None:
    """The mean cosine between the velocities (N, 2) [m/s] of neighbours (closer than ``r``
    [m]); ``None`` without a pair of moving neighbours."""
    pos, vel = np.asarray(pos, dtype=float), np.asarray(vel, dtype=float)
    pairs = proximity_pairs(pos, r)
    speed = np.hypot(vel[:, 0], vel[:, 1])
    if len(pairs):
        pairs = pairs[(speed[pairs[:, 0]] > SPEED_MIN) & (speed[pairs[:, 1]] > SPEED_MIN)]
    if not len(pairs):
        return None
    i, j = pairs[:, 0], pairs[:, 1]
    cos = np.sum(vel[i] * vel[j], axis=1) / (speed[i] * speed[j])
    return float(np.mean(np.clip(cos, -1.0, 1.0)))


def union(pos: ArrayLike, r: float) -> float:
    """``(N - components) / (N - 1)`` of the proximity graph (1: one component)."""
    pos = np.asarray(pos, dtype=float)
    n = len(pos)
    return 1.0 if n < 2 else (n - components(n, proximity_pairs(pos, r))) / (n - 1)


def connectivity(pos: ArrayLike, r: float) -> float:
    """The algebraic connectivity ``lambda_2 / N`` of the proximity graph's Laplacian."""
    pos = np.asarray(pos, dtype=float)
    n = len(pos)
    if n < 2:
        return 1.0
    lap = np.zeros((n, n))
    pairs = proximity_pairs(pos, r)
    if components(n, pairs) > 1:
        return 0.0
    if len(pairs):
        i, j = pairs[:, 0], pairs[:, 1]
        lap[i, j] = lap[j, i] = -1.0
        lap[np.arange(n), np.arange(n)] = -lap.sum(axis=1)
    return float(max(np.linalg.eigvalsh(lap)[1], 0.0) / n)


def vicsek(vel: ArrayLike) -> float | None:
    """Vicsek's order parameter ``|sum v_i| / sum |v_i|``; ``None`` when no robot moves."""
    vel = np.asarray(vel, dtype=float)
    total = np.hypot(vel[:, 0], vel[:, 1]).sum()
    if total <= SPEED_MIN:
        return None
    return float(math.hypot(*vel.sum(axis=0)) / total)


def run_metrics(pos: ArrayLike, vel: ArrayLike, d: float, *, radius: float, kappa: float = KAPPA,
                max_samples: int = REPORT_SAMPLES) -> dict:  # fmt: skip
    """The metrics of a run's (T, N, 2) positions and velocities on at most ``max_samples``
    evenly spaced samples (the last included): the worst ``safety``, and ``order``, ``union``,
    ``connectivity`` and ``vicsek``, each as ``{"mean", "final"}`` (``None`` where undefined;
    the connectivity's mean over at most :data:`CONNECTIVITY_SAMPLES` of them, and beyond
    :data:`CONNECTIVITY_DENSE_MAX` robots the final sample's)."""
    pos, vel = np.asarray(pos, dtype=float), np.asarray(vel, dtype=float)
    t = len(pos)
    keep = np.unique(np.linspace(0, t - 1, min(t, max_samples)).round().astype(int))
    r = kappa * d
    few = keep[np.unique(np.linspace(0, len(keep) - 1, CONNECTIVITY_SAMPLES).round().astype(int))]
    if pos.shape[1] > CONNECTIVITY_DENSE_MAX:
        few = keep[-1:]
    series = {
        "order": [order(pos[k], vel[k], r) for k in keep],
        "union": [union(pos[k], r) for k in keep],
        "connectivity": [connectivity(pos[k], r) for k in few],
        "vicsek": [vicsek(vel[k]) for k in keep],
    }
    out: dict = {"safety": min(safety(pos[k], radius) for k in keep), "kappa": kappa}
    for name, values in series.items():
        known = [v for v in values if v is not None]
        out[name] = {"mean": float(np.mean(known)) if known else None, "final": values[-1]}
    return out


def working(pos: ArrayLike, failed: ArrayLike, target: ArrayLike, r: float) -> dict:
    """The formation of the robots that still work, at positions (N, 2) [m] with ``failed``
    (N,) bool: ``robots`` (how many work), ``components`` of their proximity graph (links
    shorter than ``r`` [m]; 0 without a working robot) and ``target_min``, the distance [m] of
    the working robot nearest to the ``target`` (2,) [m] (``None`` without one). The
    failure-tolerance study calls a run intact when ``components == 1`` and ``target_min``
    is within ``d`` (``docs/robustness.md``)."""
    pos = np.asarray(pos, dtype=float)[~np.asarray(failed, dtype=bool)]
    n = len(pos)
    near = float(np.min(np.hypot(*(pos - np.asarray(target, float)).T))) if n else None
    return {"robots": n, "components": components(n, proximity_pairs(pos, r)) if n else 0,
            "target_min": near}  # fmt: skip


def of_run(scenario, traj) -> dict:
    """The summary's ``robustness`` of a run of ``scenario``: :func:`run_metrics`, the
    :func:`working` robots' formation at the last sample and, with faults, the robots failed
    by the end of the recorded trajectory ``traj`` by mode."""
    s = scenario
    d = s.formation.desired_distance
    out = run_metrics(traj.pos, traj.vel, d, radius=s.plant.radius)
    failed = np.zeros(s.n_robots, dtype=bool)
    if s.faults.active:
        when, mode = fault_schedule(s.faults, s.n_robots, s.seed, s.timestep)
        failed = when <= round(traj.t[-1] / s.timestep)
        out["failed"] = {m: int(np.sum(mode[failed] == k + 1)) for k, m in enumerate(MODES)}
    out["working"] = working(traj.pos[-1], failed, s.target.position, KAPPA * d)
    return out
