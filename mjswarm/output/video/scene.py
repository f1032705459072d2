"""What the tracking views (``follow``, ``perspective``) draw over the model (floor, robots,
obstacle posts and their repulsive regions, the target pad), in MuJoCo's scene, and the text
overlay drawn with Pillow on each frame (every view).

Colours come from :mod:`mjswarm.palette`, so a robot looks as it does in the figures and the
rerun recording:

* a disc under each robot in its colour (:func:`mjswarm.palette.robot_rgb`), at least a few
  pixels wide whatever the zoom, and a fading trail of its last ``TRAIL_SECONDS`` of motion
  (line segments whose alpha falls linearly with age);
* the desired formation on the floor: the circle of radius ``target.deploy_distance`` around the
  target (``palette.TARGET``) and, for 3 robots, the equilateral triangle of side
  ``formation.desired_distance`` inscribed in it (``palette.FORMATION``; circumradius
  ``d_des / sqrt(3)`` = 2.89 m for 5 m, the paper's 2.88 m). The paper fixes no orientation for
  the triangle; we turn it so that a vertex points at robot 0's final position;
* an outline of every repulsive region (radius ``field.d_lim_obstacle``, ``palette.REGION``);
* a text overlay: time, phase name (:data:`mjswarm.analysis.phases.PHASE_NAMES`), field and
  controller; in comparisons also the tile label.

Lines, not capsules: on llvmpipe a few hundred transparent capsules (meshes, drawn twice for
transparency) cost 4x the frame time of the same lines.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from mjswarm import palette
from mjswarm.output import walls
from mjswarm.output.video.camera import sample_positions

TRAIL_SECONDS = 5.0  # [s] length of the fading path trails
TRAIL_SEGMENTS = 50  # line segments per trail
TRAIL_ALPHA = 0.75  # alpha of the newest trail segment
OUTLINE_ALPHA = 0.8  # alpha of the formation's circle and triangle


def _circle(center, radius: float, n: int = 73) -> np.ndarray:
    """Closed polyline ``(n, 2)`` [m] of a circle."""
    a = np.linspace(0.0, 2 * math.pi, n)
    return np.asarray(center, float) + radius * np.stack([np.cos(a), np.sin(a)], -1)


def _closed(points: np.ndarray) -> np.ndarray:
    """The polyline ``points (K, 2)`` with its first point again at the end."""
    return np.vstack([points, points[:1]])


def formation_polylines(scenario, final_pos: np.ndarray) -> list[np.ndarray]:
    """Closed polylines ``(K, 2)`` [m] of the desired formation around the target: the deploy
    circle and, for 3 robots, the triangle (a vertex towards robot 0's ``final_pos (N, 2)``)."""
    target = np.asarray(scenario.target.position, float)
    lines = [_circle(target, scenario.target.deploy_distance)]
    if scenario.n_robots == 3:
        d = final_pos[0] - target
        phi = math.atan2(d[1], d[0]) if np.hypot(*d) > 1e-9 else math.pi / 2
        rc = scenario.formation.desired_distance / math.sqrt(3.0)  # circumradius [m]
        b = phi + np.arange(4) * 2 * math.pi / 3
        lines.append(target + rc * np.stack([np.cos(b), np.sin(b)], -1))
    return lines


class Scene:
    """Appends decoration geoms to a renderer's ``MjvScene`` (after ``update_scene``)."""

    def __init__(self, scene):
        import mujoco

        self.mujoco = mujoco
        self.scene = scene
        self.eye = np.eye(3).ravel()
        self.zero = np.zeros(3)

    def _next(self):
        s = self.scene
        if s.ngeom >= s.maxgeom:
            return None  # scene full: drop decorations rather than fail the video
        g = s.geoms[s.ngeom]
        s.ngeom += 1
        return g

    def segment(self, a, b, width: float, rgba, z: float) -> None:
        """A line from ``a`` to ``b`` (floor points [m]) at height ``z`` [m], ``width`` pixels
        wide."""
        if (a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 < 1e-12:
            return
        g = self._next()
        if g is None:
            return
        mj = self.mujoco
        line = mj.mjtGeom.mjGEOM_LINE
        mj.mjv_initGeom(g, line, self.zero, self.zero, self.eye, np.asarray(rgba, np.float32))
        mj.mjv_connector(g, line, width, np.array([a[0], a[1], z]), np.array([b[0], b[1], z]))

    def polyline(self, points: np.ndarray, width: float, rgba, z: float) -> None:
        """Segments between consecutive ``points (K, 2)`` [m]."""
        for a, b in zip(points[:-1], points[1:], strict=True):
            self.segment(a, b, width, rgba, z)

    def disc(self, xy, radius: float, rgba, z: float) -> None:
        """A flat disc of ``radius`` [m] centred on the floor point ``xy`` at height ``z``."""
        g = self._next()
        if g is None:
            return
        mj = self.mujoco
        mj.mjv_initGeom(
            g, mj.mjtGeom.mjGEOM_CYLINDER, np.array([radius, 0.001, 0.0]),
            np.array([xy[0], xy[1], z]), self.eye, np.asarray(rgba, np.float32),
        )  # fmt: skip
        g.specular = 0.0  # flat colour: a disc shows the palette colour, not a highlight


class Decorations:
    """Everything drawn over one run's model: outlines, trails and robot discs.

    Args:
        scenario: The run's scenario.
        t: Trajectory sample times ``(T,)`` [s].
        pos: Trajectory positions ``(T, N, 2)`` [m].
        height: Tile height [px]; line widths and disc sizes scale with it.
    """

    def __init__(self, scenario, t: np.ndarray, pos: np.ndarray, *, height: int, style=None,
                 trail: float | None = TRAIL_SECONDS):  # fmt: skip
        from mjswarm.output.video.style import RobotStyle

        self.t, self.pos, self.height = t, pos, height
        self.plant_radius = scenario.plant.radius
        self.style = RobotStyle.of(scenario) if style is None else style
        self.trail = trail  # [s]; None: the whole path so far
        self.trail_colors = [palette.rgba(c) for c in self.style.trail_rgb]
        circle, *shape = formation_polylines(scenario, pos[-1])
        region = palette.rgba(palette.REGION)
        self.outlines = [  # (polyline, rgba, z [m])
            (circle, palette.rgba(palette.TARGET, OUTLINE_ALPHA), 0.006),
            *((p, palette.rgba(palette.FORMATION, OUTLINE_ALPHA), 0.006) for p in shape),
            *(
                (_circle(ob.position, scenario.field.d_lim_obstacle), region, 0.005)
                for ob in scenario.obstacles
            ),
            *(  # walls and boxes: their regions (MuJoCo draws the blocks) (h8-walls)
                (_closed(walls.region(k, scenario.field.d_lim_obstacle)), region, 0.005)
                for k in scenario.shapes()
            ),
        ]

    def draw(self, scn: Scene, t: float, pos: np.ndarray, mpp: float, *,
             directions: np.ndarray | None = None) -> None:  # fmt: skip
        """Draw the frame at time ``t`` [s] with robots at ``pos (N, 2)`` [m], ``mpp`` metres per
        pixel at the look-at point; ``directions (N, 2)``: a wheeled plant's headings (unit
        vectors), drawn as spokes from the centres through the discs' rims."""
        for poly, rgba, z in self.outlines:
            scn.polyline(poly, 2.0, rgba, z)
        look = self.style.frame(t, pos)
        for (i, j), rgb in zip(look.edges, look.edge_rgb, strict=True):
            scn.segment(pos[i], pos[j], 1.5, palette.rgba(rgb), 0.011)
        length = t - self.t[0] if self.trail is None else self.trail
        if length > 0:
            ages = np.linspace(0.0, length, TRAIL_SEGMENTS + 1)
            trail_t = t - ages
            keep = trail_t >= self.t[0] - 1e-9
            trail = sample_positions(self.t, self.pos, trail_t[keep])  # (K, N, 2)
            width = max(2.0, round(self.height / 160))  # [px]
            for i, rgba in enumerate(self.trail_colors):
                for j in range(len(trail) - 1):
                    alpha = TRAIL_ALPHA * (1.0 - (j + 0.5) / TRAIL_SEGMENTS)
                    scn.segment(trail[j, i], trail[j + 1, i], width, (*rgba[:3], alpha), 0.01)
        radius = max(max(4.0, self.height / 80) * mpp, 1.5 * self.plant_radius)
        for i, rgb in enumerate(look.fill):
            scn.disc(pos[i], radius, palette.rgba(rgb), 0.012)
        if directions is not None:
            from mjswarm.output.video.heading import SPOKE_WIDTH

            width = max(1.0, SPOKE_WIDTH * radius / mpp)  # [px]
            for i, rgb in enumerate(look.mark):
                tip = pos[i] + radius * directions[i]
                scn.segment(pos[i], tip, width, palette.rgba(rgb), 0.013)


def _load_font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except (TypeError, OSError):  # Pillow without FreeType: the fixed bitmap font
        return ImageFont.load_default()


class Overlay:
    """Text boxes drawn with Pillow on a frame's corners."""

    def __init__(self, height: int):
        self.size = max(10, round(height / 34))
        self.font = _load_font(self.size)
        self.big = _load_font(round(self.size * 1.25))
        self.pad = max(3, self.size // 3)
        self._sizes: dict = {}

    def _measure(self, lines: tuple[str, ...], big: bool) -> tuple[int, int]:
        """Widest line and line height [px] of ``lines``, cached (text layout is costly)."""
        key = (lines, big)
        if key not in self._sizes:
            from PIL import Image, ImageDraw

            probe = ImageDraw.Draw(Image.new("L", (1, 1)))
            font = self.big if big else self.font
            boxes = [probe.textbbox((0, 0), line, font=font) for line in lines]
            self._sizes[key] = (max(b[2] for b in boxes), max(b[3] for b in boxes))
        return self._sizes[key]

    def draw(
        self,
        frame: np.ndarray,
        lines: Sequence[str],
        *,
        corner: str,
        big: bool,
        swatch=None,
        template: str | None = None,
    ) -> tuple[int, int, int, int]:
        """Draw ``lines`` in a dark box at the top-left (``corner="tl"``) or bottom-left, after
        a square of colour ``swatch`` (RGB) if given; a ``template`` line sets the box's width
        (for text that changes every frame). Returns the box ``(x, y, w, h)`` [px]."""
        from PIL import Image, ImageDraw

        font = self.big if big else self.font
        text_w, text_h = self._measure(tuple(lines) if template is None else (template,), big)
        line_h = text_h + self.pad // 2
        indent = 0 if swatch is None else line_h
        box_w = min(frame.shape[1], text_w + 2 * self.pad + indent)
        box_h = min(frame.shape[0], line_h * len(lines) + 2 * self.pad)
        y0 = 0 if corner == "tl" else frame.shape[0] - box_h
        region = frame[y0 : y0 + box_h, :box_w]
        region[:] = (region.astype(np.uint16) * 2 // 5 + 10).astype(np.uint8)  # darken
        img = Image.fromarray(np.ascontiguousarray(region))
        d = ImageDraw.Draw(img)
        if swatch is not None:
            side = line_h - self.pad // 2
            d.rectangle([self.pad, self.pad, self.pad + side - 2, self.pad + side - 2],
                        fill=tuple(int(c) for c in swatch[:3]))  # fmt: skip
        for i, line in enumerate(lines):
            xy = (self.pad + indent, self.pad + i * line_h)
            d.text(xy, line, font=font, fill=(255, 255, 255))
        region[:] = np.asarray(img)
        return (0, y0, box_w, box_h)
