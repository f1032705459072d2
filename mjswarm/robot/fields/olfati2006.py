"""The alpha-lattice of Olfati-Saber 2006 as a reference velocity ("Flocking for multi-agent
dynamic systems: algorithms and theory", IEEE TAC 51(3), 2006, Sections II, VII, VIII).

With the sigma-norm and its gradient (eqs. 8, 9), the bump function (eq. 10), the action
function (eqs. 15, 16) and the repulsive obstacle action (eq. 56):

    |z|_s   = (sqrt(1 + eps |z|^2) - 1) / eps,     s_eps(z) = z / sqrt(1 + eps |z|^2)
    rho_h(z) = 1 on [0, h),  (1 + cos(pi (z - h) / (1 - h))) / 2 on [h, 1],  0 otherwise
    phi(z)   = ((a + b) sigma1(z + c) + (a - b)) / 2,  sigma1(z) = z / sqrt(1 + z^2),
               c = |a - b| / sqrt(4 a b)   (0 < a <= b, so phi(0) = 0)
    phi_a(z) = rho_{h_a}(z / r_a) phi(z - d_a),      d_a = |d|_s, r_a = |r|_s, r = kappa d
    phi_b(z) = rho_{h_b}(z / d_b) (sigma1(z - d_b) - 1),   d_b = |d'|_s

Algorithm 2's acceleration is read as a velocity for our speed controllers (the gradient
terms only: the velocity-consensus and damping terms are dropped, since the velocity loop is
the PID/SMC's):

    v_ref_i = c_a sum_j phi_a(|p_j - p_i|_s) n_ij          (alpha: neighbours)
            + c_b sum_k phi_b(|p_k - p_i|_s) n_ik          (beta: point obstacles)
            - c_g sigma1(p_i - p_t)                        (gamma: the target)

with ``n_ij = s_eps(p_j - p_i)``; a point obstacle is its own beta-agent, and ``sigma1`` of a
vector is ``z / sqrt(1 + |z|^2)``. Every term has the radial form ``g(d) (p_i - p_x)``:

    g_a(d) = -c_a phi_a(s(d)) / w(d),   w = sqrt(1 + eps d^2),  s = (w - 1) / eps
    g_a'(d) = -c_a (phi_a'(s) d / w^2 - phi_a(s) eps d / w^3)     (beta alike)
    g_g(d) = -c_g / sqrt(1 + d^2),      g_g'(d) = c_g d / (1 + d^2)^(3/2)

so ``dv_ref`` is exact (:mod:`mjswarm.robot.fields.common`).

``variant = "barrier"`` (the default) adds to every neighbour and obstacle term a repulsion
that grows without bound before two bodies touch: with the gap ``x = d - d_c`` to the contact
distance ``d_c`` and ``x_0 = d_0 - d_c`` (``d_0`` where it starts: ``barrier_start * d`` for a
neighbour, ``d'`` for an obstacle), a speed [m/s] along ``(p_i - p_x) / d`` of

    B(d) = c_bar (x_0 - x)^2 / (x_0 x)  for d_c < d < d_0,  0 beyond d_0   (C^1 at d_0)
    g_bar = B / d,   g_bar' = B' / d - B / d^2,   B' = c_bar (x^2 - x_0^2) / (x_0 x^2)

(the gap is floored at ``1e-6 x_0``, so a pair already closer than ``d_c`` gets a finite, huge
push). ``variant = "olfati2006"`` is the paper's equations alone. The readings, the gains, the
force balance behind them and the numbers measured with them: ``docs/fields/olfati2006.md``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from mjswarm.checks import ConfigError, choice, number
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

NAME = "olfati2006"

VARIANTS = ("barrier", "olfati2006")  # the default, and the paper's equations alone
EPS_RANGE = (1e-6, 1e3)  # [1/m] field.eps: below, the sigma-norm's sqrt(1 + eps z^2) - 1 cancels

# packed parameters (Olfati2006.pack): index of each in ``p``
D_DES, D_ALPHA, R_ALPHA, A, B, C, H_ALPHA, H_BETA, EPS, C_ALPHA, C_BETA, C_GAMMA, D_BETA = range(13)
SENSING = 13
C_BAR, D_CONTACT, D_BAR_ALPHA, D_BAR_BETA = range(14, 18)  # the barrier (c_bar 0: none)
# derived words for the compiled kernels (pack): 1 / eps; per bump the end of its plateau in
# sigma-distance, h |r|_s, and the scale of its polynomial's argument (_bump_words); d_a - c
# and (a +- b) / 2; per barrier x_0 and c_bar / x_0
INV_EPS, Z_PLATEAU_ALPHA, T_SCALE_ALPHA, Y_SHIFT, HALF_SUM, HALF_DIFF = range(18, 24)
Z_PLATEAU_BETA, T_SCALE_BETA, X0_ALPHA, K_ALPHA, X0_BETA, K_BETA = range(24, 30)
GAP_FLOOR = 1e-6  # the barrier's gap x is floored at this fraction of x_0


# --- the paper's functions (NumPy, elementwise) ------------------------------------------------


def sigma_norm(z, eps):
    """The sigma-norm (eq. 8) of a distance ``z`` [m] (array): ``(sqrt(1 + eps z^2) - 1) / eps``."""
    return (np.sqrt(1.0 + eps * z * z) - 1.0) / eps


def bump(z, h):
    """The bump function ``rho_h`` (eq. 10) and its slope, elementwise."""
    z = np.asarray(z, dtype=float)
    inside = (z >= h) & (z <= 1.0)
    arg = math.pi * (z - h) / (1.0 - h)
    rho = np.where(z < h, 1.0, np.where(inside, 0.5 * (1.0 + np.cos(arg)), 0.0))
    slope = np.where(inside, -0.5 * math.pi / (1.0 - h) * np.sin(arg), 0.0)
    rho = np.where(z < 0.0, 0.0, rho)
    return rho, slope


def sigma1(z):
    """``z / sqrt(1 + z^2)`` elementwise (eq. 15)."""
    return z / np.sqrt(1.0 + z * z)


def phi(z, a, b):
    """The uneven sigmoid ``phi`` (eq. 15) and its slope."""
    c = abs(a - b) / math.sqrt(4.0 * a * b)
    y = z + c
    return 0.5 * ((a + b) * sigma1(y) + (a - b)), 0.5 * (a + b) / (1.0 + y * y) ** 1.5


def phi_alpha(z, p):
    """The action function ``phi_alpha`` (eq. 16) of a sigma-distance ``z`` and its slope, with
    the packed parameters ``p``."""
    rho, drho = bump(z / p[R_ALPHA], p[H_ALPHA])
    f, df = phi(z - p[D_ALPHA], p[A], p[B])
    return rho * f, drho / p[R_ALPHA] * f + rho * df


def phi_beta(z, p):
    """The repulsive action ``phi_beta`` (eq. 56) of a sigma-distance ``z`` and its slope."""
    rho, drho = bump(z / p[D_BETA], p[H_BETA])
    y = z - p[D_BETA]
    f, df = sigma1(y) - 1.0, 1.0 / (1.0 + y * y) ** 1.5
    return rho * f, drho / p[D_BETA] * f + rho * df


def barrier(d, start, p):
    """``(g, g')`` of the barrier (module docstring) at distances ``d`` [m] (array) for a term
    that starts at ``start`` [m]; zero where ``p[C_BAR]`` is 0 (the paper's variant)."""
    x0 = start - p[D_CONTACT]
    x = np.maximum(d - p[D_CONTACT], GAP_FLOOR * x0)
    inside = (d < start) & (p[C_BAR] > 0.0)
    big = p[C_BAR] * (x0 - x) ** 2 / (x0 * x)
    slope = np.where(x > GAP_FLOOR * x0, p[C_BAR] * (x * x - x0 * x0) / (x0 * x * x), 0.0)
    g = np.where(inside, big / d, 0.0)
    return g, np.where(inside, slope / d - big / (d * d), 0.0)


def _radial(action, gain, d, p):
    """``g(d)``, ``g'(d)`` of a sigma-norm action ``gain action(|.|_s) n`` at distance ``d``."""
    eps = p[EPS]
    w = np.sqrt(1.0 + eps * d * d)
    f, df = action((w - 1.0) / eps, p)
    return -gain * f / w, -gain * (df * d / (w * w) - f * eps * d / (w * w * w))


def olfati2006(pos, vel, target, obstacles, p, shapes=None):
    """Reference velocity of the alpha-lattice (module docstring) with the packed ``p``.

    Args:
        pos: (N, 2) robot positions [m]; vel: (N, 2) their velocities [m/s].
        target: (2,) target position [m]; obstacles: (M, 2) point obstacles [m]; M may be 0.
        p: the packed parameters of :meth:`Olfati2006.pack`.
        shapes: (K, 6) walls and boxes, sensed at their nearest points (``fields.common``).

    Returns:
        (v_ref (N, 2) [m/s], dv_ref (N, 2) [m/s^2]) (all neighbours and obstacles within
        ``p[SENSING]`` summed, all pairs: the readable reference).
    """
    r, r_dot, d, active = target_terms(pos, vel, target)
    g = -p[C_GAMMA] / np.sqrt(1.0 + d * d)
    dg = p[C_GAMMA] * d / (1.0 + d * d) ** 1.5
    v_ref, dv_ref = radial_sum(r, r_dot, d, g, dg, active)

    r, r_dot = obstacle_offsets(pos, vel, obstacles, shapes)
    d, active = sensed_distances(r, p[SENSING])
    g, dg = _radial(phi_beta, p[C_BETA], d, p)
    gb, dgb = barrier(d, p[D_BAR_BETA], p)
    v, dv = radial_sum(r, r_dot, d, g + gb, dg + dgb, active)
    v_ref, dv_ref = v_ref + v, dv_ref + dv

    r = pos[:, None, :] - pos[None, :, :]
    d, active = sensed_distances(r, p[SENSING])
    g, dg = _radial(phi_alpha, p[C_ALPHA], d, p)
    gb, dgb = barrier(d, p[D_BAR_ALPHA], p)
    v, dv = radial_sum(r, vel[:, None, :] - vel[None, :, :], d, g + gb, dg + dgb, active)
    return v_ref + v, dv_ref + dv


def kernel(pos, vel, target, obstacles, p, shapes=None):
    """:func:`olfati2006` with the packed parameters ``p`` of :meth:`Olfati2006.pack`."""
    return olfati2006(pos, vel, target, obstacles, p, shapes)


# --- scalar gains of the compiled loop (mjswarm.robot.onboard): the same equations per pair ----
# Rewritten for speed (docs/fields/olfati2006.md, "The compiled kernel"): constants derived from
# the parameters come packed (words 18.., :meth:`Olfati2006.pack`), one reciprocal replaces each
# group of divisions, and the bump's cosine and sine come from two short polynomials.

# fdlibm's __kernel_sin and __kernel_cos on [-pi/4, pi/4] (error < 1 ulp there)
S1, S2, S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
S4, S5, S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
C1, C2, C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
C4, C5, C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11
QUARTER_PI = 0.25 * math.pi


@jit
def _bump_tail(t):
    """``((1 + cos x) / 2, sin x)`` for ``x = 2 t + pi/2`` in [0, pi], ``t`` in [-pi/4, pi/4]:
    with ``s = sin t``, ``c = cos t``, ``(1 + cos x) / 2 = (c - s)^2 / 2`` and ``sin x = c^2 - s^2``
    (absolute error below 5e-16 over the whole range; tests/robot/test_olfati2006_kernel.py)."""
    z = t * t
    s = t + t * z * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))))
    c = 1.0 - 0.5 * z + z * z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))))
    m = c - s
    return 0.5 * m * m, m * (c + s)


