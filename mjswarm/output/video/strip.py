"""The plot strip under a comparison grid: each panel's mean robot-target distance [m] against
simulation time [s], with a cursor at the frame's time.

The curves are drawn once with matplotlib (Agg) into an image; a frame only copies that image
and draws the cursor, a ``CURSOR_PX`` wide column (:meth:`Strip.draw`). Panel ``k``'s curve has
colour :func:`mjswarm.palette.robot_rgb` ``(k)``, the same as the square in its tile's label;
the dashed line is the target's deploy distance (``palette.REFERENCE``). The strip is
``STRIP_FRACTION`` of the frame's height, rounded down to 16 pixels (144 of 720).
"""

from __future__ import annotations

import numpy as np

from mjswarm import palette
from mjswarm.output.video.camera import MACRO_BLOCK
from mjswarm.output.video.raster import BACKGROUND

STRIP_FRACTION = 0.2  # of the frame's height
CURSOR_PX = 2  # [px] width of the time cursor
MAX_POINTS = 2000  # samples per curve


def strip_height(height: int) -> int:
    """Height [px] of the strip in a frame ``height`` pixels tall (a multiple of 16)."""
    return max(2 * MACRO_BLOCK, int(height * STRIP_FRACTION) // MACRO_BLOCK * MACRO_BLOCK)


def robot_target_distance(result) -> tuple[np.ndarray, np.ndarray]:
    """Times ``(T,)`` [s] and the robots' mean distance to the target ``(T,)`` [m]."""
    tr = result.trajectory
    step = max(1, len(tr.t) // MAX_POINTS)
    target = np.asarray(result.scenario.target.position, float)
    d = np.linalg.norm(tr.pos[::step] - target, axis=-1).mean(axis=1)
    return tr.t[::step], d


class Strip:
    """The pre-rendered strip of ``runs`` (``(label, RunResult)`` pairs), ``width x height``
    pixels, time axis ``0 .. duration`` [s]."""

    def __init__(self, runs, width: int, height: int, duration: float):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        dpi = 100.0
        fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
        FigureCanvasAgg(fig)
        bg = palette.rgba(BACKGROUND)
        fig.patch.set_facecolor(bg)
        font = max(6.0, height / 16)
        ax = fig.add_axes((0.06, 0.22, 0.80, 0.70))
        ax.set_facecolor(bg)
        for k, (label, result) in enumerate(runs):
            t, d = robot_target_distance(result)
            ax.plot(t, d, color=palette.rgba(palette.robot_rgb(k)), lw=1.4, label=label)
        deploy = runs[0][1].scenario.target.deploy_distance
        ax.axhline(deploy, color=palette.rgba(palette.REFERENCE), lw=0.8, ls="--")
        ax.set_xlim(0.0, duration)
        ax.set_ylim(bottom=0.0)
        ax.set_xlabel("t [s]", fontsize=font, color="white", labelpad=1)
        ax.set_ylabel("robot-target [m]", fontsize=font, color="white")
        ax.tick_params(colors="white", labelsize=font, length=2, pad=1)
        for spine in ax.spines.values():
            spine.set_color(palette.rgba(palette.REFERENCE))
        ax.legend(loc="center left", bbox_to_anchor=(1.005, 0.5), fontsize=font * 0.9,
                  frameon=False, labelcolor="white", handlelength=1.2)  # fmt: skip
        fig.canvas.draw()
        rgba = np.asarray(fig.canvas.buffer_rgba())
        self.image = np.ascontiguousarray(rgba[..., :3])
        (x0, y0), (x1, y1) = ax.transData.transform([(0.0, 0.0), (duration, 0.0)])
        top = ax.transAxes.transform((0.0, 1.0))[1]
        self.x0, self.x1, self.duration = float(x0), float(x1), float(duration)
        self.rows = slice(int(round(height - top)), int(round(height - y0)))

    def x_of(self, t: float) -> int:
        """Pixel column of time ``t`` [s]."""
        frac = min(max(t / self.duration, 0.0), 1.0) if self.duration > 0 else 0.0
        return int(round(self.x0 + frac * (self.x1 - self.x0)))

    def draw(self, out: np.ndarray, t: float) -> None:
        """Write the strip with the cursor at ``t`` [s] into ``out`` (its shape)."""
        out[:] = self.image
        self.cursor(out, t)

    def cursor(self, out: np.ndarray, t: float) -> None:
        """Draw only the cursor at ``t`` [s] on ``out``, which holds :attr:`image`."""
        x = self.x_of(t)
        out[self.rows, max(0, x - CURSOR_PX // 2) : x - CURSOR_PX // 2 + CURSOR_PX] = 255
