"""The chunk rows' divergence check (:func:`mjswarm.sim.samples.first_diverged`) against a
per-row reference written out here."""

import numpy as np
import pytest

from mjswarm.sim import samples


def rows_of(count, n, rng):
    buf = np.zeros(1 + count * samples.row_width(n))
    buf[0] = count
    buf[1:] = rng.normal(size=buf.size - 1)
    return buf, samples.read_rows(buf, n)


def reference(rows):
    for k in range(len(rows["t"])):
        size = np.maximum(np.abs(rows["pos"][k]).max(), np.abs(rows["vel"][k]).max())  # NaN stays
        finite = np.isfinite(rows["u"][k]).all() and np.isfinite(rows["v_ref"][k]).all()
        if not (size <= samples.DIVERGENCE_LIMIT and finite):
            return k
    return None


@pytest.mark.parametrize("name", ["pos", "vel", "v_ref", "u"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 2.0 * samples.DIVERGENCE_LIMIT])
def test_first_diverged_finds_the_first_bad_row(name, bad):
    rng = np.random.default_rng(3)
    for count, n in ((1, 1), (40, 3), (500, 7)):
        buf, rows = rows_of(count, n, rng)
        assert samples.first_diverged(rows) is None
        at = sorted(rng.choice(count, size=min(2, count), replace=False))
        for k in at:
            rows[name][k, rng.integers(n), rng.integers(2)] = bad
        expected = reference(rows)
        if name in ("v_ref", "u") and np.isfinite(bad):
            assert expected is None  # a large force or reference is not a divergence
        else:
            assert expected == at[0]
        assert samples.first_diverged(rows) == expected


def test_first_diverged_of_no_rows():
    buf, rows = rows_of(0, 3, np.random.default_rng(0))
    assert samples.first_diverged(rows) is None