@jit
def _bump_scalar(z, h):
    """``rho_h(z)`` and its slope (eq. 10), as :func:`bump` for one ``z``."""
    if z < 0.0 or z > 1.0:
        return 0.0, 0.0
    if z < h:
        return 1.0, 0.0
    scale = 0.5 * math.pi / (1.0 - h)
    rho, sine = _bump_tail((z - h) * scale - QUARTER_PI)
    return rho, -scale * sine


@jit
def _barrier_scalar(d, x0, k, p):
    """``(g, g')`` of the barrier at distance ``d`` [m] < its start ``d_c + x0``, ``k = c_bar /
    x0`` (module docstring: ``B = k (x0 - x)^2 / x``, ``B' = k (x - x0)(x + x0) / x^2``)."""
    x = d - p[D_CONTACT]
    floor = GAP_FLOOR * x0
    slope = 0.0
    if x > floor:
        inv_x = 1.0 / x
        slope = k * (x - x0) * (x + x0) * inv_x * inv_x
    else:
        x = floor
        inv_x = 1.0 / x
    big = k * (x0 - x) * (x0 - x) * inv_x
    inv_d = 1.0 / d
    g = big * inv_d
    return g, (slope - g) * inv_d


@jit
def target_gain(d, p):
    """``(g, dg)`` of the gamma term at distance ``d`` [m] > 0 from the target."""
    inv = 1.0 / math.sqrt(1.0 + d * d)
    g = -p[C_GAMMA] * inv
    return g, -g * d * inv * inv


