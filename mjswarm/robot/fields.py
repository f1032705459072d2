"""Potential-field reference velocities for aggregation and formation (paper Section III).

Each robot ``i`` follows the reference velocity

    v_ref_i = f_att(p_i, p_t) + sum_o f_rep(p_i, p_o) + sum_j f_int(p_i, p_j),

the sum of an attraction to the target ``p_t``, a repulsion from every sensed point obstacle
``p_o`` and an interaction with every sensed neighbour ``p_j``. The fields are decentralised: row
``i`` depends only on robot ``i``'s own position and velocity and on what it senses (the target
always; obstacles and neighbours only within ``sensing_range`` [m], default ``inf``).

Every term has the radial form ``g(d) r`` with ``r = p_i - p_x`` and ``d = |r|``, so its time
derivative along the current velocities is exact and cheap:

    d/dt [g(d) r] = g(d) r_dot + g'(d) (r . r_dot / d) r,   r_dot = v_i - v_x

(``v_x = 0`` for the static target and obstacles). Every field returns ``(v_ref, dv_ref)``, where
``dv_ref_i = sum_j (d v_ref_i / d p_j) . vel_j`` is this directional derivative: the sliding-mode
controller needs ``dv_ref`` as feed-forward (eqs. 16, 17, 21), and eq. 12 jumps at ``d_des``, so a
finite difference of ``v_ref`` would inject spikes. On a discontinuity surface the derivative of
the active branch is returned.

Second key study, Elkilany et al. 2020 [11] (eqs. 8-12), :func:`elkilany2020`:

    f_att = -(p_i - p_t) / d_lim_t                      if d_t < d_lim_t          (8)
            -(p_i - p_t) / d_t                          otherwise
    xi_rep = (1/d_o^2)(1/d_o - 1/d_lim_o) - (d_o - d_lim_o)                       (9)
    f_rep = xi_rep u(p_i - p_o)   if d_o < d_lim_o, else 0                        (10)
    xi_int = (1/d_ij^2)(1/d_ij - 1/d_des) - (d_ij - d_des)                        (11)
    f_int = xi_int u(p_i - p_j)   if d_ij < d_des, else -(p_i - p_j) / d_ij       (12)

with ``u`` the unit vector. Three robots with ``d_des = d_lim_t = 5`` m settle in an equilateral
triangle centred on the target whose side ``s`` balances the two neighbours' radial repulsion
against the attraction, ``sqrt(3) xi_int(s) = s / (sqrt(3) d_lim_t)``: ``s = 4.688`` m, and
``s / sqrt(3) = 2.707`` m from the target. The paper reports 4.69 m and 2.72 m (Table III,
Section VI); its 2.72 m is inconsistent with its own 4.69 m (4.69 / sqrt(3) = 2.708 m) and is not
reproduced here.

First key study, Merheb et al. 2018 [8] (eqs. 2-7), :func:`merheb2018` and
:func:`merheb2018_printed`. As printed, eqs. 4 and 6 are scalars with no direction, change sign at
``xi = 1`` m rather than at ``d_des``, and eq. 6 lacks the ``1/c`` in its exponent. Eq. 7,
``a = b exp(-d_des^2 / c)``, is exactly the zero crossing of the Gazi-Passino attraction/repulsion
function ``g(y) = -y (a - b exp(-|y|^2 / c))`` (Gazi & Passino, IEEE TAC 48(4), 2003), so eqs. 6-7
are read as that function. Two readings are implemented:

- ``gazi_passino`` (default, :func:`merheb2018`):

      f_att = -beta (p_i - p_t)                                                   (2)
      f_rep = alpha (2 / c_o) exp(-xi_o^2 / c_o) (p_i - p_o)                      (3, 4)
      f_int = -(p_i - p_j) (a - b exp(-xi_j^2 / c)),  a = b exp(-d_des^2 / c)     (5-7)

  ``f_rep`` is the negative gradient of the Gaussian obstacle potential
  ``alpha exp(-xi_o^2 / c_o)``, i.e. eq. 4 read as a vector; ``f_int`` is repulsive below ``d_des``
  and attractive above it. The triangle side solves ``b (exp(-s^2/c) - exp(-d_des^2/c)) = beta/3``:
  with ``beta = b = 1``, ``c = 37.66``, ``d_des = 5`` it is ``s = 2.490`` m, ``1.438`` m from the
  target, the paper's Fig. 4 result, which misses the desired 5 m / 2.88 m as the paper concludes
  (the linear attraction grows with the distance and absorbs the interaction).
- ``printed`` (:func:`merheb2018_printed`), eqs. 4 and 6 literally as scalars, eq. 4 applied along
  ``u(p_i - p_o)`` (positive = away from the obstacle) and eq. 6 along ``u(p_j - p_i)`` (positive =
  towards the neighbour):

      f_rep = -alpha exp(-xi_o^2 / c_o) (2 / c_o) (xi_o^2 - 1) u(p_i - p_o)         (4)
      f_int = (a + b exp(-xi_j^2)) (2 / c) (xi_j^2 - 1) u(p_j - p_i)                (6)

  so the obstacle repels only inside 1 m and attracts beyond it, and neighbours repel inside 1 m
  and attract beyond it, whatever ``d_des`` is. It is implemented for completeness and is not
  expected to form the triangle.

The paper gives no values for ``alpha`` and ``c_o`` (``c_obstacle``). The defaults are
``c_obstacle = 8`` m^2 and ``alpha = 100`` m^2/s. The width gives the Gaussian obstacle about the
reach of the second study's ``d_lim_obstacle = 5.752`` m: the potential is down to
``exp(-5.752^2 / 8) = 1.6 %`` there. The height makes the obstacle a barrier: the repulsion peaks at
``xi_o = sqrt(c_o / 2) = 2`` m with ``alpha sqrt(2 / c_o) e^-1/2 = 30`` m/s. That is above the
25 m/s speed limit and above the attraction a robot feels next to the obstacle of the paper
scenario (``beta |p_i - p_t| = 16.3 +- 2`` m/s), so a robot heading for the obstacle is turned away
before it reaches the peak. At 5.752 m the repulsion is down to 2.3 m/s, and at the target, 16.3 m
from the obstacle, to 2e-12 m/s, so the formation of Fig. 4 is undisturbed. Stronger obstacles hold
robots on the saddle behind the obstacle: with ``alpha = 300`` the sides are still up to 0.19 m off
after 20 s.
Following ``clip_speed(v_ref, 25 m/s)`` kinematically from the paper's start (``p += dt v``,
``dt = 1`` ms, 80 s), the robots pass the obstacle at no less than 4.10 m (1.73 m with
``alpha = 0``), and settle in the 2.490 m / 1.438 m triangle after 22 s. The printed variant with
the same gains collapses the three robots onto one point (eq. 6 repels only inside 1 m, and with
at most ``2 (a + b) / c = 0.08`` m/s), held 0.85 m from the obstacle by eq. 4's attraction beyond
1 m, 15 m short of the target.

The core functions are plain functions over float arrays and scalars, vectorised over ``(N, K)``
pair arrays and free of Python objects and exceptions, so that numba can compile the same source.
Coincident points (``d = 0``: self pairs, robots on top of each other or of an obstacle) have no
direction and contribute nothing, which guards every division.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Protocol

import numpy as np

__all__ = [
    "Elkilany2020",
    "Merheb2018",
    "PotentialField",
    "clip_speed",
    "elkilany2020",
    "merheb2018",
    "merheb2018_printed",
]

# Below this distance [m] two points count as coincident: the term has no direction and is
# dropped. Small enough never to matter physically, large enough that d^-5 cannot overflow.
_D_MIN = 1e-9


# --- hot path: plain functions over float arrays and scalars --------------------------------


def _radial_sum(r, r_dot, d, g, dg, active):
    """Sum ``g(d) r`` over the pair axis, and its time derivative.

    Args:
        r: (N, K, 2) displacements ``p_i - p_x`` [m].
        r_dot: (N, K, 2) or broadcastable, their rates ``v_i - v_x`` [m/s].
        d: (N, K) distances ``|r|``, already made safe for division (> 0) [m].
        g, dg: (N, K) radial gain ``g(d)`` [1/s] and its slope ``g'(d)`` [1/(m s)].
        active: (N, K) 1.0 where the term acts, 0.0 elsewhere.

    Returns:
        ((N, 2) sum of ``g r`` [m/s], (N, 2) its time derivative [m/s^2]).
    """
    w = active * g
    w_radial = active * dg * np.sum(r * r_dot, axis=2) / d
    v = np.sum(w[:, :, None] * r, axis=1)
    dv = np.sum(w[:, :, None] * r_dot + w_radial[:, :, None] * r, axis=1)
    return v, dv


def _distances(r, sensing_range):
    """Distances of (N, K, 2) displacements, safe for division, and which ones are sensed."""
    d = np.sqrt(np.sum(r * r, axis=2))
    sensed = (d > _D_MIN) & (d <= sensing_range)
    return np.where(sensed, d, 1.0), np.where(sensed, 1.0, 0.0)


def _inverse_cubic(d, d_lim):
    """``g = xi / d`` and ``g'`` for ``xi = (1/d^2)(1/d - 1/d_lim) - (d - d_lim)`` (eqs. 9, 11)."""
    g = d**-4 - d**-3 / d_lim - 1.0 + d_lim / d
    dg = -4.0 * d**-5 + 3.0 * d**-4 / d_lim - d_lim / d**2
    return g, dg


