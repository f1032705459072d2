"""The Python reference callbacks of one world (the ``"numpy"`` backend): the base that the
point mass's :class:`PythonWorld` and the wheeled plant's
:class:`mjswarm.sim.wheels.WheeledWorld` share. They record the rows the compiled engine
records (:mod:`mjswarm.sim.samples`): one per new physics time, every ``record_every``-th kept.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from mjswarm.sim import samples


class PythonWorld:
    """The Python reference callbacks of one world: a ``ComposedLaw`` (or any object with its
    methods) in ``mjcb_control`` / ``mjcb_passive``, recording the rows the compiled engine
    records. After MuJoCo resets a bad state (time goes back) it stops, as the engine does.

    Subclasses for other plants set :attr:`records_heading` and override :meth:`control` and
    :meth:`passive`, with :meth:`begin` and :meth:`record` around their own loop.
    """

    records_heading = False  # the point mass records no headings [rad]

    def __init__(self, law, d: mujoco.MjData, n_robots: int, dt: float, *, rows: int,
                 record_every: int = 1):  # fmt: skip
        self.law, self.n, self.dt, self.every = law, n_robots, dt, record_every
        self.heading = n_robots if self.records_heading else 0  # heading words per row
        self.buffer = samples.new_buffer(rows, n_robots, self.heading)
        self.state = self.pending = law.initial_state(n_robots)
        self.state_time = -math.inf
        self.sample = 0
        self.stopped = False
        self.v_ref = self.u = np.zeros((n_robots, 2))

    def begin(self, d: mujoco.MjData) -> bool | None:
        """``None`` once MuJoCo has reset the state (the world stops), else whether ``d.time``
        is a new physics step (then the last step's controller state is committed)."""
        if self.stopped or d.time < self.state_time:
            self.stopped = True
            return None
        new = d.time != self.state_time
        if new:
            self.state, self.state_time = self.pending, d.time
        return new

    def record(self, d: mujoco.MjData, new: bool, pos, vel, heading=None) -> None:
        """Record the sample of a new time (every ``record_every``-th): ``pos``, ``vel`` (N, 2),
        this step's ``v_ref`` and ``u``, the contacts and ``heading`` (N,) [rad] if any."""
        if new:
            if self.sample % self.every == 0:
                geoms = samples.collisions(d)
                samples.write_row(self.buffer, self.n, d.time, pos, vel, self.v_ref, self.u,
                                  len(geoms), geoms, heading)  # fmt: skip
            self.sample += 1

    def control(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        new = self.begin(d)
        if new is None:
            return
        n = self.n
        pos, vel = d.qpos.reshape(n, 2), d.qvel.reshape(n, 2)
        with np.errstate(all="ignore"):  # IEEE semantics; non-finite results are caught per chunk
            self.u, self.pending, self.v_ref = self.law.control(self.state, d.time, pos, vel,
                                                                 self.dt)  # fmt: skip
        d.ctrl[:] = self.u.ravel()
        self.record(d, new, pos, vel)

    def passive(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        if not self.stopped:
            with np.errstate(all="ignore"):
                d.qfrc_passive[:] += self.law.friction(d.qvel.reshape(self.n, 2)).ravel()

    def callbacks(self):
        return self.control, self.passive

    def status(self) -> int:
        return 0

    def record_all(self) -> None:
        self.every = 1
