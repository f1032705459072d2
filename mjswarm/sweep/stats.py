"""Statistics of a sweep's report: confidence intervals where n allows, and paired comparisons.

Runs *share a draw* when they have the same ``draw``, ``repeat`` and values of every swept key
that is not a ``--by`` key (PID and SMC from the same random start). For two groups with shared
draws :func:`paired` gives the per-draw differences ``A - B``, the share of draws where A is
better (the metric's direction, :mod:`mjswarm.sweep.names`), and the two-sided Wilcoxon
signed-rank p-value (``scipy.stats.wilcoxon``, ties dropped). Differences within
:data:`TIE_RTOL` of the values plus :data:`TIE_ATOL` (in the shown unit) count as ties: the
1e-11..1e-7 m rounding noise of runs that end in the same equilibrium is no difference. The 95 %
confidence interval of a mean is Student's t for ``n >= CI_MIN_N`` non-constant values.
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mjswarm.sweep.names import info
from mjswarm.sweep.spec import canon
from mjswarm.sweep.values import is_number

CI_MIN_N = 3  # values a confidence interval of the mean needs
TIE_RTOL = 1e-9  # |a - b| <= TIE_RTOL * max(|a|, |b|) + TIE_ATOL is a tie
TIE_ATOL = 1e-6  # [shown units: µm, µs, µN...] below any difference a run at dt >= 1e-4 s makes
MAX_PAIRS = 6  # group pairs compared; beyond, every group against the first


def sort_key(v: Any) -> tuple:
    """Numbers first, in order, then everything else by its text."""
    return (0, v, "") if is_number(v) else (1, 0, str(v))


def is_constant(values: Sequence[float]) -> bool:
    """All values equal within :data:`TIE_RTOL` and :data:`TIE_ATOL` (one value is constant)."""
    a = np.asarray(values, float)
    return a.size > 0 and bool(np.ptp(a) <= TIE_RTOL * np.abs(a).max() + TIE_ATOL)


def mean_ci(values: Sequence[float]) -> tuple[float, float] | None:
    """The 95 % t confidence interval of the mean, or ``None`` (fewer than :data:`CI_MIN_N`
    values, or constant ones)."""
    a = np.asarray(values, float)
    if a.size < CI_MIN_N or is_constant(a):
        return None
    from scipy import stats

    half = stats.t.ppf(0.975, a.size - 1) * a.std(ddof=1) / math.sqrt(a.size)
    return float(a.mean() - half), float(a.mean() + half)


@dataclass(frozen=True)
class Paired:
    """One metric of group ``a`` against group ``b`` over their shared draws (stored units)."""

    metric: str
    a: str
    b: str
    diffs: tuple[float, ...]  # a - b per shared draw with both values
    ties: int  # draws where a and b are equal (within TIE_RTOL)
    a_better: float | None  # share of the draws where a is better; None without a direction
    p: float | None  # Wilcoxon signed-rank, two-sided; None where there is no test
    note: str  # why there is no p-value, or what limits it

    @property
    def n(self) -> int:
        return len(self.diffs)


def label_of(row: dict[str, Any], by: Sequence[str]) -> str:
    """A row's group label, ``key=value, ...`` (``all runs`` without keys)."""
    return ", ".join(f"{k}={row.get(k)}" for k in by) or "all runs"


def pair_key(row: dict[str, Any], keys: Sequence[str]) -> tuple:
    """What runs of different groups share: draw, repeat and the other swept values."""
    return (row.get("draw"), row.get("repeat"), *(canon(row.get(k)) for k in keys))


def paired(
    rows: Iterable[dict[str, Any]],
    by: Sequence[str],
    swept: Sequence[str],
    metrics: Sequence[str],
) -> list[Paired]:
    """Paired comparisons of every two groups (at most :data:`MAX_PAIRS`) that share draws."""
    others = [k for k in swept if k not in by]
    groups: dict[str, dict[tuple, dict[str, Any]]] = {}
    for row in rows:
        if row["status"] == "ok":
            groups.setdefault(label_of(row, by), {})[pair_key(row, others)] = row
    labels = list(groups)
    combos = list(itertools.combinations(labels, 2))
    if len(combos) > MAX_PAIRS:
        combos = [(labels[0], b) for b in labels[1:]][:MAX_PAIRS]
    out = []
    for a, b in combos:
        shared = [k for k in groups[a] if k in groups[b]]
        if not shared:
            continue
        for m in metrics:
            both = [
                (groups[a][k][m], groups[b][k][m])
                for k in shared
                if groups[a][k].get(m) is not None and groups[b][k].get(m) is not None
            ]
            out.append(_compare(m, a, b, both))
    return out


def _compare(metric: str, a: str, b: str, both: list[tuple[float, float]]) -> Paired:
    x = np.array([p[0] for p in both], float).reshape(-1)
    y = np.array([p[1] for p in both], float).reshape(-1)
    d = x - y
    atol = TIE_ATOL / info(metric).scale  # the stored unit's
    tie = np.abs(d) <= TIE_RTOL * np.maximum(np.abs(x), np.abs(y)) + atol
    better = info(metric).better
    share = None
    if better is not None and d.size:
        wins = (d < 0) if better == "lower" else (d > 0)
        share = float(np.count_nonzero(wins & ~tie) / d.size)
    p, note = None, ""
    live = d[~tie]
    if d.size == 0:
        note = "no shared draw has both values"
    elif live.size == 0:
        note = f"identical in all {d.size} draws: no test"
    else:
        from scipy import stats

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            p = float(stats.wilcoxon(live).pvalue)
        if live.size < 6:
            note = f"only {live.size} non-tied draws: p cannot fall below {2 / 2**live.size:.3g}"
    return Paired(metric, a, b, tuple(float(v) for v in d), int(tie.sum()), share, p, note)


def compare(metric: str, a: str, b: str, both: list[tuple[float, float]]) -> Paired:
    """``metric`` of ``a`` against ``b`` over paired values ``[(a_k, b_k), ...]``: differences,
    ties, the share where ``a`` is better and the Wilcoxon p (as :func:`paired`)."""
    return _compare(metric, a, b, both)