def _target_terms(pos, vel, target):
    """Displacements to the (always sensed) target and their safe distances."""
    r = (pos - target)[:, None, :]
    d = np.sqrt(np.sum(r * r, axis=2))
    at_target = d <= _D_MIN
    return r, vel[:, None, :], np.where(at_target, 1.0, d), np.where(at_target, 0.0, 1.0)


def elkilany2020(
    pos, vel, target, obstacles, d_des, d_lim_target, d_lim_obstacle, sensing_range=math.inf
):
    """Reference velocity of the second key study, Elkilany et al. 2020 (eqs. 8-12).

    Args:
        pos: (N, 2) robot positions [m].
        vel: (N, 2) robot velocities [m/s].
        target: (2,) target position [m].
        obstacles: (M, 2) point obstacle positions [m]; M may be 0.
        d_des: desired distance between robots [m] (eqs. 11-12).
        d_lim_target: radius inside which the attraction fades linearly [m] (eq. 8).
        d_lim_obstacle: obstacle detection radius [m] (eqs. 9-10).
        sensing_range: neighbours and obstacles farther than this are not sensed [m]; default inf.

    Returns:
        (v_ref (N, 2) [m/s], dv_ref (N, 2) [m/s^2]), ``dv_ref`` being the derivative of ``v_ref``
        along the current velocities.
    """
    # Attraction (eq. 8): linear inside d_lim_target, unit vector outside.
    r, r_dot, d, active = _target_terms(pos, vel, target)
    inside = d < d_lim_target
    g = np.where(inside, -1.0 / d_lim_target, -1.0 / d)
    dg = np.where(inside, 0.0, 1.0 / d**2)
    v_ref, dv_ref = _radial_sum(r, r_dot, d, g, dg, active)

    # Obstacle repulsion (eqs. 9-10), only inside d_lim_obstacle.
    r = pos[:, None, :] - obstacles[None, :, :]
    d, active = _distances(r, sensing_range)
    active = active * np.where(d < d_lim_obstacle, 1.0, 0.0)
    g, dg = _inverse_cubic(d, d_lim_obstacle)
    v, dv = _radial_sum(r, vel[:, None, :], d, g, dg, active)
    v_ref = v_ref + v
    dv_ref = dv_ref + dv

    # Interaction (eqs. 11-12): repulsive below d_des, unit attraction above.
    r = pos[:, None, :] - pos[None, :, :]
    d, active = _distances(r, sensing_range)
    g_rep, dg_rep = _inverse_cubic(d, d_des)
    near = d < d_des
    g = np.where(near, g_rep, -1.0 / d)
    dg = np.where(near, dg_rep, 1.0 / d**2)
    v, dv = _radial_sum(r, vel[:, None, :] - vel[None, :, :], d, g, dg, active)
    return v_ref + v, dv_ref + dv


