"""The alpha-lattice's compiled scalar kernels (``neighbour_gain``, ``obstacle_gain``,
``target_gain``: the fast forms of docs/fields/olfati2006.md, "The compiled kernel") against the
module's NumPy reference, over dense grids of distances and fuzzed parameters (hypothesis,
derandomised), with the branch edges (the bump's plateau end z = h r, its end z = r, the
barrier's start, its pole and floor); the bump's polynomial cosine and sine against long-double
values over the whole range; and the kernels compiled (numba) against the same Python."""

import importlib
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mjswarm.robot import fields
from mjswarm.robot.grid import D_MIN

olfati = importlib.import_module("mjswarm.robot.fields.olfati2006")
SETTINGS = settings(max_examples=300, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow])  # fmt: skip
# The kernels round z, the bump's argument and the sums differently from the reference: a few
# ulp of z (and of the bump's argument, z scaled), each the same as a relative change of d by
# far less than STRETCH (~450 ulp), and a few ulp of each term's own scale (RTOL): the gain times
# the action's bound, and for g' also times the bump's slope (the reference's sin(fl(pi)) =
# 1.2e-16 gives g' ~ 1e-13 where it should vanish, at z = d_b with eps = 1e-4)
STRETCH = 1e-13
RTOL = 1e-13


def sigma_inverse(z, eps):
    """The distance ``d`` [m] whose sigma-norm is ``z``."""
    return math.sqrt(((eps * z + 1.0) ** 2 - 1.0) / eps)


def reference(d, p, kind):
    """``(g, g')`` of the NumPy reference at the distances ``d`` (array): neighbour or obstacle."""
    if kind == "neighbour":
        radial = olfati._radial(olfati.phi_alpha, p[olfati.C_ALPHA], d, p)
        return np.add(radial, olfati.barrier(d, p[olfati.D_BAR_ALPHA], p)).T
    radial = olfati._radial(olfati.phi_beta, p[olfati.C_BETA], d, p)
    return np.add(radial, olfati.barrier(d, p[olfati.D_BAR_BETA], p)).T


def edges(p):
    """Distances [m] at and around every branch edge of the kernels, and below the pole."""
    eps = p[olfati.EPS]
    at = [sigma_inverse(p[olfati.H_ALPHA] * p[olfati.R_ALPHA], eps),  # z = h_a r_a
          sigma_inverse(p[olfati.R_ALPHA], eps),  # z = r_a (d = kappa d_des)
          sigma_inverse(p[olfati.H_BETA] * p[olfati.D_BETA], eps),  # z = h_b d_b
          p[olfati.D_BAR_BETA],  # d = d' (the beta term's end and its barrier's start)
          p[olfati.D_BAR_ALPHA],  # d = the neighbours' barrier start
          p[olfati.D_CONTACT],  # the pole, then the gap's floor
          p[olfati.D_CONTACT] + olfati.GAP_FLOOR * (p[olfati.D_BAR_ALPHA] - p[olfati.D_CONTACT]),
          p[olfati.D_CONTACT] + olfati.GAP_FLOOR * (p[olfati.D_BAR_BETA] - p[olfati.D_CONTACT]),
          0.3 * p[olfati.D_CONTACT]]  # fmt: skip
    near = [x * (1.0 + k * 1e-15) for x in at for k in (-4, -1, 0, 1, 4)]
    near += [*np.nextafter(at, 0), *np.nextafter(at, 9e9)]
    return np.array([x for x in near if x > D_MIN])  # the loop skips coincident robots


def scales(d, p, kind):
    """The terms' scales at ``d`` [m]: (gain * |action| bound, that * (bump slope + eps) * d +
    gain * action slope * d) for ``g`` [1/s] and ``g'`` [1/(m s)] (barrier excluded)."""
    o = olfati
    if kind == "neighbour":
        gain, bound, slope, t = p[o.C_ALPHA], p[o.B], p[o.HALF_SUM], p[o.T_SCALE_ALPHA]
    else:
        gain, bound, slope, t = p[o.C_BETA], 2.0, 1.0, p[o.T_SCALE_BETA]
    g = gain * bound * np.ones_like(d)
    return np.c_[g, (g * (t + p[o.EPS]) + gain * slope) * d]


def check_kernels(p, d):
    """Each kernel within the reference's own conditioning (STRETCH, RTOL) at every ``d``."""
    for kind, kernel in (("neighbour", olfati.neighbour_gain), ("obstacle", olfati.obstacle_gain)):
        want = reference(d, p, kind)
        spread = np.maximum(abs(reference(d * (1 + STRETCH), p, kind) - want),
                            abs(reference(d * (1 - STRETCH), p, kind) - want))  # fmt: skip
        got = np.array([kernel(x, p)[:2] for x in d])
        tol = spread + RTOL * (1e-300 + abs(want) + scales(d, p, kind))
        bad = np.argwhere(abs(got - want) > tol)
        assert bad.size == 0, (kind, d[bad[0][0]], got[bad[0][0]], want[bad[0][0]])
    active = np.array([olfati.obstacle_gain(x, p)[2] for x in d])
    # every obstacle within d' (where the term vanishes), but for those within the kernels'
    # own rounding of z (STRETCH) of it: 1 ulp below d' the kernel may round z up to d'
    inside = olfati.sigma_norm(d * (1 + STRETCH), p[olfati.EPS]) < p[olfati.D_BETA]
    assert active[inside].all()
    g = np.array([olfati.target_gain(x, p) for x in d])
    c = p[olfati.C_GAMMA]
    want = np.c_[-c / np.sqrt(1 + d * d), c * d / (1 + d * d) ** 1.5]
    np.testing.assert_allclose(g, want, rtol=1e-15, atol=1e-300)