@jit
def obstacle_gain(d, p):
    """``(g, dg, active)`` of the beta term for a sensed obstacle at distance ``d`` [m] > 0."""
    gb = dgb = 0.0
    if d < p[D_BAR_BETA] and p[C_BAR] > 0.0:
        gb, dgb = _barrier_scalar(d, p[X0_BETA], p[K_BETA], p)
    w = math.sqrt(1.0 + p[EPS] * d * d)
    z = (w - 1.0) * p[INV_EPS]
    if z >= p[D_BETA]:
        return gb, dgb, gb != 0.0
    rho, drho = 1.0, 0.0
    if z >= p[Z_PLATEAU_BETA]:
        rho, sine = _bump_tail((z - p[Z_PLATEAU_BETA]) * p[T_SCALE_BETA] - QUARTER_PI)
        drho = -p[T_SCALE_BETA] * sine
    y = z - p[D_BETA]
    inv_q = 1.0 / math.sqrt(1.0 + y * y)
    f = y * inv_q - 1.0
    df = drho * f + rho * inv_q * inv_q * inv_q
    g, dg = _sigma_radial(rho * f, df, p[C_BETA], d, 1.0 / w, p[EPS])
    return g + gb, dg + dgb, True


@jit
def _sigma_radial(f, df, gain, d, inv_w, eps):
    """``(g, g')`` of ``gain f(|.|_s) n`` at distance ``d`` from the action ``f`` and slope
    ``df`` at the sigma-distance of ``d``, ``inv_w = 1 / sqrt(1 + eps d^2)``."""
    g = -gain * f * inv_w
    return g, -(gain * df + g * eps) * d * inv_w * inv_w