def merheb2018(
    pos, vel, target, obstacles, d_des, beta, alpha, b, c, c_obstacle, sensing_range=math.inf
):
    """Reference velocity of the first key study, Merheb et al. 2018, Gazi-Passino reading.

    Eqs. 2-7 with eq. 4 read as the negative gradient of a Gaussian obstacle potential and eq. 6
    as the Gazi-Passino attraction/repulsion function (see the module docstring).

    Args:
        pos: (N, 2) robot positions [m].
        vel: (N, 2) robot velocities [m/s].
        target: (2,) target position [m].
        obstacles: (M, 2) point obstacle positions [m]; M may be 0.
        d_des: desired distance between robots [m] (eq. 7).
        beta: attraction gain [1/s] (eq. 2).
        alpha: obstacle potential height [m^2/s] (eq. 4).
        b: interaction gain [1/s] (eqs. 6-7).
        c: interaction width [m^2] (eqs. 6-7).
        c_obstacle: obstacle potential width [m^2] (eq. 4).
        sensing_range: neighbours and obstacles farther than this are not sensed [m]; default inf.

    Returns:
        (v_ref (N, 2) [m/s], dv_ref (N, 2) [m/s^2]).
    """
    r, r_dot, d, active = _target_terms(pos, vel, target)
    g = np.full(d.shape, -beta)
    v_ref, dv_ref = _radial_sum(r, r_dot, d, g, 0.0 * g, active)

    r = pos[:, None, :] - obstacles[None, :, :]
    d, active = _distances(r, sensing_range)
    gauss = np.exp(-(d**2) / c_obstacle)
    g = alpha * (2.0 / c_obstacle) * gauss
    dg = -(2.0 * d / c_obstacle) * g
    v, dv = _radial_sum(r, vel[:, None, :], d, g, dg, active)
    v_ref = v_ref + v
    dv_ref = dv_ref + dv

    a = b * math.exp(-(d_des**2) / c)
    r = pos[:, None, :] - pos[None, :, :]
    d, active = _distances(r, sensing_range)
    gauss = b * np.exp(-(d**2) / c)
    g = gauss - a
    dg = -(2.0 * d / c) * gauss
    v, dv = _radial_sum(r, vel[:, None, :] - vel[None, :, :], d, g, dg, active)
    return v_ref + v, dv_ref + dv


