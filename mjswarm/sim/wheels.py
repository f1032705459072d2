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


def loop(law, p, source: int, rows, state, t: float, s, dt: float):
    """One control call of the wheeled on-board loop (NumPy): ``(tau, u, pending, v_ref)``, the
    wheel torques (N, 2) [N m], the recorded force (N, 2) and the controller's state after the
    step (``state`` itself under a held source).

    Args:
        law: a ``ComposedLaw`` (its reference and controller run at the points ahead).
        p: the plant's :meth:`~mjswarm.robot.plants.diff_drive.DiffDrive.wheel_words`.
        source: :data:`SOURCE_WHEELS` or :data:`SOURCE_UNICYCLE` (the wheel speed loop on
            ``rows`` (N, >= 2): wheel speeds [rad/s] or ``(v, w)`` [m/s, rad/s]; the recorded
            reference is 0 and the recorded force the torques), else the law.
        state, t, dt: the controller's state, the time [s] and the physics step [s].
        s: :func:`mjswarm.robot.plants.diff_drive.state` of the world.
    """
    n = len(s["heading"])
    with np.errstate(all="ignore"):
        if source >= SOURCE_WHEELS:
            ref = rows[:, :2]
            if source == SOURCE_UNICYCLE:
                ref = dd.unicycle_to_wheels(ref[:, 0], ref[:, 1], p[dd.R], p[dd.B])
            tau = dd.wheel_speed_loop(ref, s["wheels"], p)
            return tau, tau, state, np.zeros((n, 2))
        point, pvel = dd.point_ahead(s["centre"], s["vel"], s["heading"], s["omega"], p[dd.L])
        u, pending, v_ref = law.control(state, t, point, pvel, dt)
        fwd = np.cos(s["heading"]) * s["vel"][:, 0] + np.sin(s["heading"]) * s["vel"][:, 1]
        tau = dd.wheel_torques(u, s["heading"], fwd, s["omega"], s["wheels"], dt, p)
    return tau, u, pending, v_ref


def add_drag(d: mujoco.MjData, n: int, friction: float) -> None:
    """Add the chassis drag ``-c |v| v`` [N] of ``n`` wheeled robots to ``d.qfrc_passive``."""
    with np.errstate(all="ignore"):
        vel = d.qvel[: dd.NV * n].reshape(n, dd.NV)[:, :2]
        frc = d.qfrc_passive[: dd.NV * n].reshape(n, dd.NV)
        frc[:, :2] += dd.drag(vel, friction)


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
        s = dd.state(d.qpos, d.qvel, self.n)
        tau, self.u, self.pending, self.v_ref = loop(self.law, self.p, self.source, self.rows,
                                                     self.state, d.time, s, self.dt)  # fmt: skip
        d.ctrl[:] = tau.ravel()
        self.record(d, new, s["centre"], s["vel"], s["heading"])

    def passive(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        if not self.stopped:
            add_drag(d, self.n, self.law.plant.friction)
