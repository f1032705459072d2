"""The run figure of a swarm (``fig_run.png`` of ``run --out/--figures`` above
:data:`SWARM_MIN_ROBOTS` robots): what a legend of robots 1-10 cannot show.

* (a) the final formation: proximity edges (range ``kappa d``) coloured by their relative error
  ``(d_ij - d) / d``, the robots' starts faint, :data:`HIGHLIGHTED` paths drawn in full, the
  obstacles with their repulsive regions and the target;
* (b)-(e) against time, on the lattice report's samples: deviation energy / d² (Olfati-Saber
  2006, eq. 7), the fraction of edges within ±10 % of d, the components of the proximity graph
  and the smallest separation [m] (two robot radii, contact, dashed); the time to a
  quasi-lattice and the settling time marked.
"""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mjswarm import palette  # noqa: E402
from mjswarm.output import walls  # noqa: E402

SWARM_MIN_ROBOTS = 13  # from this many robots fig_run.png is this figure (12: Figs. 4/5)
HIGHLIGHTED = 5  # robots whose whole path is drawn
ERROR_LIMIT = 0.25  # colour range of the relative edge error: ±25 %


def highlighted(start: np.ndarray, k: int = HIGHLIGHTED) -> list[int]:
    """``k`` robots spread over the start (N, 2) [m]: the one nearest its centroid and the
    farthest robots in ``k - 1`` evenly spaced directions from it (distinct, sorted)."""
    centre = start.mean(axis=0)
    rel = start - centre
    chosen = [int(np.argmin(np.hypot(*rel.T)))]
    for a in np.linspace(0.0, 2 * np.pi, max(k - 1, 0), endpoint=False):
        reach = rel @ np.array([np.cos(a), np.sin(a)])
        for i in np.argsort(-reach):
            if int(i) not in chosen:
                chosen.append(int(i))
                break
    return sorted(chosen[:k])


