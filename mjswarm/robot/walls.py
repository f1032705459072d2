"""Walls and boxes in the compiled law: every robot senses each one at its nearest point, as
Olfati-Saber's beta-agents (2006, Section VII.A), through the kind's obstacle kernel of that
distance [m]. The NumPy reference is :func:`mjswarm.robot.fields.common.shape_offsets`; the
model and its reasons: ``docs/walls.md``.

A wall or box is one row ``(cx, cy, cos, sin, hx, hy)`` of the shapes (K, 6): an oriented
rectangle with centre [m], axis direction and half sizes [m]. Round posts stay the point
obstacles of :mod:`mjswarm.robot.onboard` (their loop is unchanged); :func:`add_shapes` runs
after it, only when there are shapes.
"""

from __future__ import annotations

import math

from mjswarm.robot import dispatch, impaired
from mjswarm.robot.jit import jit

D_MIN = 1e-9  # [m] as mjswarm.robot.fields.common: no direction, no term


@jit
def nearest_offset(px, py, vx, vy, shapes, k):
    """``(rx, ry, qx, qy)``: ``r = p - q`` from the nearest point ``q`` of rectangle ``k`` to
    a robot at ``p`` moving at ``v``, and ``q = dr/dt`` (``fields.common.shape_offsets``)."""
    c, s = shapes[k, 2], shapes[k, 3]
    hx, hy = shapes[k, 4], shapes[k, 5]
    dx, dy = px - shapes[k, 0], py - shapes[k, 1]
    lx, ly = c * dx + s * dy, -s * dx + c * dy
    rlx, rly = lx - min(max(lx, -hx), hx), ly - min(max(ly, -hy), hy)
    vlx = c * vx + s * vy if abs(lx) > hx else 0.0
    vly = -s * vx + c * vy if abs(ly) > hy else 0.0
    return c * rlx - s * rly, s * rlx + c * rly, c * vlx - s * vly, s * vlx + c * vly


@jit
def add_shapes(code, pos, vel, shapes, n_obstacles, sensing, p, out, imp):
    """Add every sensed wall's and box's term to ``out`` (N, 4): ``g r`` and its derivative
    ``g r_dot + g' (r . r_dot / d) r`` with the kind's obstacle gain ``g(d)`` at the nearest
    point's distance ``d`` [m]. In an imperfect world the sensed distance is scaled like an
    obstacle's (``impaired.obstacle_factor``, numbered after the ``n_obstacles`` posts)."""
    if imp is not None:
        words = impaired.point_words(imp)
    for i in range(pos.shape[0]):
        px, py, vx, vy = pos[i, 0], pos[i, 1], vel[i, 0], vel[i, 1]
        v0, v1, w0, w1 = out[i, 0], out[i, 1], out[i, 2], out[i, 3]
        for k in range(shapes.shape[0]):
            rx, ry, qx, qy = nearest_offset(px, py, vx, vy, shapes, k)
            d = math.sqrt(rx * rx + ry * ry)
            if d <= D_MIN or d > sensing:
                continue
            if imp is not None:
                f = impaired.obstacle_factor(words, i, n_obstacles + k)
                rx, ry, d = f * rx, f * ry, f * d
            g, dg, active = dispatch.point_gain(1, code, d, p)
            if active:
                radial = dg * (rx * qx + ry * qy) / d
                v0 += g * rx
                v1 += g * ry
                w0 += g * qx + radial * rx
                w1 += g * qy + radial * ry
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = v0, v1, w0, w1
