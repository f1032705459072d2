"""Figures of the paper, regenerated as PNG with matplotlib (Agg, no display needed).

* :func:`write_step_figures`: step responses of Table I and II rows, Fig. 2 (sliding-surface
  phase portraits with sign switching, both surfaces) and Fig. 3 (switching functions).
* :func:`plot_run`: Figs. 4 and 5 — (a) paths, (b) robot-target, (c) robot-obstacle (nearest)
  and (d) robot-robot distances against time, desired distances dashed, phases shaded; a swarm
  of more than 12 robots gets :func:`mjswarm.output.swarm_figure.plot_swarm_run` instead.
* :func:`plot_paths`: paths of several runs side by side (Fig. 6).

Every function writes its file and returns the path.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mjswarm import palette  # noqa: E402
from mjswarm.output import walls  # noqa: E402
from mjswarm.output.files import atomic_path  # noqa: E402
from mjswarm.robot.controllers import SlidingMode, switching_value  # noqa: E402
from mjswarm.robot.fields.common import shape_offsets  # noqa: E402

PHASE_SHADES = {  # (start key, end key, colour, label)
    "gathering": (None, "gathering_end", "#9ecae1", "gathering"),
    "obstacle": ("obstacle_start", "obstacle_end", "#fdae6b", "obstacle avoidance"),
    "deployment": ("deployment_start", "deployment_end", "#a1d99b", "deployment"),
}


def _save(fig, path: str | os.PathLike) -> str:
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110, bbox_inches="tight")
    finally:
        plt.close(fig)
    return str(path)


# --- step responses, Figs. 2 and 3 -----------------------------------------------------------


def _row_label(row) -> str:
    from mjswarm.studies.steps import _label

    return _label(row)


def plot_step_responses(rows, path, *, title: str) -> str:
    """Speed against time for each row (rows hold ``"trajectory"``), step at t = 0."""
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for row in rows:
        tr = row["trajectory"]
        ax.plot(tr.t, tr.vel[:, 0, 0], label=_row_label(row), lw=1.4)
    ax.axhline(1.0, color="k", ls="--", lw=0.8, label="reference 1 m/s")
    ax.axhspan(0.98, 1.02, color="0.85", zorder=0, label="±2 % band")
    ax.set(xlabel="time [s]", ylabel="speed [m/s]", title=title)
    ax.set_xlim(0, min(float(rows[0]["trajectory"].t[-1]), 12.0))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    return _save(fig, path)


def plot_phase_portraits(path, *, duration: float = 3.0, timestep: float = 0.001) -> str:
    """Fig. 2: S against dS/dt for sign switching on (a) S1 and (b) S2 (chattering visible)."""
    from mjswarm.studies.steps import step_response

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    for ax, surface in zip(axes, (1, 2), strict=True):
        ctrl = SlidingMode(surface=surface, switching="sign")
        tr = step_response(ctrl, duration=duration, timestep=timestep)
        e = tr.vel[:, 0, 0] - 1.0  # e_s = v - v_ref
        s = e if surface == 1 else e + ctrl.gamma * np.cumsum(e) * timestep
        ds = np.gradient(s, tr.t)
        ax.plot(s, ds, lw=0.8, color="C0")
        ax.plot(s[0], ds[0], "o", color="C3", label="start")
        ax.axhline(0, color="k", lw=0.5)
        ax.axvline(0, color="k", lw=0.5)
        ax.set(
            xlabel=f"S{surface} [m/s]",
            ylabel=f"dS{surface}/dt [m/s²]",
            title=f"({'ab'[surface - 1]}) surface S{surface}, sign switching",
        )
        inset = ax.inset_axes([0.55, 0.12, 0.4, 0.35])
        late = tr.t > duration - 0.02
        inset.plot(tr.t[late], s[late], lw=0.8)
        inset.set_title("chattering on S = 0", fontsize=7)
        inset.tick_params(labelsize=6)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper left")
    return _save(fig, path)


def plot_switching_functions(path, *, k_sw: float = 2.0, omegas=(0.5, 2.0, 5.0)) -> str:
    """Fig. 3: the switching functions against S (sign, tanh, S/(|S| + Omega))."""
    s = np.linspace(-10, 10, 2001)
    fig, ax = plt.subplots(figsize=(7, 4.2))
    ax.plot(s, switching_value(s, "sign", k_sw), label="sign (eq. 18)", lw=1.5)
    ax.plot(s, switching_value(s, "tanh", k_sw), label="tanh (eq. 19)", lw=1.5)
    for om in omegas:
        ax.plot(s, switching_value(s, "fraction", k_sw, om), label=f"S/(|S|+Ω), Ω={om:g}")
    ax.set(xlabel="S", ylabel="switching force [N]", title=f"Switching functions, k_sw = {k_sw:g}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def write_step_figures(rows, out_dir, *, progress=None) -> list[str]:
    """All step-study figures into ``out_dir``; ``rows`` from ``steps.study(keep=True)``;
    ``progress(fraction, note)`` hears each figure written."""
    out = Path(out_dir)
    jobs = []  # (file name, function of its path)
    for friction in sorted({r["friction"] for r in rows if r["table"] == "I"}):
        sel = [r for r in rows if r["table"] == "I" and r["friction"] == friction]
        title = f"Table I: PID step responses, friction c = {friction:g}"
        jobs.append((f"table1_pid_steps_c{friction:g}.png", functools.partial(
            plot_step_responses, sel, title=title)))  # fmt: skip
    sel = [r for r in rows if r["table"] == "II"]
    if sel:
        jobs.append(("table2_smc_steps.png", functools.partial(
            plot_step_responses, sel, title="Table II: SMC step responses")))  # fmt: skip
    jobs.append(("fig2_phase_portraits.png", plot_phase_portraits))
    jobs.append(("fig3_switching_functions.png", plot_switching_functions))
    return run_jobs(jobs, out, progress)


def run_jobs(jobs, out: Path, progress=None) -> list[str]:
    """Write each ``(file name, function of the path)`` of ``jobs`` into ``out``, telling
    ``progress(fraction, note)`` before each and when all are done; returns the paths."""
    paths = []
    for k, (name, write) in enumerate(jobs):
        if progress is not None:
            progress(k / len(jobs), name)
        paths.append(write(out / name))
    if progress is not None:
        progress(1.0, f"{len(jobs)} figures")
    return paths


# --- swarm runs, Figs. 4-6 -------------------------------------------------------------------


def _shade_phases(ax, phases: dict, t_end: float) -> None:
    for start_key, end_key, colour, label in PHASE_SHADES.values():
        start = 0.0 if start_key is None else phases.get(start_key)
        end = phases.get(end_key)
        if start is None or (start_key is None and end is None):
            continue  # a phase that never began, or a gathering that never completed
        ax.axvspan(start, t_end if end is None else end, color=colour, alpha=0.35, lw=0,
                   label=label)  # fmt: skip


NAMED_ROBOTS = 3  # above: the distance panels show a min/median/max band, the paths one entry
OUTSIDE = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "borderaxespad": 0.0}  # legends
PLOT_ROBOTS_MAX = 20  # robots drawn in the distance panels of plot_run (the first ones)
PLOT_PAIRS_MAX_ROBOTS = 10  # above: panel (d) shows the smallest separation, not every pair


def distance_series(result) -> dict[str, np.ndarray]:
    """Robot-target (T, N), nearest robot-obstacle (T, N) and robot-robot (T, P) distances,
    for the first :data:`PLOT_ROBOTS_MAX` robots; above :data:`PLOT_PAIRS_MAX_ROBOTS` robots
    ``robot_robot`` is the smallest separation (T', 1) on the lattice report's samples
    ``t_rr`` (T',) instead of every pair."""
    tr, s = result.trajectory, result.scenario
    pos = tr.pos[:, :PLOT_ROBOTS_MAX]
    target = np.asarray(s.target.position)
    d_rt = np.linalg.norm(pos - target, axis=-1)
    obstacles = np.asarray([o.position for o in s.obstacles], float).reshape(-1, 2)
    if len(obstacles):
        d_ro = np.linalg.norm(pos[:, :, None, :] - obstacles[None, None], axis=-1).min(axis=-1)
    else:
        d_ro = np.full(d_rt.shape, np.inf)
    if len(s.shapes()):  # walls and boxes: the distance to the nearest point, as sensed
        flat = pos.reshape(-1, 2)
        r, _ = shape_offsets(flat, np.zeros_like(flat), s.shapes())
        d_ws = np.hypot(r[..., 0], r[..., 1]).min(axis=1).reshape(d_rt.shape)
        d_ro = np.minimum(d_ro, d_ws)
    if s.n_robots > PLOT_PAIRS_MAX_ROBOTS:
        series = result.lattice[1]
        d_rr = series["min_separation"][:, None]
        return {"robot_target": d_rt, "robot_obstacle": d_ro, "robot_robot": d_rr, "pairs": None,
                "t_rr": series["t"]}  # fmt: skip
    i, j = np.triu_indices(s.n_robots, 1)
    d_rr = np.linalg.norm(pos[:, i] - pos[:, j], axis=-1)
    return {"robot_target": d_rt, "robot_obstacle": d_ro, "robot_robot": d_rr, "pairs": (i, j),
            "t_rr": tr.t}  # fmt: skip


def _draw_paths(ax, result, *, title: str) -> None:
    s, tr = result.scenario, result.trajectory
    n = s.n_robots
    for k, ob in enumerate(s.obstacles):
        ax.add_patch(
            plt.Circle(
                ob.position,
                s.field.d_lim_obstacle,
                color=palette.rgba(palette.OBSTACLE),
                alpha=0.12,
                lw=0,
                label="repulsive region" if k == 0 else None,
            )  # fmt: skip
        )
        ax.plot(*ob.position, "kx", ms=8, mew=2, label="obstacle" if k == 0 else None)
    walls.draw(ax, s)  # walls and boxes at their true size (h8-walls)
    for i in range(n):
        colour = palette.rgba(palette.robot_rgb(i))
        label = f"robot {i + 1}" if n <= NAMED_ROBOTS else "paths" if i == 0 else None
        ax.plot(tr.pos[:, i, 0], tr.pos[:, i, 1], color=colour, lw=1.3, label=label)
        ax.plot(*tr.pos[0, i], "o", color=colour, ms=5)
        ax.plot(*tr.pos[-1, i], "s", color=colour, ms=5)
    ax.plot(*s.target.position, "*", color=palette.rgba(palette.TARGET), ms=14, label="target")
    d = s.target.deploy_distance
    label = f"deploy distance {d:g} m"
    target = palette.rgba(palette.TARGET)
    circle = plt.Circle(s.target.position, d, fill=False, ls="--", color=target, label=label)
    ax.add_patch(circle)
    ax.set(xlabel="x [m]", ylabel="y [m]", title=title)
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)


def plot_run(result, path, *, title: str | None = None) -> str:
    """Figs. 4/5: (a) paths, (b) robot-target, (c) robot-obstacle, (d) robot-robot distances;
    from :data:`~mjswarm.output.swarm_figure.SWARM_MIN_ROBOTS` robots on, the swarm's figure
    (:func:`~mjswarm.output.swarm_figure.plot_swarm_run`: the formation and its metrics)."""
    from mjswarm.output.swarm_figure import SWARM_MIN_ROBOTS, plot_swarm_run

    s, tr = result.scenario, result.trajectory
    if s.n_robots >= SWARM_MIN_ROBOTS:
        return plot_swarm_run(result, path, title=title)
    phases = result.summary()["phases"]
    dist = distance_series(result)
    fig, axes = plt.subplots(2, 2, figsize=(14, 9), layout="constrained")
    title = title or f"{s.name}: {s.field.kind} + {s.controller.kind}"
    _draw_paths(axes[0, 0], result, title=f"(a) swarm motion — {title}")
    axes[0, 0].legend(fontsize=7, **OUTSIDE)
    t_end = float(tr.t[-1])
    panels = [
        (axes[0, 1], dist["robot_target"], "(b) robot–target distance",
         [(s.target.deploy_distance, "deploy distance")]),
        (axes[1, 0], dist["robot_obstacle"], "(c) robot–obstacle distance (nearest)",
         [(s.field.d_lim_obstacle, "repulsive region d_lim_o")]),
        (axes[1, 1], dist["robot_robot"], "(d) robot–robot distance",
         [(s.formation.desired_distance, "desired d_des")]),
    ]  # fmt: skip
    i_idx, j_idx = dist["pairs"] if dist["pairs"] is not None else (None, None)
    for ax, series, name, refs in panels:
        _shade_phases(ax, phases, t_end)
        t_axis = dist["t_rr"] if name.startswith("(d)") else tr.t
        if series.shape[1] > NAMED_ROBOTS and np.isfinite(series).any():  # a band, not 28 lines
            what = "pairs" if name.startswith("(d)") and i_idx is not None else "robots"
            with np.errstate(invalid="ignore"):
                lo, mid, hi = (np.nanmin(series, 1), np.nanmedian(series, 1),
                               np.nanmax(series, 1))  # fmt: skip
            ax.fill_between(t_axis, lo, hi, color="C0", alpha=0.25, lw=0,
                            label=f"min–max of {series.shape[1]} {what}")  # fmt: skip
            ax.plot(t_axis, mid, color="C0", lw=1.4, label="median")
        elif series.shape[1] and np.isfinite(series).any():
            for k in range(series.shape[1]):
                if name.startswith("(d)") and i_idx is None:
                    label, colour = "smallest separation", "C0"
                elif name.startswith("(d)"):
                    label = f"robots {i_idx[k] + 1}–{j_idx[k] + 1}" if k < 10 else None
                    colour = f"C{k % 10}"
                else:
                    label = f"robot {k + 1}" if k < 10 else None
                    colour = palette.rgba(palette.robot_rgb(k))
                ax.plot(t_axis, series[:, k], color=colour, lw=1.2, label=label)
        for value, label in refs:
            ax.axhline(value, color="k", ls="--", lw=1, label=f"{label} = {value:g} m")
        ax.set(xlabel="time [s]", ylabel="distance [m]", title=name)
        ax.set_xlim(0, t_end)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, **OUTSIDE)
    return _save(fig, path)