@jit
def neighbour_gain(d, p):
    """``(g, dg)`` of the alpha term for a sensed neighbour at distance ``d`` [m] > 0."""
    w = math.sqrt(1.0 + p[EPS] * d * d)
    z = (w - 1.0) * p[INV_EPS]
    if z > p[R_ALPHA]:
        return 0.0, 0.0
    rho, drho = 1.0, 0.0
    if z >= p[Z_PLATEAU_ALPHA]:  # the lattice's neighbours (z / r_a >= h_a)
        rho, sine = _bump_tail((z - p[Z_PLATEAU_ALPHA]) * p[T_SCALE_ALPHA] - QUARTER_PI)
        drho = -p[T_SCALE_ALPHA] * sine
    y = z - p[Y_SHIFT]
    inv_q = 1.0 / math.sqrt(1.0 + y * y)
    f = p[HALF_SUM] * y * inv_q + p[HALF_DIFF]
    df = drho * f + rho * p[HALF_SUM] * inv_q * inv_q * inv_q
    g, dg = _sigma_radial(rho * f, df, p[C_ALPHA], d, 1.0 / w, p[EPS])
    if d < p[D_BAR_ALPHA] and p[C_BAR] > 0.0:
        gb, dgb = _barrier_scalar(d, p[X0_ALPHA], p[K_ALPHA], p)
        return g + gb, dg + dgb
    return g, dg


