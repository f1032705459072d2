"""A wheeled robot's heading in a recording: ``runs/<name>/arena/heading``, one arrow per robot
from its chassis centre along its heading ``(cos th, sin th)``, :data:`HEADING_LENGTH` robot
radii long, logged in columns at the arena's samples with the positions (``docs/recording.md``).
A plant without a heading (the point mass) logs no such entity."""

from __future__ import annotations

import numpy as np

HEADING_LENGTH = 1.5  # [robot radii] an arrow pokes out of its robot's disc by half a radius
SHAFT = 0.12  # [robot radii] the arrow's shaft radius
LIGHTEN = 0.6  # the arrows' colour: each robot's, this far towards white (seen on its disc)


def has_heading(scenario) -> bool:
    """Whether ``scenario``'s plant records headings (a wheeled plant)."""
    from mjswarm.sim.wheels import is_wheeled

    return is_wheeled(scenario.plant)


def log_style(log, path, scenario, colors: np.ndarray) -> None:
    """The arrows' static colours (``colors`` (N, 3) RGB bytes lightened) and shaft radius."""
    import rerun as rr

    if not has_heading(scenario):
        return
    light = np.rint(colors * (1 - LIGHTEN) + 255 * LIGHTEN).astype(np.uint8)
    radii = SHAFT * scenario.plant.radius
    log(path("arena", "heading"), rr.Arrows2D.from_fields(colors=light, radii=radii), static=True)


def log_headings(send, path, traj, ks: np.ndarray, idx, origins: np.ndarray, radius: float):
    """The heading arrows of samples ``ks`` of ``traj`` (``traj.heading`` (T, N) [rad]) from
    ``origins`` (K N, 2) [m] (the logged positions), ``N`` per row, on ``idx``."""
    import rerun as rr

    if traj.heading is None:
        return
    th = traj.heading[ks]  # (K, N)
    vectors = HEADING_LENGTH * radius * np.stack([np.cos(th), np.sin(th)], axis=-1)
    per_row = np.full(len(ks), th.shape[1])
    arrows = rr.Arrows2D.columns(origins=origins, vectors=vectors.reshape(-1, 2))
    send(path("arena", "heading"), idx, arrows.partition(per_row))
