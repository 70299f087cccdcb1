"""N goalspace envs stepped on native threads, behind gymnasium 1.x's VectorEnv API."""

import json

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv as _VectorEnv
from gymnasium.vector.utils import batch_space

from goalspace import _native
from goalspace.envs import IDS, spaces_of


class VectorEnv(_VectorEnv):
    """``num_envs`` copies of one env, stepped in Rust on ``threads`` threads (0: every core)
    with the GIL released. Observations come back as one array per Dict key for the whole
    batch. Autoreset is gymnasium 1.x's default, next step: the step after an env's episode
    ends resets it, ignores its action and returns its first observation with reward 0.

        envs = goalspace.VectorEnv("goalspace/AntMaze-v0", num_envs=8)
        obs, info = envs.reset(seed=0)   # env i seeded with 0 + i
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, env_id="goalspace/AntMaze-v0", num_envs=8, threads=0, **settings):
        name = IDS.get(env_id, env_id)
        self._native = _native.VecEnv(name, num_envs, json.dumps(settings), threads)
        spec = json.loads(self._native.spec_json())
        self.single_observation_space, self.single_action_space = spaces_of(spec)
        self.num_envs = num_envs
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.success_threshold = spec["task"]["success_threshold"]

    @staticmethod
    def _obs(o, ag, dg):
        return {"observation": o, "achieved_goal": ag, "desired_goal": dg}

    def reset(self, *, seed=None, options=None):
        if seed is None:
            seeds = None
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = [None if s is None else int(s) for s in seed]
        o, ag, dg = self._native.reset(seeds)
        return self._obs(o, ag, dg), {}

    def step(self, actions):
        a = np.ascontiguousarray(actions, dtype=np.float32).reshape(self.num_envs, -1)
        o, ag, dg, reward, distance, truncated, reset = self._native.step(a)
        terminated = np.zeros(self.num_envs, dtype=bool)
        info = {"distance": distance, "is_success": distance < self.success_threshold, "autoreset": reset}
        return self._obs(o, ag, dg), reward.astype(np.float64), terminated, truncated, info