def plot_paths(results, path, *, titles, suptitle: str | None = None) -> str:
    """Paths of several runs side by side (Fig. 6)."""
    fig, axes = plt.subplots(1, len(results), figsize=(6 * len(results), 5.5), squeeze=False)
    for ax, result, title in zip(axes[0], results, titles, strict=True):
        _draw_paths(ax, result, title=title)
        ax.legend(fontsize=7, loc="best")
    if suptitle:
        fig.suptitle(suptitle)
    return _save(fig, path)


# --- the formation of N robots -----------------------------------------------------------------

FORMATION_DPI = 100  # the formation figures are figsize * 100 pixels exactly (no tight crop)
ERROR_LIMIT = 0.25  # colour-bar range of the relative edge error (d_ij - d) / d: ±25 %
ERROR_CMAP = "coolwarm"  # blue: too close, red: too far


def _save_exact(fig, path: str | os.PathLike) -> str:
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=FORMATION_DPI)
    finally:
        plt.close(fig)
    return str(path)


def _final_edges(result):
    """The final proximity edges (E, 2), their lengths (E,) [m], and the lattice report."""
    from mjswarm.analysis import formation

    report = result.lattice[0]
    pos = result.trajectory.pos[-1]
    edges = formation.proximity_pairs(pos, report["kappa"] * report["desired_distance"])
    return edges, formation.pair_distances(pos, edges), report


