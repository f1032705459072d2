"""A wheeled robot's heading in a video (plants ``diff_drive``, ``epuck``; the point mass has
none): a spoke from each robot's centre through its rim, ``SPOKE_WIDTH`` of the disc's radius
thick (at least 1 px), coloured against the disc (:func:`~.style.mark_rgb`). Headings between
trajectory samples are the unit vectors ``(cos th, sin th)`` interpolated as the positions and
normalised. The tracking views also pose MuJoCo's robots (:func:`replay_qpos`), so their
chassis and nose turn with them.
"""

from __future__ import annotations

import numpy as np

from mjswarm.output.video.camera import sample_positions

SPOKE_WIDTH = 0.3  # a heading spoke's thickness / the disc's radius (at least 1 px)


def directions(t: np.ndarray, heading: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Unit vectors ``(F, N, 2)`` of the headings at ``times (F,)``, from the samples ``t (T,)``,
    ``heading (T, N)`` [rad]."""
    e = sample_positions(t, np.stack([np.cos(heading), np.sin(heading)], axis=-1), times)
    return e / np.maximum(np.linalg.norm(e, axis=-1, keepdims=True), 1e-12)


def tips(t, pos, heading, times, length: float) -> np.ndarray:
    """The points ``(F, N, 2)`` [m] ``length`` [m] ahead of the robots (``pos (T, N, 2)``)
    along their headings at ``times``."""
    return sample_positions(t, pos, times) + length * directions(t, heading, times)


def replay_qpos(plant, pos: np.ndarray, e: np.ndarray) -> np.ndarray:
    """The wheeled model's ``qpos`` (9N,) of robots at ``pos (N, 2)`` [m] heading along the unit
    vectors ``e (N, 2)``, at rest on the floor (the wheels' angles 0)."""
    from mjswarm.sim.wheeled_model import keyframe_qpos

    q = keyframe_qpos(plant, pos).reshape(len(pos), 9)
    half = np.arctan2(e[:, 1], e[:, 0]) / 2
    q[:, 3], q[:, 6] = np.cos(half), np.sin(half)  # the yaw quaternion (w, 0, 0, z)
    return q.ravel()