@dataclass(frozen=True)
class Olfati2006:
    """Parameters of the alpha-lattice (the scenario's ``[field]`` section).

    Attributes:
        a, b: the action function's gains, 0 < a <= b (eq. 15) [1]; ``b`` is the repulsion's
            plateau, ``a`` the attraction's.
        h_alpha, h_beta: the bump functions' plateaus, in [0, 1) (eqs. 10, 56).
        eps: the sigma-norm's parameter [1/m] (eq. 8), in :data:`EPS_RANGE`.
        kappa: interaction range / desired distance, ``r = kappa d`` (> 1).
        c_alpha: gain of the neighbour term [m/s per unit of phi].
        c_beta: gain of the obstacle term [m/s].
        c_gamma: gain of the target term [m/s] (its saturated speed: the cruise speed).
        d_lim_obstacle: the beta-agents' range ``d'`` [m]: obstacles repel within it only
            (also the repulsive region that the model, the geometry check and phases read).
        sensing_range: neighbours and obstacles farther than this are not sensed [m]; the
            default 6 m is ``r = kappa d`` for the default ``d = 5`` m (it must be >= r to see
            every alpha-neighbour, and >= d_lim_obstacle to feel every beta-agent).
        variant: ``"barrier"`` (default: the paper's terms plus the barrier) or
            ``"olfati2006"`` (the paper's terms alone; the barrier keys are then unused).
        c_barrier: the barrier's gain [m/s] (> 0).
        barrier_start: a neighbour's barrier acts below ``barrier_start * d``, in (0, 1); an
            obstacle's below ``d_lim_obstacle``.
        d_contact: the barrier's pole [m]: the centre distance at which it would be infinite,
            > 0 and below both starts (the scenario checks it is at least two robot radii).

    The desired distance ``d`` is the formation's (``formation.desired_distance``).
    """

    a: float = 5.0
    b: float = 50.0
    h_alpha: float = 0.2
    h_beta: float = 0.9
    eps: float = 0.1
    kappa: float = 1.2
    c_alpha: float = 2.0
    c_beta: float = 5.0
    c_gamma: float = 1.0
    d_lim_obstacle: float = 3.0
    sensing_range: float = 6.0
    variant: str = "barrier"
    c_barrier: float = 1.0
    barrier_start: float = 0.6
    d_contact: float = 0.5
    kind: str = dataclasses.field(default=NAME, kw_only=True)

    def __post_init__(self) -> None:
        check_kind("field", self.kind, NAME)
        for key, strict in (("a", True), ("b", True), ("c_alpha", False), ("c_beta", False),
                            ("c_gamma", False), ("d_lim_obstacle", True), ("c_barrier", True),
                            ("d_contact", True)):  # fmt: skip
            value = number(f"field.{key}", getattr(self, key), low=0.0, strict=strict)
            object.__setattr__(self, key, value)
        eps = number("field.eps", self.eps, low=0.0, strict=True)
        if not EPS_RANGE[0] <= eps <= EPS_RANGE[1]:
            raise ConfigError(
                f"field.eps must be in [{EPS_RANGE[0]:g}, {EPS_RANGE[1]:g}] 1/m, got {eps:g} (a "
                f"smaller eps loses the sigma-norm to rounding: sqrt(1 + eps z^2) - 1 cancels)"
            )
        object.__setattr__(self, "eps", eps)
        if self.a > self.b:
            raise ConfigError(
                f"field.a must be <= field.b (phi(0) = 0 needs 0 < a <= b), got a = {self.a:g} "
                f"and b = {self.b:g}"
            )
        for key in ("h_alpha", "h_beta", "barrier_start"):
            value = number(f"field.{key}", getattr(self, key), low=0.0, strict=False, high=1.0)
            if value >= 1.0 or (key == "barrier_start" and value <= 0.0):
                low = "(0" if key == "barrier_start" else "[0"
                raise ConfigError(f"field.{key} must be in {low}, 1), got {value:g}")
            object.__setattr__(self, key, value)
        kappa = number("field.kappa", self.kappa, low=1.0, strict=True)
        object.__setattr__(self, "kappa", kappa)
        sensing = number("field.sensing_range", self.sensing_range, low=0.0, allow_inf=True)
        object.__setattr__(self, "sensing_range", sensing)
        choice("field.variant", self.variant, VARIANTS)
        if self.variant == "barrier" and self.d_contact >= self.d_lim_obstacle:
            raise ConfigError(
                f"field.d_contact = {self.d_contact:g} m must be below field.d_lim_obstacle = "
                f"{self.d_lim_obstacle:g} m, where the obstacles' barrier starts"
            )

    def check_context(self, d_des: float, radius: float) -> None:
        """The barrier's pole must lie between the robots' bodies (``2 radius`` [m]) and where
        it starts (``barrier_start * d_des`` [m]); the scenario calls this (a ConfigError)."""
        if self.variant != "barrier":
            return
        start = self.barrier_start * d_des
        if self.d_contact >= start:
            raise ConfigError(
                f"field.d_contact = {self.d_contact:g} m must be below field.barrier_start * "
                f"formation.desired_distance = {start:g} m, where the robots' barrier starts"
            )
        if self.d_contact < 2 * radius:
            raise ConfigError(
                f"field.d_contact = {self.d_contact:g} m must be at least 2 * plant.radius = "
                f"{2 * radius:g} m: the barrier must stop two robots before they touch"
            )

    def reference(self, pos, vel, target, obstacles, *, d_des: float = 5.0, shapes=None):
        """(v_ref (N, 2) [m/s], dv_ref (N, 2) [m/s^2]) for pos, vel (N, 2), target (2,),
        obstacles (M, 2) and the desired distance ``d_des`` [m] (default 5 m), and the
        walls and boxes ``shapes`` (K, 6), sensed at their nearest points (docs/walls.md)."""
        pos, vel, target, obstacles = as_state(pos, vel, target, obstacles)
        d_des = number("formation.desired_distance", d_des, low=0.0, strict=True)
        return kernel(pos, vel, target, obstacles, self.pack(d_des), as_shapes(shapes))

    def pack(self, d_des: float) -> tuple[float, ...]:
        """``p`` indexed by the module's constants (``D_ALPHA``, ...): the
        sigma-norms ``d_a, r_a, d_b`` and ``c`` precomputed, the barrier's gain 0 for the
        paper's variant; words 18.. are derived ones that only the compiled kernels read
        (``INV_EPS``, ...).

        Raises:
            ConfigError: the barrier's pole ``d_contact`` is not below ``barrier_start * d``.
        """
        eps = self.eps

        def s(z):
            return (math.sqrt(1.0 + eps * z * z) - 1.0) / eps

        d = float(d_des)
        c = abs(self.a - self.b) / math.sqrt(4.0 * self.a * self.b)
        start = self.barrier_start * d
        barrier = self.variant == "barrier"
        if barrier and self.d_contact >= start:
            raise ConfigError(
                f"field.d_contact = {self.d_contact:g} m must be below field.barrier_start * "
                f"formation.desired_distance = {start:g} m, where the robots' barrier starts"
            )
        r_a, d_b = s(self.kappa * d), s(self.d_lim_obstacle)
        x0_a, x0_b = start - self.d_contact, self.d_lim_obstacle - self.d_contact
        c_bar = self.c_barrier if barrier else 0.0
        return (d, s(d), r_a, self.a, self.b, c, self.h_alpha, self.h_beta, eps, self.c_alpha,
                self.c_beta, self.c_gamma, d_b, self.sensing_range, c_bar, self.d_contact, start,
                self.d_lim_obstacle, 1.0 / eps, *_bump_words(self.h_alpha, r_a), s(d) - c,
                0.5 * (self.a + self.b), 0.5 * (self.a - self.b), *_bump_words(self.h_beta, d_b),
                x0_a, c_bar / x0_a if barrier else 0.0, x0_b,
                c_bar / x0_b if barrier else 0.0)  # fmt: skip


def _bump_words(h: float, r: float) -> tuple[float, float]:
    """``rho_h(z / r)``'s words for the compiled kernels: the plateau's end ``h r`` and the scale
    of the polynomial's argument ``t = (z - h r) T_SCALE - pi/4`` in [-pi/4, pi/4] (t is
    ``arg / 2 - pi/4`` of eq. 10's ``cos(arg)``)."""
    return h * r, 0.5 * math.pi / ((1.0 - h) * r) if r > 0.0 else math.inf  # r: 0 underflowed


KIND = register(
    Kind(
        family="field",
        name=NAME,
        params=Olfati2006,
        summary="alpha-lattice of Olfati-Saber 2006 (sigma-norm, bump, beta/gamma agents)",
        doc="docs/fields/olfati2006.md",
        pack=Olfati2006.pack,
        kernels={
            "target_gain": target_gain,
            "obstacle_gain": obstacle_gain,
            "neighbour_gain": neighbour_gain,
        },  # fmt: skip
    )
)