def plot_formation(result, path, *, title: str | None = None) -> str:
    """The final formation: robots, target, obstacles and the proximity edges (range
    ``kappa d``) coloured by their relative error ``(d_ij - d) / d`` with a colour bar."""
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize

    s, pos = result.scenario, result.trajectory.pos[-1]
    edges, dist, report = _final_edges(result)
    d = report["desired_distance"]
    fig, ax = plt.subplots(figsize=(8, 7), layout="constrained")
    norm = Normalize(-ERROR_LIMIT, ERROR_LIMIT)
    lines = LineCollection(pos[edges], cmap=ERROR_CMAP, norm=norm, linewidths=1.6)
    lines.set_array((dist - d) / d)
    ax.add_collection(lines)
    bar = fig.colorbar(lines, ax=ax, shrink=0.85, extend="both")
    bar.set_label("relative edge error (d_ij - d) / d")
    for k in (-report["tolerance"], report["tolerance"]):
        bar.ax.axhline(k, color="k", lw=0.8)
    ms = max(1.5, 6.0 - 1.5 * np.log10(max(len(pos), 1)))
    start = result.trajectory.pos[0]
    ax.plot(start[:, 0], start[:, 1], ".", color="0.7", ms=ms, label="starts")
    ax.plot(pos[:, 0], pos[:, 1], "o", color="0.2", ms=ms, label=f"{len(pos)} robots")
    for k, ob in enumerate(s.obstacles):
        ax.add_patch(plt.Circle(ob.position, s.field.d_lim_obstacle, lw=0, alpha=0.15,
                                color=palette.rgba(palette.OBSTACLE),
                                label="repulsive region d_lim" if k == 0 else None))  # fmt: skip
        ax.plot(*ob.position, "kx", ms=8, mew=2, label="obstacle" if k == 0 else None)
    walls.draw(ax, s, regions=False)  # (h8-walls)
    ax.plot(*s.target.position, "*", color=palette.rgba(palette.TARGET), ms=14, label="target")
    f = report["final"]
    energy = "-" if f["energy"] is None else f"{f['energy']:.4f}"
    within = "-" if f["within"] is None else f"{100 * f['within']:.0f} %"
    ax.set(
        xlabel="x [m]",
        ylabel="y [m]",
        title=title
        or f"{s.name}: {s.field.kind} + {s.controller.kind} at t = {result.trajectory.t[-1]:g} s\n"
        f"energy/d² {energy}, {within} of {f['edges']} edges within ±{report['tolerance']:.0%}, "
        f"{f['components']} component(s)",
    )
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.grid(alpha=0.3)
    fig.legend(fontsize=8, loc="outside lower center", ncols=5)  # outside the data
    return _save_exact(fig, path)