def merheb2018_printed(
    pos, vel, target, obstacles, d_des, beta, alpha, b, c, c_obstacle, sensing_range=math.inf
):
    """Reference velocity of the first key study, Merheb et al. 2018, eqs. 2-7 as printed.

    Eq. 4 acts along ``u(p_i - p_o)`` and eq. 6 along ``u(p_j - p_i)``; both change sign at 1 m
    (see the module docstring). Implemented for completeness: it does not form the triangle.
    Arguments and returns as :func:`merheb2018`.
    """
    r, r_dot, d, active = _target_terms(pos, vel, target)
    g = np.full(d.shape, -beta)
    v_ref, dv_ref = _radial_sum(r, r_dot, d, g, 0.0 * g, active)

    # Eq. 4 along u(p_i - p_o): g = f / d = -alpha (2/c_o) exp(-d^2/c_o) (d - 1/d).
    r = pos[:, None, :] - obstacles[None, :, :]
    d, active = _distances(r, sensing_range)
    k = -alpha * (2.0 / c_obstacle) * np.exp(-(d**2) / c_obstacle)
    g = k * (d - 1.0 / d)
    dg = k * (1.0 + 1.0 / d**2) - (2.0 * d / c_obstacle) * g
    v, dv = _radial_sum(r, vel[:, None, :], d, g, dg, active)
    v_ref = v_ref + v
    dv_ref = dv_ref + dv

    # Eq. 6 along u(p_j - p_i) = -r / d: g = -(a + b exp(-d^2)) (2/c) (d - 1/d).
    a = b * math.exp(-(d_des**2) / c)
    r = pos[:, None, :] - pos[None, :, :]
    d, active = _distances(r, sensing_range)
    gauss = b * np.exp(-(d**2))
    g = -(a + gauss) * (2.0 / c) * (d - 1.0 / d)
    dg = (2.0 / c) * (2.0 * d * gauss * (d - 1.0 / d) - (a + gauss) * (1.0 + 1.0 / d**2))
    v, dv = _radial_sum(r, vel[:, None, :] - vel[None, :, :], d, g, dg, active)
    return v_ref + v, dv_ref + dv


