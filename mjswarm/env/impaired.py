"""The environments' observations in an imperfect world (issue 25): what each robot observes is
what it senses in a run of the same scenario (``docs/robustness.md``): its own and its
neighbours' sensed positions (noise, update period, latency, stuck sensors), the neighbours'
sensed velocities, no vanished robot and no lost link; its own velocity is its true one.

:class:`SensedStates` keeps the true states the next observation needs (the physics steps in
pieces that end at them: :meth:`pieces`) and rebuilds the sensing with
:class:`mjswarm.sim.sensed.SensedWorld`, so the observation at physics step ``k`` equals the
sensing of a run at ``k``. ``SwarmTask(sensing="perfect")`` observes the true state instead.
"""

from __future__ import annotations

import numpy as np

from mjswarm.sim.sensed import STUCK, SensedWorld


class SensedStates:
    """The recorded true states of one episode and the sensing rebuilt from them."""

    def __init__(self, world: SensedWorld):
        self.world = world
        imp = world.imp
        self.dt, self.period, self.latency = imp.dt, imp.period, imp.latency
        first = [int(np.ceil(w / self.period) * self.period)
                 for w, m in zip(world.when, world.mode, strict=True) if m == STUCK]  # fmt: skip
        self.keep = {max(f - self.latency, 0) for f in first}  # the stuck sensors' sources
        self.steps: list[int] = []
        self.pos: list[np.ndarray] = []
        self.vel: list[np.ndarray] = []

    @classmethod
    def of(cls, scenario) -> SensedStates | None:
        world = SensedWorld.of(scenario)
        return None if world is None else cls(world)

    def source(self, k: int) -> int:
        """The step whose true state is sensed at step ``k``."""
        return max((k // self.period) * self.period - self.latency, 0)

    def pieces(self, k0: int, nstep: int) -> list[int]:
        """``nstep`` physics steps from step ``k0`` cut where a needed state falls inside."""
        end = k0 + nstep
        cuts = sorted(s for s in {self.source(end), *self.keep} if k0 < s < end)
        edges = [k0, *cuts, end]
        return [b - a for a, b in zip(edges, edges[1:], strict=False)]

    def record(self, k: int, pos: np.ndarray, vel: np.ndarray) -> None:
        """The true state (N, 2) each at step ``k``; states no later observation needs go."""
        if self.steps and k <= self.steps[-1]:  # a reset: a new episode
            self.steps, self.pos, self.vel = [], [], []
        self.steps.append(k)
        self.pos.append(np.array(pos, float))
        self.vel.append(np.array(vel, float))
        oldest = self.source(k)
        drop = [i for i, s in enumerate(self.steps[:-1])
                if s < oldest and s not in self.keep and self.steps[i + 1] <= oldest]  # fmt: skip
        for i in reversed(drop):
            del self.steps[i], self.pos[i], self.vel[i]

    def sense(self):
        """The :class:`~mjswarm.sim.sensed.Sensed` of the last recorded step (one sample)."""
        t = np.asarray(self.steps, float) * self.dt
        last = np.array([len(self.steps) - 1])
        return self.world.sense(t, np.asarray(self.pos), last, np.asarray(self.vel))

    def observe(self, vel: np.ndarray, **options):
        """The observation (:func:`mjswarm.env.observations.observe`) of the sensed world at
        the last recorded step; ``vel`` (N, 2) [m/s]: the robots' true velocities."""
        from mjswarm.env import observations

        s = self.sense()
        spos, svel = s.pos[0], s.vel[0]
        n = len(spos)
        lost = np.zeros((n, n), bool)
        pairs = s.dropped[0]
        lost[pairs[:, 0], pairs[:, 1]] = lost[pairs[:, 1], pairs[:, 0]] = True
        lost[:, s.hidden[0]] = True
        obs = observations.observe(spos, svel, lost=lost, **options)
        mask = obs["neighbour_mask"][:, :, None]
        obs["neighbours"][:, :, 2:] += (svel - vel)[:, None, :] * mask  # v_j - own true v_i
        obs["velocity"] = np.array(vel, float)
        return obs
