"""The NumPy reference callbacks of a wheeled world (plant ``diff_drive``): the twin of the
compiled :mod:`mjswarm.robot.wheels`, written with the vectorised functions of
:mod:`mjswarm.robot.plants.diff_drive`.

It records what the compiled engine records: the chassis centres [m] and velocities [m/s], the
field's reference at the points ahead [m/s] and the drive's force there [N] (the wheel torques
[N m] under a held wheel speed or ``(v, w)`` source, with a zero reference) and the headings
[rad].
"""

from __future__ import annotations

import mujoco
import numpy as np

from mjswarm.robot import onboard
from mjswarm.robot import wheels as compiled_wheels
from mjswarm.robot.plants import diff_drive as dd
from mjswarm.sim.world import PythonWorld

SOURCE_WHEELS, SOURCE_UNICYCLE = compiled_wheels.SOURCE_WHEELS, compiled_wheels.SOURCE_UNICYCLE


def is_wheeled(plant) -> bool:
    """Whether ``plant`` is a wheeled plant kind (the wheels' callbacks drive it)."""
    return callable(getattr(plant, "wheel_words", None))


class WheeledWorld(PythonWorld):
    """The Python callbacks of one wheeled world around a ``ComposedLaw`` (its reference and
    controller run at the points ahead), recording rows as :class:`PythonWorld` does, with the
    headings."""

    records_heading = True  # the rows end with the headings [rad]

    def __init__(self, law, d: mujoco.MjData, n_robots: int, dt: float, *, rows: int,
                 record_every: int = 1):  # fmt: skip
        super().__init__(law, d, n_robots, dt, rows=rows, record_every=record_every)
        self.p = law.plant.wheel_words()
        self.source, self.rows = onboard.SOURCE_FIELD, np.zeros((n_robots, 4))

    def hold(self, source: int, rows) -> None:
        """Drive from held rows (N, 4): :data:`SOURCE_WHEELS` (left, right wheel speeds
        [rad/s]) or :data:`SOURCE_UNICYCLE` (``v`` [m/s], ``w`` [rad/s])."""
        self.source = source
        self.rows = np.zeros((self.n, 4)) if rows is None else np.asarray(rows, float).reshape(
            self.n, 4)  # fmt: skip

    def control(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        new = self.begin(d)
        if new is None:
            return
        n, p = self.n, self.p
        s = dd.state(d.qpos, d.qvel, n)
        with np.errstate(all="ignore"):
            if self.source >= SOURCE_WHEELS:
                ref = self.rows[:, :2]
                if self.source == SOURCE_UNICYCLE:
                    ref = dd.unicycle_to_wheels(ref[:, 0], ref[:, 1], p[dd.R], p[dd.B])
                tau = dd.wheel_speed_loop(ref, s["wheels"], p)
                self.u, self.v_ref = tau, np.zeros((n, 2))
            else:
                point, pvel = dd.point_ahead(s["centre"], s["vel"], s["heading"], s["omega"],
                                             p[dd.L])  # fmt: skip
                self.u, self.pending, self.v_ref = self.law.control(self.state, d.time, point,
                                                                     pvel, self.dt)  # fmt: skip
                fwd = np.cos(s["heading"]) * s["vel"][:, 0] + np.sin(s["heading"]) * s["vel"][:, 1]
                tau = dd.wheel_torques(self.u, s["heading"], fwd, s["omega"], s["wheels"],
                                       self.dt, p)  # fmt: skip
        d.ctrl[:] = tau.ravel()
        self.record(d, new, s["centre"], s["vel"], s["heading"])

    def passive(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        if not self.stopped:
            n = self.n
            with np.errstate(all="ignore"):
                vel = d.qvel[: dd.NV * n].reshape(n, dd.NV)[:, :2]
                frc = d.qfrc_passive[: dd.NV * n].reshape(n, dd.NV)
                frc[:, :2] += dd.drag(vel, self.law.plant.friction)