def plot_neighbour_distances(result, path) -> str:
    """Histogram of the final proximity-edge lengths [m], ``d`` and its band marked."""
    _, dist, report = _final_edges(result)
    d, tol = report["desired_distance"], report["tolerance"]
    fig, ax = plt.subplots(figsize=(7, 4.5), layout="constrained")
    r = report["kappa"] * d
    lo = min(d * (1 - 2 * tol), float(dist.min()) if dist.size else d) * 0.98  # the data's range
    if dist.size:
        ax.hist(dist, bins=np.linspace(lo, r, 49), color="C0", label=f"{dist.size} edges")
    ax.axvspan(d * (1 - tol), d * (1 + tol), color="C2", alpha=0.2, label=f"±{tol:.0%} band")
    ax.axvline(d, color="k", ls="--", lw=1.2, label=f"d = {d:g} m")
    ax.set(xlabel="neighbour distance d_ij [m] (edges, d_ij < kappa d)", ylabel="edges",
           title="Neighbour distances of the final formation", xlim=(lo, r))  # fmt: skip
    ax.legend(fontsize=8)
    return _save_exact(fig, path)


def plot_lattice_over_time(result, path) -> str:
    """Deviation energy / d² (log scale, quasi-lattice bound dashed), fraction of edges within
    the band, and components of the proximity graph against time."""
    report, series = result.lattice
    t = series["t"]
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True, layout="constrained")
    energy = np.where(series["energy"] > 0, series["energy"], np.nan)
    if np.isfinite(energy).any():
        axes[0].semilogy(t, energy, color="C0")
    else:  # no edge with an error at any sample: a flat zero
        axes[0].plot(t, series["energy"], color="C0")
    axes[0].axhline(report["energy_max"], color="k", ls="--", lw=1,
                    label=f"quasi-lattice: ≤ {report['energy_max']:g}")  # fmt: skip
    axes[0].set(ylabel="energy / d²", title="Formation over time")
    axes[1].plot(t, series["within"], color="C2")
    axes[1].axhline(report["within_min"], color="k", ls="--", lw=1,
                    label=f"quasi-lattice: ≥ {report['within_min']:.0%}")  # fmt: skip
    axes[1].set(ylabel=f"edges within ±{report['tolerance']:.0%}", ylim=(-0.02, 1.02))
    axes[2].step(t, series["components"], where="post", color="C3", label="proximity graph")
    axes[2].set(ylabel="components", xlabel="time [s]")
    axes[2].set_ylim(bottom=0)
    t_q = report["time_to_quasi_lattice"]
    for ax in axes:
        if t_q is not None:
            ax.axvline(t_q, color="C1", lw=1, label=f"quasi-lattice from {t_q:.2f} s")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    return _save_exact(fig, path)


def write_formation_figures(result, out_dir, *, stem: str | None = None,
                            progress=None) -> list[str]:  # fmt: skip
    """``formation.png``, ``neighbours.png`` and ``lattice_time.png`` in ``out_dir`` (names
    prefixed with ``stem_`` when given); ``progress(fraction, note)`` hears each figure."""
    prefix = f"{stem}_" if stem else ""
    plots = (("formation", plot_formation), ("neighbours", plot_neighbour_distances),
             ("lattice_time", plot_lattice_over_time))  # fmt: skip
    jobs = [(f"{prefix}{name}.png", functools.partial(plot, result)) for name, plot in plots]
    return run_jobs(jobs, Path(out_dir), progress)
