"""First key study, Merheb et al. 2018 [8] (paper eqs. 2-7), in two readings.

As printed, eqs. 4 and 6 are scalars with no direction that change sign at 1 m rather than at
``d_des``. Eq. 7, ``a = b exp(-d_des^2 / c)``, is exactly the zero crossing of the Gazi-Passino
attraction/repulsion function (Gazi & Passino, IEEE TAC 48(4), 2003), so by default eqs. 6-7 are
read as that function (``variant = "gazi_passino"``, :func:`merheb2018`):

    f_att = -beta (p_i - p_t)                                                   (2)
    f_rep = alpha (2 / c_o) exp(-xi_o^2 / c_o) (p_i - p_o)                      (3, 4)
    f_int = -(p_i - p_j) (a - b exp(-xi_j^2 / c)),  a = b exp(-d_des^2 / c)     (5-7)

``variant = "printed"`` (:func:`merheb2018_printed`) takes eqs. 4 and 6 literally, eq. 4 along
``u(p_i - p_o)`` and eq. 6 along ``u(p_j - p_i)``:

    f_rep = -alpha exp(-xi_o^2 / c_o) (2 / c_o) (xi_o^2 - 1) u(p_i - p_o)       (4)
    f_int = (a + b exp(-xi_j^2)) (2 / c) (xi_j^2 - 1) u(p_j - p_i)              (6)

The paper gives no ``alpha`` or ``c_o``. The readings, the defaults and why, and the numbers they
give (the 2.490 m / 1.438 m triangle of Fig. 4): ``docs/fields/merheb2018.md``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from mjswarm.checks import choice, number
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

NAME = "merheb2018"
VARIANTS = {"gazi_passino": 0, "printed": 1}  # reading -> its code, the last packed parameter
CODE_GAZI_PASSINO = VARIANTS["gazi_passino"]
CODE_PRINTED = VARIANTS["printed"]
VARIANT = 7  # index of the reading's code in the packed parameters


def _attraction(pos, vel, target, beta):
    r, r_dot, d, active = target_terms(pos, vel, target)
    g = np.full(d.shape, -beta)
    return radial_sum(r, r_dot, d, g, 0.0 * g, active)


def merheb2018(
    pos, vel, target, obstacles, d_des, beta, alpha, b, c, c_obstacle, sensing_range=math.inf,
    shapes=None,
):  # fmt: skip
    """Reference velocity of eqs. 2-7, Gazi-Passino reading.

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
        shapes: (K, 6) walls and boxes, sensed at their nearest points (``fields.common``).

    Returns:
        (v_ref (N, 2) [m/s], dv_ref (N, 2) [m/s^2]).
    """
    v_ref, dv_ref = _attraction(pos, vel, target, beta)

    r, r_dot = obstacle_offsets(pos, vel, obstacles, shapes)
    d, active = sensed_distances(r, sensing_range)
    gauss = np.exp(-(d**2) / c_obstacle)
    g = alpha * (2.0 / c_obstacle) * gauss
    dg = -(2.0 * d / c_obstacle) * g
    v, dv = radial_sum(r, r_dot, d, g, dg, active)
    v_ref = v_ref + v
    dv_ref = dv_ref + dv

    a = b * math.exp(-(d_des**2) / c)
    r = pos[:, None, :] - pos[None, :, :]
    d, active = sensed_distances(r, sensing_range)
    gauss = b * np.exp(-(d**2) / c)
    g = gauss - a
    dg = -(2.0 * d / c) * gauss
    v, dv = radial_sum(r, vel[:, None, :] - vel[None, :, :], d, g, dg, active)
    return v_ref + v, dv_ref + dv


def merheb2018_printed(
    pos, vel, target, obstacles, d_des, beta, alpha, b, c, c_obstacle, sensing_range=math.inf,
    shapes=None,
):  # fmt: skip
    """Reference velocity of eqs. 2-7 as printed (eq. 4 along ``u(p_i - p_o)``, eq. 6 along
    ``u(p_j - p_i)``, both changing sign at 1 m). Arguments and returns as :func:`merheb2018`.
    """
    v_ref, dv_ref = _attraction(pos, vel, target, beta)

    # Eq. 4 along u(p_i - p_o): g = f / d = -alpha (2/c_o) exp(-d^2/c_o) (d - 1/d).
    r, r_dot = obstacle_offsets(pos, vel, obstacles, shapes)
    d, active = sensed_distances(r, sensing_range)
    k = -alpha * (2.0 / c_obstacle) * np.exp(-(d**2) / c_obstacle)
    g = k * (d - 1.0 / d)
    dg = k * (1.0 + 1.0 / d**2) - (2.0 * d / c_obstacle) * g
    v, dv = radial_sum(r, r_dot, d, g, dg, active)
    v_ref = v_ref + v
    dv_ref = dv_ref + dv

    # Eq. 6 along u(p_j - p_i) = -r / d: g = -(a + b exp(-d^2)) (2/c) (d - 1/d).
    a = b * math.exp(-(d_des**2) / c)
    r = pos[:, None, :] - pos[None, :, :]
    d, active = sensed_distances(r, sensing_range)
    gauss = b * np.exp(-(d**2))
    g = -(a + gauss) * (2.0 / c) * (d - 1.0 / d)
    dg = (2.0 / c) * (2.0 * d * gauss * (d - 1.0 / d) - (a + gauss) * (1.0 + 1.0 / d**2))
    v, dv = radial_sum(r, vel[:, None, :] - vel[None, :, :], d, g, dg, active)
    return v_ref + v, dv_ref + dv


def kernel(pos, vel, target, obstacles, p, shapes=None):
    """Eqs. 2-7 in the reading ``p[VARIANT]`` with the packed parameters ``p`` of :meth:`pack`."""
    if int(p[VARIANT]) == CODE_PRINTED:
        return merheb2018_printed(pos, vel, target, obstacles, p[0], p[1], p[2], p[3], p[4],
                                  p[5], p[6], shapes)  # fmt: skip
    return merheb2018(pos, vel, target, obstacles, p[0], p[1], p[2], p[3], p[4], p[5], p[6],
                      shapes)  # fmt: skip


# --- scalar gains of the compiled loop (mjswarm.robot.onboard): the same equations per pair ----


@jit
def target_gain(d, p):
    """``(g, dg)`` of eq. 2 (``p`` as :func:`kernel`): ``-beta``, constant."""
    return -p[1], 0.0


@jit
def obstacle_gain(d, p):
    """``(g, dg, active)`` of eq. 4 (reading ``p[VARIANT]``) for a sensed obstacle at ``d`` [m]."""
    alpha, c_o = p[2], p[5]
    if int(p[VARIANT]) == CODE_PRINTED:
        k = -alpha * (2.0 / c_o) * math.exp(-(d**2) / c_o)
        g = k * (d - 1.0 / d)
        return g, k * (1.0 + 1.0 / d**2) - (2.0 * d / c_o) * g, True
    g = alpha * (2.0 / c_o) * math.exp(-(d**2) / c_o)
    return g, -(2.0 * d / c_o) * g, True


@jit
def neighbour_gain(d, p):
    """``(g, dg)`` of eqs. 6-7 (reading ``p[VARIANT]``) for a sensed neighbour at ``d`` [m] > 0."""
    d_des, b, c = p[0], p[3], p[4]
    a = b * math.exp(-(d_des**2) / c)
    if int(p[VARIANT]) == CODE_PRINTED:
        gauss = b * math.exp(-(d**2))
        g = -(a + gauss) * (2.0 / c) * (d - 1.0 / d)
        return g, (2.0 / c) * (2.0 * d * gauss * (d - 1.0 / d) - (a + gauss) * (1.0 + 1.0 / d**2))
    gauss = b * math.exp(-(d**2) / c)
    return gauss - a, -(2.0 * d / c) * gauss


@dataclass(frozen=True)
class Merheb2018:
    """Parameters of the first key study's field (the scenario's ``[field]`` section).

    Attributes:
        beta: attraction gain [1/s].
        alpha: obstacle potential height [m^2/s] (not given in the paper).
        b: interaction gain [1/s].
        c: interaction width [m^2].
        c_obstacle: obstacle potential width [m^2] (not given in the paper).
        variant: ``"gazi_passino"`` (default) or ``"printed"`` (module docstring).
        sensing_range: range of neighbour and obstacle sensing [m].
        d_lim_obstacle: not part of eqs. 2-7: the repulsive region [m] that phase tracking and
            drawings use, the second study's, so that both fields are measured alike.

    The desired distance ``d_des`` of eq. 7 is the formation's, passed to :meth:`reference`.
    """

    beta: float = 1.0
    alpha: float = 100.0
    b: float = 1.0
    c: float = 37.66
    c_obstacle: float = 8.0
    variant: str = "gazi_passino"
    sensing_range: float = math.inf
    d_lim_obstacle: float = 5.752
    kind: str = dataclasses.field(default=NAME, kw_only=True)

    def __post_init__(self) -> None:
        check_kind("field", self.kind, NAME)
        for key, strict in (("beta", True), ("alpha", False), ("b", False), ("c", True),
                            ("c_obstacle", True), ("d_lim_obstacle", True)):  # fmt: skip
            value = number(f"field.{key}", getattr(self, key), low=0.0, strict=strict)
            object.__setattr__(self, key, value)
        choice("field.variant", self.variant, VARIANTS)
        sensing = number("field.sensing_range", self.sensing_range, low=0.0, allow_inf=True)
        object.__setattr__(self, "sensing_range", sensing)

    def reference(self, pos, vel, target, obstacles, *, d_des: float = 5.0, shapes=None):
        """(v_ref (N, 2) [m/s], dv_ref (N, 2) [m/s^2]) for pos, vel (N, 2), target (2,),
        obstacles (M, 2) and the desired distance ``d_des`` [m] (default the paper's 5 m), and the
        walls and boxes ``shapes`` (K, 6), sensed at their nearest points (docs/walls.md)."""
        pos, vel, target, obstacles = as_state(pos, vel, target, obstacles)
        p = self.pack(number("formation.desired_distance", d_des, low=0.0))
        return kernel(pos, vel, target, obstacles, p, as_shapes(shapes))

    def pack(self, d_des: float) -> tuple[float, ...]:
        """``(d_des, beta, alpha, b, c, c_obstacle, sensing_range, variant code)``."""
        params = (self.beta, self.alpha, self.b, self.c, self.c_obstacle, self.sensing_range)
        return (float(d_des), *params, float(VARIANTS[self.variant]))


KIND = register(
    Kind(
        family="field",
        name=NAME,
        params=Merheb2018,
        summary="first key study, Merheb et al. 2018 (eqs. 2-7)",
        doc="docs/fields/merheb2018.md",
        pack=Merheb2018.pack,
        kernels={
            "target_gain": target_gain,
            "obstacle_gain": obstacle_gain,
            "neighbour_gain": neighbour_gain,
        },  # fmt: skip
    )
)
