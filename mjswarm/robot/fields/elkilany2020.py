"""Second key study, Elkilany et al. 2020 [11] (paper eqs. 8-12), the field of Table III.

    f_att = -(p_i - p_t) / d_lim_t                      if d_t < d_lim_t          (8)
            -(p_i - p_t) / d_t                          otherwise
    xi_rep = (1/d_o^2)(1/d_o - 1/d_lim_o) - (d_o - d_lim_o)                       (9)
    f_rep = xi_rep u(p_i - p_o)   if d_o < d_lim_o, else 0                        (10)
    xi_int = (1/d_ij^2)(1/d_ij - 1/d_des) - (d_ij - d_des)                        (11)
    f_int = xi_int u(p_i - p_j)   if d_ij < d_des, else -(p_i - p_j) / d_ij       (12)

with ``u`` the unit vector, ``v_ref_i = f_att + sum_o f_rep + sum_j f_int`` over what robot ``i``
senses (obstacles and neighbours within ``sensing_range``). The equilibrium triangle, the paper's
numbers and the readings chosen: ``docs/fields/elkilany2020.md``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from mjswarm.checks import number
from mjswarm.robot.fields.common import (
    as_shapes,
    as_state,
    check_kind,
    obstacle_offsets,
    radial_sum,
    sensed_distances,
    target_terms,
)
from mjswarm.robot.jit import jit
from mjswarm.robot.kinds import Kind, register

NAME = "elkilany2020"


def inverse_cubic(d, d_lim):
    """``g = xi / d`` and ``g'`` for ``xi = (1/d^2)(1/d - 1/d_lim) - (d - d_lim)`` (eqs. 9, 11)."""
    g = d**-4 - d**-3 / d_lim - 1.0 + d_lim / d
    dg = -4.0 * d**-5 + 3.0 * d**-4 / d_lim - d_lim / d**2
    return g, dg


@jit
def _inverse_cubic_scalar(inv, d_lim):
    """:func:`inverse_cubic` for one distance ``1 / inv``, with products instead of powers."""
    inv2 = inv * inv
    inv3 = inv2 * inv
    inv4 = inv2 * inv2
    g = inv4 - inv3 / d_lim - 1.0 + d_lim * inv
    return g, -4.0 * inv4 * inv + 3.0 * inv4 / d_lim - d_lim * inv2


def elkilany2020(
    pos, vel, target, obstacles, d_des, d_lim_target, d_lim_obstacle, sensing_range=math.inf,
    shapes=None,
):  # fmt: skip
    """Reference velocity of eqs. 8-12.

    Args:
        pos: (N, 2) robot positions [m].
        vel: (N, 2) robot velocities [m/s].
        target: (2,) target position [m].
        obstacles: (M, 2) point obstacle positions [m]; M may be 0.
        d_des: desired distance between robots [m] (eqs. 11-12).
        d_lim_target: radius inside which the attraction fades linearly [m] (eq. 8).
        d_lim_obstacle: obstacle detection radius [m] (eqs. 9-10).
        sensing_range: neighbours and obstacles farther than this are not sensed [m]; default inf.
        shapes: (K, 6) walls and boxes, sensed at their nearest points (``fields.common``).

    Returns:
        (v_ref (N, 2) [m/s], dv_ref (N, 2) [m/s^2]), ``dv_ref`` being the derivative of ``v_ref``
        along the current velocities.
    """
    # Attraction (eq. 8): linear inside d_lim_target, unit vector outside.
    r, r_dot, d, active = target_terms(pos, vel, target)
    inside = d < d_lim_target
    g = np.where(inside, -1.0 / d_lim_target, -1.0 / d)
    dg = np.where(inside, 0.0, 1.0 / d**2)
    v_ref, dv_ref = radial_sum(r, r_dot, d, g, dg, active)

    # Obstacle repulsion (eqs. 9-10), only inside d_lim_obstacle.
    r, r_dot = obstacle_offsets(pos, vel, obstacles, shapes)
    d, active = sensed_distances(r, sensing_range)
    active = active * np.where(d < d_lim_obstacle, 1.0, 0.0)
    g, dg = inverse_cubic(d, d_lim_obstacle)
    v, dv = radial_sum(r, r_dot, d, g, dg, active)
    v_ref = v_ref + v
    dv_ref = dv_ref + dv

    # Interaction (eqs. 11-12): repulsive below d_des, unit attraction above.
    r = pos[:, None, :] - pos[None, :, :]
    d, active = sensed_distances(r, sensing_range)
    g_rep, dg_rep = inverse_cubic(d, d_des)
    near = d < d_des
    g = np.where(near, g_rep, -1.0 / d)
    dg = np.where(near, dg_rep, 1.0 / d**2)
    v, dv = radial_sum(r, vel[:, None, :] - vel[None, :, :], d, g, dg, active)
    return v_ref + v, dv_ref + dv