@pytest.mark.parametrize("variant", olfati.VARIANTS)
@pytest.mark.parametrize("ab", [(5.0, 50.0), (2.0, 4.0), (5.0, 5.0)])
def test_kernels_equal_the_reference_on_a_dense_grid(variant, ab):
    p = np.array(fields.Olfati2006(a=ab[0], b=ab[1], variant=variant).pack(5.0))
    check_kernels(p, np.r_[np.linspace(0.01, 8.0, 8000), edges(p)])


@SETTINGS
@given(a=st.floats(0.1, 50.0), b_over_a=st.floats(1.0, 30.0), h_alpha=st.floats(0.0, 0.95),
       h_beta=st.floats(0.0, 0.95), log_eps=st.floats(-6.0, 3.0), kappa=st.floats(1.01, 3.0),
       gains=st.tuples(*[st.floats(0.0, 10.0)] * 4), d_des=st.floats(0.5, 20.0),
       d_lim=st.floats(0.3, 10.0), start=st.floats(0.1, 0.95), pole=st.floats(0.05, 0.99),
       variant=st.sampled_from(olfati.VARIANTS), seed=st.integers(0, 2**32 - 1))  # fmt: skip
def test_kernels_equal_the_reference_for_fuzzed_parameters(a, b_over_a, h_alpha, h_beta, log_eps,
                                                           kappa, gains, d_des, d_lim, start,
                                                           pole, variant, seed):  # fmt: skip
    c_alpha, c_beta, c_gamma, c_bar = gains
    params = fields.Olfati2006(
        a=a, b=a * b_over_a, h_alpha=h_alpha, h_beta=h_beta, eps=10.0**log_eps, kappa=kappa,
        c_alpha=c_alpha, c_beta=c_beta, c_gamma=c_gamma, d_lim_obstacle=d_lim,
        variant=variant, c_barrier=max(c_bar, 1e-3), barrier_start=start,
        d_contact=pole * min(start * d_des, d_lim),
    )  # fmt: skip
    p = np.array(params.pack(d_des))
    d = np.random.default_rng(seed).uniform(0.0, 1.5 * kappa * d_des, 200)
    check_kernels(p, np.r_[d[d > D_MIN], edges(p)])


def test_the_bump_polynomial_matches_cos_and_sin_over_its_range():
    x = np.r_[np.linspace(0.0, math.pi, 200001), np.nextafter(math.pi, 0), 1e-300]
    t = np.array([0.5 * v - olfati.QUARTER_PI for v in x])
    got = np.array([olfati._bump_tail(v) for v in t])
    exact = np.longdouble(x)  # 64-bit mantissa: within 1e-19 of cos and sin
    want = np.c_[(1 + np.cos(exact)) / 2, np.sin(exact)].astype(float)
    # absolute: fdlibm's kernels (< 1 ulp of 0.7) and (c - s)^2 / 2, (c + s)(c - s): 5e-16 worst
    np.testing.assert_allclose(got, want, rtol=0, atol=6e-16)
    assert olfati._bump_tail(-olfati.QUARTER_PI) == pytest.approx((1.0, 0.0), abs=3e-16)
    assert olfati._bump_tail(olfati.QUARTER_PI) == pytest.approx((0.0, 0.0), abs=3e-16)


def test_compiled_kernels_equal_their_python():
    numba = pytest.importorskip("numba")
    kernel = olfati.neighbour_gain

    @numba.njit(error_model="numpy")
    def evaluate(d, p, out):
        for k in range(d.size):
            out[k, 0], out[k, 1] = kernel(d[k], p)
            g, dg, _ = olfati.obstacle_gain(d[k], p)
            out[k, 2], out[k, 3] = g, dg
            out[k, 4], out[k, 5] = olfati.target_gain(d[k], p)

    p = np.array(fields.Olfati2006().pack(5.0))
    d = np.r_[np.linspace(0.05, 8.0, 2000), edges(p)]
    out = np.empty((d.size, 6))
    evaluate(d, p, out)
    python = np.array([[*olfati.neighbour_gain(x, p), *olfati.obstacle_gain(x, p)[:2],
                        *olfati.target_gain(x, p)] for x in d])  # fmt: skip
    np.testing.assert_allclose(out, python, rtol=1e-15, atol=0)  # the same IEEE operations