def clip_speed(v_ref, dv_ref, v_max):
    """Clip each row of ``v_ref`` to norm ``v_max`` and differentiate the clipped vector.

    Where ``|v| > v_max`` the clipped vector is ``v v_max / |v|``, whose derivative is
    ``(v_max / |v|) (I - v_hat v_hat^T) dv``; elsewhere both pass through unchanged.

    Args:
        v_ref: (N, 2) reference velocities [m/s].
        dv_ref: (N, 2) their time derivatives [m/s^2].
        v_max: speed limit [m/s], >= 0.

    Returns:
        (clipped v_ref (N, 2) [m/s], its derivative (N, 2) [m/s^2]).
    """
    speed = np.sqrt(np.sum(v_ref * v_ref, axis=1))
    over = speed > v_max
    speed = np.where(over, speed, 1.0)
    scale = np.where(over, v_max / speed, 1.0)[:, None]
    v_hat = v_ref / speed[:, None]
    along = np.sum(v_hat * dv_ref, axis=1)[:, None]
    dv_clipped = np.where(over[:, None], scale * (dv_ref - along * v_hat), dv_ref)
    return scale * v_ref, dv_clipped


# --- user-facing wrappers ---------------------------------------------------------------------


class PotentialField(Protocol):
    """Anything that maps the swarm state to reference velocities and their derivatives."""

    def reference(
        self, pos: np.ndarray, vel: np.ndarray, target: np.ndarray, obstacles: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]: ...


def _check_number(name: str, value: object, *, allow_zero: bool = False, allow_inf: bool = False):
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
    if ok:
        x = float(value)
        ok = not math.isnan(x) and (allow_inf or math.isfinite(x))
        ok = ok and (x >= 0.0 if allow_zero else x > 0.0)
    if not ok:
        kind = "a number" if allow_inf else "a finite number"
        bound = ">= 0" if allow_zero else "> 0"
        if allow_inf:
            bound += " (inf allowed)"
        raise ValueError(f"field.{name} must be {kind} {bound}, got {value!r}")


def _as_state(pos, vel, target, obstacles):
    """Float arrays of the documented shapes, or a ValueError naming the wrong one."""
    pos = np.asarray(pos, dtype=float)
    vel = np.asarray(vel, dtype=float)
    target = np.asarray(target, dtype=float)
    obstacles = np.asarray(obstacles, dtype=float)
    if obstacles.size == 0:
        obstacles = obstacles.reshape(0, 2)
    if pos.ndim != 2 or pos.shape[1] != 2:
        raise ValueError(f"pos must have shape (N, 2), got {pos.shape}")
    if vel.shape != pos.shape:
        raise ValueError(f"vel must have the shape of pos {pos.shape}, got {vel.shape}")
    if target.shape != (2,):
        raise ValueError(f"target must have shape (2,), got {target.shape}")
    if obstacles.ndim != 2 or obstacles.shape[1] != 2:
        raise ValueError(f"obstacles must have shape (M, 2), got {obstacles.shape}")
    return pos, vel, target, obstacles