def kernel(pos, vel, target, obstacles, p, shapes=None):
    """:func:`elkilany2020` with the packed parameters ``p`` of :func:`pack`."""
    return elkilany2020(pos, vel, target, obstacles, p[0], p[1], p[2], p[3], shapes)


# --- scalar gains of the compiled loop (mjswarm.robot.onboard): the same equations per pair ----


@jit
def target_gain(d, p):
    """``(g, dg)`` of eq. 8 at distance ``d`` [m] > 0 from the target (``p`` as :func:`kernel`)."""
    if d < p[1]:
        return -1.0 / p[1], 0.0
    inv = 1.0 / d
    return -inv, inv * inv


@jit
def obstacle_gain(d, p):
    """``(g, dg, active)`` of eqs. 9-10 for a sensed obstacle at distance ``d`` [m] > 0."""
    if d < p[2]:
        g, dg = _inverse_cubic_scalar(1.0 / d, p[2])
        return g, dg, True
    return 0.0, 0.0, False


@jit
def neighbour_gain(d, p):
    """``(g, dg)`` of eqs. 11-12 for a sensed neighbour at distance ``d`` [m] > 0."""
    inv = 1.0 / d
    if d < p[0]:
        return _inverse_cubic_scalar(inv, p[0])
    return -inv, inv * inv


@dataclass(frozen=True)
class Elkilany2020:
    """Parameters of the second key study's field (the scenario's ``[field]`` section).

    Attributes:
        d_lim_target: radius inside which the attraction fades linearly [m] (eq. 8).
        d_lim_obstacle: obstacle detection radius [m] (eqs. 9-10); also the repulsive region
            that phase tracking and drawings use.
        sensing_range: neighbours and obstacles farther than this are not sensed [m].

    The desired distance ``d_des`` of eqs. 11-12 is the formation's (``formation.
    desired_distance``), passed to :meth:`reference`.
    """

    d_lim_target: float = 5.0
    d_lim_obstacle: float = 5.752
    sensing_range: float = math.inf
    kind: str = dataclasses.field(default=NAME, kw_only=True)

    def __post_init__(self) -> None:
        check_kind("field", self.kind, NAME)
        for key in ("d_lim_target", "d_lim_obstacle"):
            object.__setattr__(self, key, number(f"field.{key}", getattr(self, key), low=0.0))
        sensing = number("field.sensing_range", self.sensing_range, low=0.0, allow_inf=True)
        object.__setattr__(self, "sensing_range", sensing)

    def reference(self, pos, vel, target, obstacles, *, d_des: float = 5.0, shapes=None):
        """(v_ref (N, 2) [m/s], dv_ref (N, 2) [m/s^2]) for pos, vel (N, 2), target (2,),
        obstacles (M, 2) and the desired distance ``d_des`` [m] (default the paper's 5 m), and the
        walls and boxes ``shapes`` (K, 6), sensed at their nearest points (docs/walls.md)."""
        pos, vel, target, obstacles = as_state(pos, vel, target, obstacles)
        d_des = number("formation.desired_distance", d_des, low=0.0)
        return kernel(pos, vel, target, obstacles, self.pack(d_des), as_shapes(shapes))

    def pack(self, d_des: float) -> tuple[float, ...]:
        """``(d_des, d_lim_target, d_lim_obstacle, sensing_range)`` for the law."""
        return (float(d_des), self.d_lim_target, self.d_lim_obstacle, self.sensing_range)


KIND = register(
    Kind(
        family="field",
        name=NAME,
        params=Elkilany2020,
        summary="second key study, Elkilany et al. 2020 (eqs. 8-12)",
        doc="docs/fields/elkilany2020.md",
        pack=Elkilany2020.pack,
        kernels={
            "target_gain": target_gain,
            "obstacle_gain": obstacle_gain,
            "neighbour_gain": neighbour_gain,
        },  # fmt: skip
    )
)
