"""The figures of a study's report (:mod:`mjswarm.sweep.study_report`), Agg PNGs:

- ``heatmap_BASE.png``: one row per field and controller, one column per noise cell (the
  noise-free point, then each factor's levels); top, the share of seeds whose final formation
  was achieved [%]; bottom, the final error (the base's first distance metric) relative to the
  noise-free cell of the same row (log colour scale);
- ``tolerance_BASE.png``: one panel per field and controller, the share of intact runs [%]
  against the failed fraction of the robots [%], one line per failure mode (dodged sideways by
  ``DODGE`` of the x range so that equal curves stay visible), and the tolerance threshold.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from mjswarm.sweep.names import info
from mjswarm.sweep.plots import figure, save

MODE_STYLE = {"stop": ("o", "-"), "vanish": ("s", "--"), "stuck_sensor": ("^", "-."),
              "wander": ("D", ":")}  # fmt: skip
DODGE = 0.012  # of the x range: the modes' markers side by side, so equal curves stay visible


def _rows(s: dict[str, Any]) -> list[tuple[str, str]]:
    fields = sorted({c["field"] for c in s["cells"]})
    return [(f, c) for f in fields for c in ("pid", "smc")]


def heatmap(s: dict[str, Any], base: str, path: Path) -> Path:
    """The degradation heatmaps of one base scenario's noise cells."""
    from matplotlib.colors import LogNorm

    noise = [c for c in s["cells"] if c["kind"] == "noise"]
    labels = list(dict.fromkeys(c["label"] for c in noise))
    rows = _rows(s)
    error = s["metrics"][1]
    achieved = np.full((len(rows), len(labels)), np.nan)
    ratio = np.full((len(rows), len(labels)), np.nan)
    for i, (field, ctrl) in enumerate(rows):
        mine = {c["label"]: c for c in noise if c["field"] == field}
        ref = mine.get("noise-free", {}).get(ctrl, {}).get(error)
        for j, label in enumerate(labels):
            c = mine.get(label)
            if c is None:
                continue
            if c[ctrl]["success"] is not None:
                achieved[i, j] = 100 * c[ctrl]["success"]
            v = c[ctrl][error]
            if v is not None and ref:
                ratio[i, j] = max(v / ref, 1e-3)
    fig = figure((max(7.0, 0.75 * len(labels) + 3.0), 1.1 + 1.2 * len(rows)))
    axes = fig.subplots(2, 1)
    names = [f"{f}\n{c.upper()}" for f, c in rows]
    finite = ratio[np.isfinite(ratio)]
    span = max(10.0, float(np.max(finite)) if finite.size else 10.0)
    panels = (
        (achieved, "final formation achieved [% of seeds]", "RdYlGn", None, "{:.0f}"),
        (ratio, f"{info(error).label}\nrelative to the noise-free cell (colour: at least 1)",
         "magma_r", LogNorm(vmin=1.0, vmax=span), "{:.2g}"),
    )  # fmt: skip
    for ax, (data, title, cmap, norm, fmt) in zip(axes, panels, strict=True):
        kw = {"norm": norm} if norm else {"vmin": 0, "vmax": 100}
        shown = np.maximum(data, 1.0) if norm else data  # an improvement is coloured as 1
        im = ax.imshow(np.ma.masked_invalid(shown), cmap=cmap, aspect="auto", **kw)
        for i in range(data.shape[0]):
            for j in range(data.shape[1]):
                if np.isfinite(data[i, j]):
                    light = _is_dark(im, shown[i, j])
                    ax.text(j, i, fmt.format(data[i, j]), ha="center", va="center", fontsize=8,
                            color="white" if light else "black")  # fmt: skip
        ax.set_yticks(range(len(rows)), names, fontsize=8)
        ax.set_xticks(range(len(labels)), labels, rotation=35, ha="right", fontsize=8)
        fig.colorbar(im, ax=ax, shrink=0.9).ax.tick_params(labelsize=8)
        ax.set_title(title, fontsize=9)
    seeds = max(c["paired"]["seeds"] for c in noise)
    fig.suptitle(f"{base}: degradation under sensing noise, latency and link dropout "
                 f"({seeds} seeds a cell)", fontsize=10)  # fmt: skip
    return save(fig, path)


def _is_dark(im, value: float) -> bool:
    r, g, b, _ = im.cmap(im.norm(value))
    return 0.299 * r + 0.587 * g + 0.114 * b < 0.5


def tolerance_plot(s: dict[str, Any], base: str, path: Path) -> Path:
    """The failure-tolerance curves of one base scenario."""
    panels = list(dict.fromkeys((t["field"], t["controller"]) for t in s["tolerance"]))
    cols = min(len(panels), 2)
    nrows = math.ceil(len(panels) / cols)
    fig = figure((4.2 * cols + 1.6, 3.0 * nrows + 0.6))
    axes = np.atleast_1d(fig.subplots(nrows, cols, squeeze=False)).ravel()
    for ax, (field, ctrl) in zip(axes, panels, strict=False):
        mine = [t for t in s["tolerance"] if (t["field"], t["controller"]) == (field, ctrl)]
        span = 100 * max(f for t in mine for f, _ in t["points"]) or 1.0
        for k, t in enumerate(mine):
            marker, style = MODE_STYLE.get(t["mode"], ("o", "-"))
            f, v = zip(*t["points"], strict=True)
            dodge = DODGE * span * (k - (len(mine) - 1) / 2)  # equal curves stay visible
            ax.plot([100 * x + dodge for x in f], [100 * y for y in v], marker=marker,
                    linestyle=style, label=t["mode"])  # fmt: skip
        ax.axhline(50, color="0.6", linewidth=0.8, linestyle="--")
        ax.set_ylim(-5, 105)
        ax.set_xlabel("robots failed [%]", fontsize=9)
        ax.set_ylabel("intact runs [%]", fontsize=9)
        ax.set_title(f"{field}, {ctrl.upper()}", fontsize=9)
        ax.tick_params(labelsize=8)
        ax.grid(alpha=0.3)
    for ax in axes[len(panels) :]:
        ax.set_visible(False)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside right center", fontsize=8, title="failure mode",
               title_fontsize=8)  # fmt: skip
    title = (f"{base}: failure tolerance\n(intact: the working robots connected and at the "
             "target;\ndashed: the 50 % threshold; modes dodged sideways)")  # fmt: skip
    fig.suptitle(title, fontsize=9)
    return save(fig, path)
