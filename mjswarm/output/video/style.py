"""How a video draws each robot in a frame: its fill and rim colours, its trail's colour and the
proximity edges (pure NumPy; the hook other markings plug into).

* Up to ``SWARM_ROBOTS - 1`` robots each keeps its own colour (:func:`mjswarm.palette.robot_rgbs`,
  as in the figures that name robots).
* From ``SWARM_ROBOTS`` robots on, a robot's colour is its lattice error
  ``e_i = mean_j (d_ij - d) / d`` over its neighbours ``j`` (``d_ij < kappa d``, Olfati-Saber
  2006, eq. 3, ``kappa`` = :data:`mjswarm.analysis.formation.KAPPA`): blue too close, dark on the
  lattice, red too far, saturated at ``±ERROR_LIMIT`` (:func:`error_rgb`); a robot with no
  neighbour is ``LONE``. Trails are then one neutral colour, so the lattice's colours stand out.
* ``edges=True`` adds the proximity edges, each coloured by its own ``(d_ij - d) / d``.
* A wheeled robot's heading mark (a spoke from its centre through its rim, drawn by the panels)
  is ``MARK_DARK`` on a light fill and ``MARK_LIGHT`` on a dark one (:func:`mark_rgb`: the
  fill's luma against ``MARK_LUMA``), so it shows on every robot colour and lattice error.

:class:`RobotStyle` is the hook: :meth:`RobotStyle.frame` gives a :class:`FrameStyle` for the
robots' positions at time ``t``; a subclass may change any robot's fill or rim (to mark a failed
robot, say) without touching the panels that draw them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjswarm import palette

SWARM_ROBOTS = 13  # robots from which colours show the lattice error (the swarm figure's count)
ERROR_LIMIT = 0.1  # |(d_ij - d) / d| at which the colours saturate: the quasi-lattice band
ERROR_COLOURS = np.array([[40, 110, 235], [30, 30, 36], [235, 55, 40]], float)  # -, 0, + limit
LONE = (150, 150, 150)  # a robot without a neighbour
TRAIL = (110, 110, 120)  # the trails of a swarm coloured by error
RIM = (24, 24, 28)  # the dark ring around a robot's disc
MARK_LIGHT, MARK_DARK = (250, 250, 250), RIM  # a heading mark on a dark / a light fill
MARK_LUMA = 150  # [0-255] the fill's luma (ITU-R BT.601) above which its mark is dark


def error_rgb(error: np.ndarray) -> np.ndarray:
    """RGB bytes ``(..., 3)`` of relative errors ``(...)``: ``ERROR_COLOURS`` interpolated
    linearly from ``-ERROR_LIMIT`` (blue) through 0 (dark) to ``+ERROR_LIMIT`` (red)."""
    x = np.clip(np.asarray(error, float) / ERROR_LIMIT, -1.0, 1.0)[..., None]
    lo, mid, hi = ERROR_COLOURS
    rgb = np.where(x < 0, mid + (lo - mid) * -x, mid + (hi - mid) * x)
    return np.rint(rgb).astype(np.uint8)


def robot_errors(pos: np.ndarray, d: float, kappa: float) -> tuple[np.ndarray, ...]:
    """``(errors (N,), edges (E, 2), edge errors (E,))``: each robot's mean relative error over
    its proximity edges (NaN without one) for positions ``pos (N, 2)`` in any length unit of
    which ``d`` is the desired distance."""
    from mjswarm.analysis.formation import pair_distances, proximity_pairs

    n = len(pos)
    edges = proximity_pairs(pos, kappa * d)
    e = (pair_distances(pos, edges) - d) / d
    total = np.bincount(edges.ravel(), weights=np.repeat(e, 2), minlength=n)
    count = np.bincount(edges.ravel(), minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        errors = np.where(count > 0, total / np.maximum(count, 1), np.nan)
    return errors, edges, e


def mark_rgb(fill: np.ndarray) -> np.ndarray:
    """The heading marks' RGB bytes ``(N, 3)`` on discs of ``fill (N, 3)`` (module docstring)."""
    luma = np.asarray(fill, float) @ np.array([0.299, 0.587, 0.114])
    return np.where((luma > MARK_LUMA)[:, None], np.uint8(MARK_DARK), np.uint8(MARK_LIGHT))


@dataclass
class FrameStyle:
    """What is drawn of the robots in one frame: ``fill (N, 3)`` and ``rim (N, 3)`` RGB bytes,
    the ``edges (E, 2)`` to draw (robot indices) and their ``edge_rgb (E, 3)``; ``mark (N,
    3)``: the heading marks' colours (default :func:`mark_rgb` of the fill; only a wheeled
    plant's robots draw one)."""

    fill: np.ndarray
    rim: np.ndarray
    edges: np.ndarray
    edge_rgb: np.ndarray
    mark: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.mark is None:
            self.mark = mark_rgb(self.fill)


class RobotStyle:
    """The robots' colours in every frame (module docstring).

    Args:
        n_robots: Robots of the run.
        desired_distance: ``formation.desired_distance`` [m].
        by_error: Colour robots by their lattice error (default: from ``SWARM_ROBOTS`` robots).
        edges: Draw the proximity edges.
        kappa: Interaction range over ``d`` (default :data:`~mjswarm.analysis.formation.KAPPA`).
    """

    def __init__(self, n_robots: int, desired_distance: float, *, by_error: bool | None = None,
                 edges: bool = False, kappa: float | None = None):  # fmt: skip
        from mjswarm.analysis.formation import KAPPA

        self.n_robots, self.d = n_robots, float(desired_distance)
        self.by_error = n_robots >= SWARM_ROBOTS if by_error is None else bool(by_error)
        self.edges, self.kappa = bool(edges), KAPPA if kappa is None else float(kappa)
        self.identity = palette.robot_rgbs(n_robots)
        self.rim = np.broadcast_to(np.asarray(RIM, np.uint8), (n_robots, 3))
        self.trail_rgb = (np.broadcast_to(np.asarray(TRAIL, np.uint8), (n_robots, 3))
                          if self.by_error else self.identity)  # fmt: skip

    @classmethod
    def of(cls, scenario, *, edges: bool = False) -> RobotStyle:
        """The default style of a run's ``scenario``."""
        return cls(scenario.n_robots, scenario.formation.desired_distance, edges=edges)

    def frame(self, t: float, pos: np.ndarray, scale: float = 1.0) -> FrameStyle:
        """The style at time ``t`` [s] of robots at ``pos (N, 2)``, in units of ``scale`` per
        metre (pixels: the panel's px/m; metres: 1)."""
        none = np.empty((0, 2), np.int64)
        if not (self.by_error or self.edges) or self.n_robots < 2:
            return FrameStyle(self.identity, self.rim, none, np.empty((0, 3), np.uint8))
        errors, edges, e = robot_errors(np.asarray(pos, float), self.d * scale, self.kappa)
        fill = self.identity
        if self.by_error:
            fill = error_rgb(np.nan_to_num(errors))
            fill[np.isnan(errors)] = LONE
        if not self.edges:
            edges, e = none, np.empty(0)
        return FrameStyle(fill, self.rim, edges, error_rgb(e))
