"""The imperfect world in a rerun recording (issue 25): under ``runs/<name>/arena/``,
``sensed`` (where the robots were sensed: the noisy, delayed positions they acted on, small grey
points), ``dropped_links`` (the links lost at that update, dashed-red lines between the sensed
positions) and ``failed`` (a red ring and the failure mode on every failed robot). Rebuilt from
the recorded trajectory by :class:`mjswarm.sim.sensed.SensedWorld`; a perfect world logs none.
"""

from __future__ import annotations

import numpy as np

from mjswarm.robot.imperfection import MODES
from mjswarm.sim.sensed import SensedWorld

SENSED_RGB = (90, 90, 90)
DROPPED_RGB = (220, 40, 40)
FAILED_RGB = (230, 0, 0)


class ImpairedLayer:
    """Logs the sensed positions, dropped links and failed robots of a run's samples."""

    def __init__(self, world: SensedWorld, radius: float):
        self.world, self.radius = world, radius

    @classmethod
    def of(cls, scenario) -> ImpairedLayer | None:
        world = SensedWorld.of(scenario)
        return None if world is None else cls(world, scenario.plant.radius)

    def log_styles(self, stream, path) -> None:
        import rerun as rr

        stream.log(path("arena", "sensed"), rr.Points2D.from_fields(
            colors=[SENSED_RGB], radii=0.4 * self.radius), static=True)  # fmt: skip
        stream.log(path("arena", "dropped_links"), rr.LineStrips2D.from_fields(
            colors=[DROPPED_RGB], radii=0.04), static=True)  # fmt: skip
        ring = rr.Points2D.from_fields(colors=[FAILED_RGB], radii=1.8 * self.radius,
                                       show_labels=True)  # fmt: skip
        stream.log(path("arena", "failed"), ring, static=True)

    def log(self, stream, path, traj, ks: np.ndarray, idx) -> None:
        """Samples ``ks`` (indices into ``traj``, the samples up to ``ks[-1]`` recorded)."""
        import rerun as rr

        end = int(ks[-1]) + 1
        sensed = self.world.sense(traj.t[:end], traj.pos[:end], ks)
        n_rows, n = sensed.pos.shape[:2]
        send = stream.send_columns
        visible = ~sensed.hidden
        send(path("arena", "sensed"), idx, rr.Points2D.columns(
            positions=sensed.pos[visible]).partition(visible.sum(axis=1)))  # fmt: skip
        strips = [sensed.pos[r][d] for r, d in enumerate(sensed.dropped)]  # (D, 2, 2) each
        flat = np.concatenate([s for s in strips if len(s)] or [np.zeros((0, 2, 2))])
        send(path("arena", "dropped_links"), idx, rr.LineStrips2D.columns(
            strips=flat).partition([len(s) for s in strips]))  # fmt: skip
        failed = sensed.failed
        modes = np.broadcast_to(self.world.mode, (n_rows, n))[failed].astype(int)
        send(path("arena", "failed"), idx, rr.Points2D.columns(
            positions=traj.pos[ks][failed],
            labels=[MODES[m - 1] for m in modes]).partition(failed.sum(axis=1)))  # fmt: skip
