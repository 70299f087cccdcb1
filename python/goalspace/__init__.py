"""goalspace's environments as gymnasium environments.

    import gymnasium as gym
    import goalspace  # registers the ids below
    env = gym.make("goalspace/AntPush-v0", images=True)

Each env takes the goalspace env's settings as keyword arguments, with the names the manifests
use (`images`, `scale`, `success_threshold`, `episode_len`, ...; `goalspace describe env NAME
--settings` lists them). Observations follow gymnasium-robotics' goal-conditioned convention, a
Dict of `observation`, `achieved_goal` and `desired_goal`, so that goal-relabelling methods (HER)
work unchanged. `goalspace.VectorEnv` steps N of them on native threads.
"""

from goalspace._native import ENVS
from goalspace.envs import GoalspaceEnv, IDS
from goalspace.vector import VectorEnv

import gymnasium as _gym

for _id, _name in IDS.items():
    if _id not in _gym.registry:
        _gym.register(
            id=_id,
            entry_point="goalspace.envs:GoalspaceEnv",
            kwargs={"env_name": _name},
            max_episode_steps=None,
            disable_env_checker=True,
        )

__all__ = ["ENVS", "IDS", "GoalspaceEnv", "VectorEnv"]
