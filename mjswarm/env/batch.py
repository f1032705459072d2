"""B worlds of one environment stepped together on threads, with stacked arrays.

    from mjswarm import env
    worlds = env.batch("swarm100", "target_deployment", "velocity", worlds=16, threads=2, seed=0)
    obs, info = worlds.reset()                          # obs["target"]: (16, 100, 2)
    obs, reward, terminated, truncated, info = worlds.step(actions)   # actions (16, 100, 2)

World ``b`` is the environment of :func:`mjswarm.env.load` with seed ``worlds.seeds[b]`` (``seed +
b``), on the compiled engine: its C callbacks are reentrant and ``mj_step`` releases the GIL, as
do the compiled observations, so the worlds step on ``threads`` at once
(:func:`mjswarm.studies.run.run_all`'s machinery) and each is bit-identical to that world alone,
at any thread count. The model is compiled once and copied for each world.

Arrays: every observation key stacked to (B, N, ...) (:mod:`mjswarm.env.observations`);
actions (B, N, 2) (:mod:`mjswarm.env.tasks`); ``reward`` (B, N), the world's team reward (the
dm_env reward, in [0, 1]) for each of its robots; ``terminated`` (B,) at a collision, a success or
a diverged world (``info["ended"][b]``: ``"collision"``, ``"success"``, ``"diverged"``);
``truncated`` (B,) at the time limit.

Resets, as Gymnasium's vector environments: **next-step autoreset** (a world whose episode ended
is reset by the next :meth:`Batch.step`, which ignores its action there and returns its first
observation with reward 0, ``terminated = truncated = False``), and :meth:`Batch.reset` with a
``mask`` (B,) of the worlds to reset now (all by default).
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import numpy as np
from dm_control.rl.control import PhysicsError

from mjswarm.checks import ConfigError, integer
from mjswarm.scenarios import load_scenario
from mjswarm.scenarios.config import Scenario

MAX_WORLDS = 4096


class Batch:
    """B environments of :func:`mjswarm.env.load` stepped together (module docstring).

    Args:
        scenario, task, control: as :func:`mjswarm.env.load`.
        worlds: B; threads: worlds stepped at once (each on one thread).
        seed: world b's seed is ``seed + b``; or a sequence of B seeds; ``None``: fresh entropy.
        **options: :func:`mjswarm.env.load`'s other options (``control_timestep``,
            ``time_limit``, ``controller``, ``overrides``, task options); the backend is the
            compiled engine's.
    """

    def __init__(self, scenario: str | Scenario = "paper", task: str = "formation",
                 control: str = "velocity", *, worlds: int = 1, threads: int = 1,
                 seed: int | Sequence[int] | None = None, **options):  # fmt: skip
        from mjswarm.env import suite
        from mjswarm.env.physics import SwarmPhysics

        self.n_worlds = integer("worlds", worlds, low=1, high=MAX_WORLDS)
        self.threads = integer("threads", threads, low=1, high=MAX_WORLDS)
        if isinstance(scenario, str):
            scenario = load_scenario(scenario, list(options.pop("overrides", ())))
        self.seeds = _seeds(seed, self.n_worlds)
        options.pop("backend", None)
        first = suite.load(scenario, task, control, seed=self.seeds[0], backend="numba", **options)
        model = first.physics.model.ptr  # compiled for the task's controller
        self.envs = (
            [first]
            + [  # a copy each: dm_control's reset changes flags of its model
                suite.load_with_model(
                    scenario,
                    task,
                    control,
                    seed=s,
                    backend="numba",
                    model=copy.copy(model),
                    overrides=(),
                    **_load_defaults(options),
                )  # fmt: skip
                for s in self.seeds[1:]
            ]
        )
        assert all(isinstance(e.physics, SwarmPhysics) for e in self.envs)
        self.n_robots = scenario.n_robots
        self.scenario = first.task.scenario
        spec = first.action_spec()
        self.action_shape = (self.n_worlds, *spec.shape)
        low, high = (np.broadcast_to(x, spec.shape) for x in (spec.minimum, spec.maximum))
        if np.all(low == low.flat[0]) and np.all(high == high.flat[0]):  # one bound: floats
            self.action_low, self.action_high = float(low.flat[0]), float(high.flat[0])
        else:  # the unicycle's (v, w): the (N, 2) bounds, which broadcast over the worlds
            self.action_low, self.action_high = low.copy(), high.copy()
        self.observation_shapes = {k: (self.n_worlds, *s.shape)
                                   for k, s in first.observation_spec().items()}  # fmt: skip
        self._obs = [None] * self.n_worlds
        self._done = np.ones(self.n_worlds, dtype=bool)  # never reset yet
        self._pool = None
        if self.threads > 1 and self.n_worlds > 1:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(min(self.threads, self.n_worlds))

    # --- Gymnasium-style vector API ----------------------------------------------------------

    def reset(self, mask=None, *, seed: int | Sequence[int] | None = None):
        """Reset the worlds of ``mask`` (B,) (default all); ``seed`` re-seeds their start
        jitter (``seed + b`` or B seeds). Returns ``(obs, info)``: every world's current
        observation, stacked."""
        mask = np.ones(self.n_worlds, bool) if mask is None else np.asarray(mask, bool)
        if mask.shape != (self.n_worlds,):
            raise ValueError(f"mask must have shape ({self.n_worlds},), got {mask.shape}")
        if seed is not None:
            for b, s in enumerate(_seeds(seed, self.n_worlds)):
                if mask[b]:
                    self.envs[b].task.random = np.random.default_rng(s)
        todo = [int(b) for b in np.flatnonzero(mask)]
        for b, obs in zip(todo, self._map(self._reset_one, todo), strict=True):
            self._obs[b] = obs
            self._done[b] = False
        return self._stack(self._obs), {}

    def step(self, actions):
        """One control step of every world with ``actions`` (B, N, 2) (a world that ended at
        the last step resets instead). Returns ``(obs, reward (B, N), terminated (B,),
        truncated (B,), info)``; ``info["ended"]`` says why each world ended (or ``None``)."""
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != self.action_shape:
            raise ValueError(f"actions must have shape {self.action_shape}, got {a.shape}")
        out = self._map(lambda b: self._step_one(b, a[b]), range(self.n_worlds))
        reward = np.empty((self.n_worlds, self.n_robots))
        terminated = np.zeros(self.n_worlds, bool)
        truncated = np.zeros(self.n_worlds, bool)
        ended = [None] * self.n_worlds
        for b, (obs, r, end) in enumerate(out):
            self._obs[b] = obs
            reward[b] = r
            ended[b] = end
            terminated[b] = end in ("collision", "success", "diverged")
            truncated[b] = end == "time_limit"
            self._done[b] = end is not None
        return self._stack(self._obs), reward, terminated, truncated, {"ended": ended}

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def __enter__(self) -> Batch:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- per world -----------------------------------------------------------------------

    def _reset_one(self, b: int):
        return self.envs[b].reset().observation

    def _step_one(self, b: int, action):
        e = self.envs[b]
        if self._done[b]:  # next-step autoreset: the action is ignored
            return self._reset_one(b), 0.0, None
        try:
            ts = e.step(action)
        except PhysicsError:
            e._reset_next_step = True  # dm_control's own flag: the next step resets
            return self._obs[b], 0.0, "diverged"
        if not ts.last():
            return ts.observation, ts.reward, None
        return ts.observation, ts.reward, e.task.ended or "time_limit"

    def _map(self, fn, items):
        """``fn(b)`` for the worlds ``items``, in contiguous shares of one per thread, under
        the compiled callbacks held once for them all."""
        from mjswarm.sim import engine
        from mjswarm.sim.callbacks import installed_callbacks

        items = list(items)
        variant = engine.variant_of(self.envs[0].physics.data.userdata)  # one scenario: one
        with installed_callbacks(*engine.pointers(variant), shared=True):
            for e in self.envs:
                e.physics.callbacks_held = True
            try:
                if self._pool is None or len(items) < 2:
                    return [fn(b) for b in items]
                shares = np.array_split(np.arange(len(items)), min(self.threads, len(items)))
                done = self._pool.map(lambda share: [fn(items[k]) for k in share], shares)
                return [x for part in done for x in part]
            finally:
                for e in self.envs:
                    e.physics.callbacks_held = False

    def _stack(self, obs):
        keys = self.observation_shapes
        return {k: np.stack([o[k] for o in obs]) for k in keys}


def _seeds(seed, n: int) -> list:
    if seed is None:
        return [None] * n
    if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
        return [int(seed) + b for b in range(n)]
    seeds = list(seed)
    if len(seeds) != n:
        raise ConfigError(f"seed must be an integer or {n} seeds (one per world), got {len(seeds)}")
    return seeds


def _load_defaults(options: dict) -> dict:
    from mjswarm.env import suite

    out = dict(options)
    out.setdefault("controller", None)
    out.setdefault("control_timestep", suite.DEFAULT_CONTROL_TIMESTEP)
    out.setdefault("time_limit", None)
    return out
