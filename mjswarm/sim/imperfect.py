"""The NumPy reference of the imperfect world (``--backend numpy``): the control law of
:class:`~mjswarm.sim.simulation.ComposedLaw` with the sensing, the drive and the faults of
``docs/robustness.md``, written again in NumPy around the kinds' NumPy fields so that it checks
the compiled loop (:mod:`mjswarm.robot.impaired`); only the random draws are shared
(:mod:`mjswarm.robot.noise`, the same numbers by construction).

With range noise, dropout or a vanished robot, every robot's field is computed on its own view
of the swarm (its sensed neighbours moved along their line of sight by the link's factor), one
call of the kind's ``reference`` per robot: O(N^2) per robot, a reference for small swarms.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mjswarm.robot import noise
from mjswarm.robot.fields import clip_speed
from mjswarm.robot.fields.common import D_MIN, beta_terms, field_reference, shape_offsets
from mjswarm.robot.imperfection import MODES, WANDER_PERIOD, Imperfection, fault_schedule
from mjswarm.robot.plant import drive_force, friction_force
from mjswarm.sim.simulation import ComposedLaw

RANGE_FLOOR = 0.1  # as mjswarm.robot.impaired: a distance is never sensed below a tenth of itself
STOP, VANISH, STUCK, WANDER = (MODES.index(m) + 1 for m in MODES)


def numpy_law(scenario, reference):
    """The NumPy law of ``scenario``: the :class:`~mjswarm.sim.simulation.ComposedLaw` of its
    field's ``reference``, its controller and plant, or in an imperfect world an
    :class:`ImperfectLaw`."""
    imp = Imperfection.of(scenario)
    if imp is None:
        return ComposedLaw(scenario.plant, reference, scenario.controller)
    return ImperfectLaw(scenario, imp)


class ImperfectLaw:
    """The imperfect control law of ``scenario`` (with its :class:`Imperfection` ``imp``)."""

    def __init__(self, scenario, imp: Imperfection):
        s = scenario
        self.plant, self.controller, self.imp = s.plant, s.controller, imp
        self.field = s.field
        self.open_field = dataclasses.replace(s.field, sensing_range=math.inf)
        self.range = float(s.field.sensing_range)
        self.target = np.asarray(s.target.position, float)
        self.obstacles = np.asarray([o.position for o in s.obstacles], float).reshape(-1, 2)
        self.shapes = s.shapes()  # walls and boxes, sensed at their nearest points
        self.d_des = s.formation.desired_distance
        self.key = noise.key_of(imp.seed)
        n = imp.n_robots
        self.ring = np.zeros((imp.slots, n, 4))
        self.filled, self.last_t = False, None
        self.when, self.mode = fault_schedule(imp.faults, n, imp.seed, imp.dt)
        self.bias = imp.bias()
        self.stuck = np.full((n, 2), np.nan)

    def initial_state(self, n_robots: int) -> np.ndarray:
        return self.controller.initial_state(n_robots)

    def friction(self, vel):
        return friction_force(vel, self.plant.friction)

    def sense(self, t: float, pos, vel):
        """``(spos, svel, hidden, ks)``: the sensed positions and velocities (N, 2), the
        vanished robots (N,) and the sensors' update step."""
        imp, s = self.imp, self.imp.sensing
        k = math.floor(t / imp.dt + 0.5)
        state = np.hstack([pos, vel])
        if not self.filled:
            self.ring[:], self.filled = state, True
        elif t != self.last_t:
            self.ring[k % imp.slots] = state
        self.last_t = t
        ks = (k // imp.period) * imp.period
        past = self.ring[max(ks - imp.latency, 0) % imp.slots]
        spos, svel = past[:, :2].copy(), past[:, 2:].copy()
        if s.position_noise > 0:
            z = [noise.normals(self.key, noise.POSITION, ks, i) for i in range(len(pos))]
            spos += s.position_noise * np.array(z)
        failed = ks >= self.when
        stuck = failed & (self.mode == STUCK)
        fresh = stuck & np.isnan(self.stuck[:, 0])
        self.stuck[fresh] = spos[fresh]
        spos[stuck], svel[stuck] = self.stuck[stuck], 0.0
        return spos, svel, failed & (self.mode == VANISH), ks

    def _factor(self, stream: int, ks: int, b: int) -> float:
        z = noise.normal(self.key, stream, ks, b)
        return max(1.0 + self.imp.sensing.range_noise * z, RANGE_FLOOR)

    def _link(self, i: int, j: int, ks: int) -> float:
        s, b = self.imp.sensing, noise.pair(i, j)
        if s.dropout > 0 and noise.uniform(self.key, noise.DROPOUT, ks, b) < s.dropout:
            return 0.0
        return self._factor(noise.RANGE, ks, b) if s.range_noise > 0 else 1.0

    def reference(self, spos, svel, hidden, ks):
        """The field (v_ref, dv_ref) (N, 2) each on what every robot senses."""
        s = self.imp.sensing
        if s.range_noise == 0 and s.dropout == 0 and not hidden.any():
            return field_reference(self.field, spos, svel, self.target, self.obstacles,
                                   self.shapes, self.d_des)  # fmt: skip
        n = len(spos)
        v_ref, dv_ref = np.zeros((n, 2)), np.zeros((n, 2))
        for i in range(n):
            p = spos[i]
            seen, views = [], []
            for j in range(n):
                d = math.dist(p, spos[j])
                if j == i or d <= D_MIN or d > self.range or hidden[i] or hidden[j]:
                    continue
                f = self._link(i, j, ks)
                if f > 0:
                    seen.append(j)
                    views.append(p - f * (p - spos[j]))
            f_t = self._factor(noise.TARGET_RANGE, ks, i) if s.range_noise > 0 else 1.0
            target = p - f_t * (p - self.target)
            obstacles = []
            for m, o in enumerate(self.obstacles):
                d = math.dist(p, o)
                if D_MIN < d <= self.range:
                    b = i | (m << noise.ROBOT_BITS)
                    f = self._factor(noise.OBSTACLE_RANGE, ks, b) if s.range_noise > 0 else 1.0
                    obstacles.append(p - f * (p - o))
            pos_i = np.array([p, *views]).reshape(-1, 2)
            vel_i = np.array([svel[i], *svel[seen]]).reshape(-1, 2)
            obs_i = np.array(obstacles).reshape(-1, 2)
            v, dv = self.open_field.reference(pos_i, vel_i, target, obs_i, d_des=self.d_des)
            v_ref[i], dv_ref[i] = v[0], dv[0]
            if len(self.shapes):
                v, dv = self._shapes(i, p, svel[i], ks)
                v_ref[i], dv_ref[i] = v_ref[i] + v, dv_ref[i] + dv
        return v_ref, dv_ref

    def _shapes(self, i: int, p, v, ks: int):
        """Robot ``i``'s terms (2,) x 2 of the walls and boxes, each sensed distance scaled by
        its factor like an obstacle's (numbered after the posts, as ``impaired.point``)."""
        r, r_dot = shape_offsets(p[None], v[None], self.shapes)
        d = np.hypot(r[0, :, 0], r[0, :, 1])
        seen = np.flatnonzero((d > D_MIN) & (d <= self.range))
        m, s = len(self.obstacles), self.imp.sensing
        f = np.ones(len(seen))
        if s.range_noise > 0:
            blocks = [i | ((m + int(k)) << noise.ROBOT_BITS) for k in seen]
            f = np.array([self._factor(noise.OBSTACLE_RANGE, ks, b) for b in blocks])
        r, r_dot = f[None, :, None] * r[:, seen], r_dot[:, seen]
        v_ref, dv_ref = beta_terms(self.open_field, p[None], r, r_dot, self.target, self.d_des)
        return v_ref[0], dv_ref[0]

    def actuate(self, t: float, u):
        """The drive's force (N, 2) [N] for the commands ``u``: ``f (u + b)``, failed motors."""
        imp = self.imp
        k = math.floor(t / imp.dt + 0.5)
        failed = k >= self.when
        u = np.array(u, dtype=float)
        wander = np.flatnonzero(failed & (self.mode == WANDER))
        turn_steps = max(round(WANDER_PERIOD / imp.dt), 1)
        for i in wander:
            a = 2.0 * math.pi * noise.uniform(self.key, noise.WANDER, k // turn_steps, int(i))
            u[i] = imp.max_force * math.cos(a), imp.max_force * math.sin(a)
        u = u + self.bias
        if imp.actuation.factor > 0:
            z = np.array([noise.normals(self.key, noise.FACTOR, k, i) for i in range(len(u))])
            u = u * (1.0 + imp.actuation.factor * z)
        u[failed & ((self.mode == STOP) | (self.mode == VANISH))] = 0.0
        return u

    def control(self, state, t, pos, vel, dt):
        """``(u, new_state, v_ref)`` as :meth:`ComposedLaw.control`, in the imperfect world."""
        spos, svel, hidden, ks = self.sense(t, pos, vel)
        v_ref, dv_ref = clip_speed(*self.reference(spos, svel, hidden, ks), self.plant.max_speed)
        u_cmd, new_state = self.controller.force(state, vel, v_ref, dv_ref, dt)
        p = self.plant
        u = drive_force(self.actuate(t, u_cmd), vel, p.friction, p.mass, dt, p.max_force,
                        p.max_speed, p.speed_limit)  # fmt: skip
        return u, new_state, v_ref