@dataclass(frozen=True)
class Elkilany2020:
    """Second key study, Elkilany et al. 2020 (eqs. 8-12); see :func:`elkilany2020`.

    Attributes:
        d_des: desired distance between robots [m].
        d_lim_target: radius inside which the attraction fades linearly [m].
        d_lim_obstacle: obstacle detection radius [m].
        sensing_range: range of neighbour and obstacle sensing [m].
    """

    d_des: float = 5.0
    d_lim_target: float = 5.0
    d_lim_obstacle: float = 5.752
    sensing_range: float = math.inf

    def __post_init__(self) -> None:
        _check_number("d_des", self.d_des)
        _check_number("d_lim_target", self.d_lim_target)
        _check_number("d_lim_obstacle", self.d_lim_obstacle)
        _check_number("sensing_range", self.sensing_range, allow_inf=True)

    def reference(
        self, pos: np.ndarray, vel: np.ndarray, target: np.ndarray, obstacles: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(v_ref (N, 2) [m/s], dv_ref (N, 2) [m/s^2]) for pos, vel (N, 2), target (2,),
        obstacles (M, 2)."""
        pos, vel, target, obstacles = _as_state(pos, vel, target, obstacles)
        return elkilany2020(
            pos,
            vel,
            target,
            obstacles,
            d_des=float(self.d_des),
            d_lim_target=float(self.d_lim_target),
            d_lim_obstacle=float(self.d_lim_obstacle),
            sensing_range=float(self.sensing_range),
        )


MERHEB2018_VARIANTS = ("gazi_passino", "printed")


@dataclass(frozen=True)
class Merheb2018:
    """First key study, Merheb et al. 2018 (eqs. 2-7); see :func:`merheb2018`.

    Attributes:
        d_des: desired distance between robots [m], through eq. 7.
        beta: attraction gain [1/s].
        alpha: obstacle potential height [m^2/s] (not given in the paper, see module docstring).
        b: interaction gain [1/s].
        c: interaction width [m^2].
        c_obstacle: obstacle potential width [m^2] (not given in the paper).
        variant: ``"gazi_passino"`` (default) or ``"printed"``.
        sensing_range: range of neighbour and obstacle sensing [m].
    """

    d_des: float = 5.0
    beta: float = 1.0
    alpha: float = 100.0
    b: float = 1.0
    c: float = 37.66
    c_obstacle: float = 8.0
    variant: str = "gazi_passino"
    sensing_range: float = math.inf

    def __post_init__(self) -> None:
        _check_number("d_des", self.d_des)
        _check_number("beta", self.beta)
        _check_number("alpha", self.alpha, allow_zero=True)
        _check_number("b", self.b, allow_zero=True)
        _check_number("c", self.c)
        _check_number("c_obstacle", self.c_obstacle)
        if self.variant not in MERHEB2018_VARIANTS:
            allowed = " or ".join(repr(v) for v in MERHEB2018_VARIANTS)
            raise ValueError(f"field.variant must be {allowed}, got {self.variant!r}")
        _check_number("sensing_range", self.sensing_range, allow_inf=True)

    def reference(
        self, pos: np.ndarray, vel: np.ndarray, target: np.ndarray, obstacles: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(v_ref (N, 2) [m/s], dv_ref (N, 2) [m/s^2]) for pos, vel (N, 2), target (2,),
        obstacles (M, 2)."""
        pos, vel, target, obstacles = _as_state(pos, vel, target, obstacles)
        function = merheb2018 if self.variant == "gazi_passino" else merheb2018_printed
        return function(
            pos,
            vel,
            target,
            obstacles,
            d_des=float(self.d_des),
            beta=float(self.beta),
            alpha=float(self.alpha),
            b=float(self.b),
            c=float(self.c),
            c_obstacle=float(self.c_obstacle),
            sensing_range=float(self.sensing_range),
        )
