"""The swarm as a PettingZoo ``ParallelEnv``: every robot an agent with its own observation and
action, on the compiled engine (:func:`mjswarm.env.load`).

    from mjswarm import env
    swarm = env.parallel_env("swarm100", "target_deployment", "velocity")
    obs, infos = swarm.reset(seed=0)
    while swarm.agents:
        actions = {a: swarm.action_space(a).sample() for a in swarm.agents}
        obs, rewards, terminations, truncations, infos = swarm.step(actions)

Agents ``robot_0 ... robot_{N-1}`` (``possible_agents``). Agent i's observation is row i of
:mod:`mjswarm.env.observations` as a ``gymnasium.spaces.Dict``: ``position``, ``velocity``,
``target`` (2,), ``neighbours`` (K, 4), ``neighbour_mask`` (K,), ``obstacles`` (K_o, 2),
``obstacle_mask`` (K_o,) (a wheeled plant's also ``heading`` (2,)); its action a ``Box`` (2,): a
force [N], a reference velocity [m/s], wheel speeds [rad/s] or ``(v, w)`` within the task's
bounds (:mod:`mjswarm.env.tasks`). Spaces are built once: ``observation_space(agent)`` returns
the same object on every call.

Agents leave as PettingZoo expects (removed from ``agents`` after the step that ends them, never
revived): a robot in a contact (another robot or an obstacle post, at any physics step of the
control step) is **terminated** (``end_on_collision``, default); a robot beyond the floor
(:func:`mjswarm.sim.model.floor_half_size`) is **truncated**; the task's success terminates
every agent (``end_on_success``), the time limit truncates every agent. A removed robot stays in
the world, commanded to zero (velocity mode: it brakes to rest; force mode: it coasts), and is
still sensed by the others. Rewards: the task's team reward (:mod:`mjswarm.env.rewards`, in [0,
1]) for every live agent, 0 for an agent in a contact.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from mjswarm.scenarios import load_scenario
from mjswarm.sim.model import floor_half_size


class SwarmParallelEnv(ParallelEnv):
    """The PettingZoo parallel environment of a scenario's swarm (module docstring).

    Args:
        scenario, task, control: as :func:`mjswarm.env.load`.
        seed: the start jitter's seed (``reset(seed=...)`` re-seeds it).
        end_on_collision: a robot in a contact is terminated (else it goes on).
        end_on_success: the task's success terminates every agent.
        **options: :func:`mjswarm.env.load`'s other options.
    """

    metadata = {"name": "mjswarm_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(self, scenario="paper", task="target_deployment", control="velocity", *,
                 seed=None, end_on_collision: bool = True, end_on_success: bool = True,
                 **options):  # fmt: skip
        from mjswarm.env import suite

        if isinstance(scenario, str):
            scenario = load_scenario(scenario, list(options.pop("overrides", ())))
        if not isinstance(end_on_collision, bool):
            from mjswarm.checks import ConfigError

            raise ConfigError(f"end_on_collision must be True or False, got {end_on_collision!r}")
        self.env = suite.load(scenario, task, control, seed=seed, end_on_collision=False,
                             end_on_success=end_on_success, **options)  # fmt: skip
        self.end_on_collision = end_on_collision
        self.render_mode = None
        n = scenario.n_robots
        self.possible_agents = [f"robot_{i}" for i in range(n)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._live = np.zeros(n, dtype=bool)
        self._bound = floor_half_size(scenario)
        spec = self.env.action_spec()  # one robot's row of the bounds (the unicycle's differ)
        self._low = np.broadcast_to(spec.minimum, spec.shape)[0].astype(np.float64)
        self._high = np.broadcast_to(spec.maximum, spec.shape)[0].astype(np.float64)
        self._obs_spec = self.env.observation_spec()
        self._obs_spaces: dict = {}
        self._action_spaces: dict = {}

    def observation_space(self, agent):
        """The agent's observation space (made once: the same object on every call)."""
        space = self._obs_spaces.get(agent)
        if space is None:
            self._index[agent]  # a KeyError for an unknown agent
            boxes = {}
            for key, spec in self._obs_spec.items():
                low, high = (0.0, 1.0) if key.endswith("mask") else (-np.inf, np.inf)
                boxes[key] = spaces.Box(low, high, spec.shape[1:], np.float64)
            space = self._obs_spaces[agent] = spaces.Dict(boxes)
        return space

    def action_space(self, agent):
        """The agent's action space (made once: the same object on every call)."""
        space = self._action_spaces.get(agent)
        if space is None:
            self._index[agent]
            space = self._action_spaces[agent] = spaces.Box(self._low, self._high, (2,),
                                                             np.float64)  # fmt: skip
        return space

    def reset(self, seed=None, options=None):
        if seed is not None:
            self.env.task.random = np.random.default_rng(seed)
        ts = self.env.reset()
        self._live[:] = True
        self.agents = list(self.possible_agents)
        return self._split(ts.observation, self.agents), {a: {} for a in self.agents}

    def step(self, actions):
        """One control step; ``actions`` maps live agents to their (2,) action (a missing or
        removed agent is commanded to zero)."""
        n = len(self.possible_agents)
        a = np.zeros((n, 2))
        for agent, action in actions.items():
            i = self._index[agent]
            if self._live[i]:
                a[i] = action
        agents = self.agents
        ts = self.env.step(a)
        physics, task = self.env.physics, self.env.task
        pos = physics.positions()
        touched = physics.drive.touched.copy()
        value = task.reward(pos, physics.velocities(), task._current(physics))
        ended_all = ts.last()
        success = ended_all and task.ended == "success"
        outside = np.any(np.abs(pos) > self._bound, axis=1)
        rewards, terminations, truncations = {}, {}, {}
        for agent in agents:
            i = self._index[agent]
            hit = bool(touched[i])
            rewards[agent] = 0.0 if hit else float(value)
            terminations[agent] = success or (hit and self.end_on_collision)
            truncations[agent] = not terminations[agent] and (ended_all or bool(outside[i]))
            if terminations[agent] or truncations[agent]:
                self._live[i] = False
        obs = self._split(ts.observation, agents)
        infos = {agent: {} for agent in agents}
        self.agents = [agent for agent in agents if self._live[self._index[agent]]]
        return obs, rewards, terminations, truncations, infos

    def render(self):
        return None

    def close(self):
        pass

    def state(self) -> np.ndarray:
        """The global state: every robot's position and velocity (N, 4)."""
        physics = self.env.physics
        return np.concatenate([physics.positions(), physics.velocities()], axis=1)

    def _split(self, observation, agents):
        return {
            agent: {key: value[self._index[agent]] for key, value in observation.items()}
            for agent in agents
        }