def _formation(ax, fig, result) -> None:
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize

    from mjswarm.analysis import formation

    s, tr = result.scenario, result.trajectory
    report = result.lattice[0]
    d = report["desired_distance"]
    pos = tr.pos[-1]
    edges = formation.proximity_pairs(pos, report["kappa"] * d)
    dist = formation.pair_distances(pos, edges)
    for k, ob in enumerate(s.obstacles):
        region = plt.Circle(ob.position, s.field.d_lim_obstacle, lw=0, alpha=0.15,
                            color=palette.rgba(palette.OBSTACLE),
                            label="repulsive region" if k == 0 else None)  # fmt: skip
        ax.add_patch(region)
        ax.plot(*ob.position, "kx", ms=7, mew=2, label="obstacle" if k == 0 else None)
    walls.draw(ax, s)  # walls and boxes at their true size (h8-walls)
    ms = max(1.0, 5.0 - 1.2 * np.log10(len(pos)))
    ax.plot(tr.pos[0, :, 0], tr.pos[0, :, 1], ".", color="0.75", ms=ms, label="starts")
    lines = LineCollection(pos[edges], cmap="coolwarm", linewidths=1.2,
                           norm=Normalize(-ERROR_LIMIT, ERROR_LIMIT))  # fmt: skip
    lines.set_array((dist - d) / d)
    ax.add_collection(lines)
    bar = fig.colorbar(lines, ax=ax, shrink=0.7, extend="both", pad=0.01)
    bar.set_label("edge error (d_ij - d) / d")
    for k in (-report["tolerance"], report["tolerance"]):
        bar.ax.axhline(k, color="k", lw=0.8)
    ax.plot(pos[:, 0], pos[:, 1], "o", color="0.15", ms=ms, label=f"{len(pos)} robots")
    for n, i in enumerate(highlighted(tr.pos[0])):
        colour = palette.rgba(palette.robot_rgb(n))
        ax.plot(tr.pos[:, i, 0], tr.pos[:, i, 1], color=colour, lw=1.4,
                label="highlighted paths" if n == 0 else None)  # fmt: skip
        ax.plot(*tr.pos[0, i], "o", color=colour, ms=5)
        ax.plot(*tr.pos[-1, i], "s", color=colour, ms=5, mec="k", mew=0.6)
    ax.plot(*s.target.position, "*", color=palette.rgba(palette.TARGET), ms=16, mec="k",
            mew=0.6, label="target")  # fmt: skip
    ax.set(xlabel="x [m]", ylabel="y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.06), ncols=6)  # outside


def _series(axes, result) -> None:
    s = result.scenario
    report, series = result.lattice
    t = series["t"]
    energy = np.where(series["energy"] > 0, series["energy"], np.nan)
    ax = axes[0]
    if np.isfinite(energy).any():
        ax.semilogy(t, energy, color="C0")
    ax.axhline(report["energy_max"], color="k", ls="--", lw=1,
               label=f"quasi-lattice ≤ {report['energy_max']:g}")  # fmt: skip
    ax.set(ylabel="energy / d²", title="(b)-(e) the formation over time")
    axes[1].plot(t, series["within"], color="C2")
    axes[1].axhline(report["within_min"], color="k", ls="--", lw=1,
                    label=f"quasi-lattice ≥ {report['within_min']:.0%}")  # fmt: skip
    axes[1].set(ylabel=f"edges ±{report['tolerance']:.0%}", ylim=(-0.02, 1.02))
    axes[2].step(t, series["components"], where="post", color="C3", label="proximity graph")
    axes[2].set(ylabel="components")
    axes[2].set_ylim(bottom=0)
    sep = np.where(np.isfinite(series["min_separation"]), series["min_separation"], np.nan)
    axes[3].plot(t, sep, color="C4", label="smallest separation")
    contact = 2 * s.plant.radius
    axes[3].axhline(contact, color="C3", ls="--", lw=1, label=f"contact: 2 radii = {contact:g} m")
    axes[3].axhline(report["desired_distance"], color="k", ls=":", lw=1, label="d")
    axes[3].set(ylabel="separation [m]", xlabel="time [s]")
    axes[3].set_ylim(bottom=0)
    marks = (("time_to_quasi_lattice", "C1", "quasi-lattice from"), ("settled_at", "C5",
             "settled from"))  # fmt: skip
    for ax in axes:
        for key, colour, text in marks:
            if report.get(key) is not None:
                ax.axvline(report[key], color=colour, lw=1, label=f"{text} {report[key]:.1f} s")
        ax.set_xlim(t[0], t[-1])
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def plot_swarm_run(result, path: str | os.PathLike, *, title: str | None = None) -> str:
    """Write the swarm run figure (module docstring) of ``result`` (a
    :class:`~mjswarm.studies.run.RunResult`) to ``path``; returns the path."""
    from mjswarm.output.files import atomic_path

    s, tr = result.scenario, result.trajectory
    f = result.lattice[0]["final"]
    energy = "-" if f["energy"] is None else f"{f['energy']:.4f}"
    within = "-" if f["within"] is None else f"{100 * f['within']:.1f} %"
    fig = plt.figure(figsize=(15, 8.5), layout="constrained")
    grid = fig.add_gridspec(4, 2, width_ratios=(1.35, 1))
    ax = fig.add_subplot(grid[:, 0])
    _formation(ax, fig, result)
    ax.set_title(f"(a) {title or s.name}: {s.field.kind} + {s.controller.kind}, final formation "
                 f"at t = {tr.t[-1]:g} s\nenergy/d² {energy}, {within} of {f['edges']} edges "
                 f"within ±10 %, {f['components']} component(s)", fontsize=10)  # fmt: skip
    first = fig.add_subplot(grid[0, 1])
    axes = [first] + [fig.add_subplot(grid[k, 1], sharex=first) for k in (1, 2, 3)]
    _series(axes, result)
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=100)
    finally:
        plt.close(fig)
    return str(path)
