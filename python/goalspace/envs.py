"""One goalspace env as a gymnasium.Env."""

import json

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from goalspace import _native

IDS = {
    "goalspace/PointMaze-v0": "point_maze",
    "goalspace/AntMaze-v0": "ant_maze",
    "goalspace/AntMazeReflected-v0": "ant_maze_reflected",
    "goalspace/AntPush-v0": "ant_push",
    "goalspace/AntFall-v0": "ant_fall",
    "goalspace/AntBlock-v0": "ant_block",
    "goalspace/AntBlockMaze-v0": "ant_block_maze",
}


def spaces_of(spec):
    """The observation Dict and the action Box of a goalspace env spec."""
    od, gd = spec["obs"]["dim"], len(spec["task"]["goal_indices"])
    inf = np.float32(np.inf)
    observation = spaces.Dict(
        {
            "observation": spaces.Box(-inf, inf, (od,), np.float32),
            "achieved_goal": spaces.Box(-inf, inf, (gd,), np.float32),
            "desired_goal": spaces.Box(-inf, inf, (gd,), np.float32),
        }
    )
    a = spec["action"]
    action = spaces.Box(np.array(a["low"], np.float32), np.array(a["high"], np.float32), dtype=np.float32)
    return observation, action


class GoalspaceEnv(gym.Env):
    """A goalspace env with its task, as goalspace's training loop sees it.

    Each episode draws a goal uniformly from the task's training box (or takes
    ``options={"goal": [...]}``, e.g. the evaluation goal in ``self.eval_goals``); the reward is
    the negative L2 distance of the goal coordinates to it (reference §2); an episode is
    truncated at ``episode_len`` steps and never terminates, as in the reference. ``info`` holds
    ``distance`` and ``is_success`` (distance below ``success_threshold`` at this step; the
    reference scores the last step of an episode). With ``images=True`` the observation's x, y
    are zeroed and the 5×5×3 top-down view is in it (the Images variant); the goals stay in the
    task's coordinates.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, env_name="ant_maze", render_mode=None, **settings):
        self._native = _native.Env(env_name, json.dumps(settings))
        self.spec_json = json.loads(self._native.spec_json())
        self.observation_space, self.action_space = spaces_of(self.spec_json)
        task = self.spec_json["task"]
        self.episode_len = self.spec_json["episode_len"]
        self.success_threshold = task["success_threshold"]
        self.eval_goals = [np.array(g, np.float32) for g in task["eval_goals"]]
        self.render_mode = render_mode
        self.env_name = env_name

    def _obs(self, o, ag, dg):
        return {"observation": o, "achieved_goal": ag, "desired_goal": dg}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is None and not hasattr(self, "_seeded"):
            # Unseeded: a seed from gymnasium's own generator, so that reset() differs per env.
            seed = int(self.np_random.integers(0, 2**63 - 1))
        goal = None if options is None else options.get("goal")
        o, ag, dg = self._native.reset(seed, None if goal is None else [float(v) for v in goal])
        self._seeded = True
        return self._obs(o, ag, dg), {"distance": float(np.linalg.norm(ag - dg))}

    def step(self, action):
        a = np.ascontiguousarray(action, dtype=np.float32).reshape(-1)
        o, ag, dg, reward, distance, truncated = self._native.step(a)
        info = {"distance": distance, "is_success": bool(distance < self.success_threshold)}
        return self._obs(o, ag, dg), float(reward), False, bool(truncated), info

    def compute_reward(self, achieved_goal, desired_goal, info):
        """The task reward for (batches of) goals, as gymnasium-robotics' GoalEnv has it."""
        d = np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)
        return -np.sqrt(d**2 + 1e-10)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        scene = json.loads(self._native.scene_json())
        return draw(scene) if scene is not None else np.zeros((64, 64, 3), np.uint8)


def draw(scene, px=4):
    """Top-down RGB image of a scene (walls grey, chasms dark, blocks brown, the agent blue)."""
    rects = scene["walls"] + scene["chasms"] + scene["blocks"]
    xs = [r[0] for r in rects] + [r[2] for r in rects] + [scene["agent"][0]]
    ys = [r[1] for r in rects] + [r[3] for r in rects] + [scene["agent"][1]]
    x0, x1, y0, y1 = min(xs), max(xs), min(ys), max(ys)
    w, h = int((x1 - x0) * px) + 1, int((y1 - y0) * px) + 1
    img = np.full((h, w, 3), 245, np.uint8)

    def fill(r, colour):
        c0, c1 = int((r[0] - x0) * px), int((r[2] - x0) * px)
        r0, r1 = int((y1 - r[3]) * px), int((y1 - r[1]) * px)  # +y up
        img[max(r0, 0) : max(r1, 0), max(c0, 0) : max(c1, 0)] = colour

    for r in scene["chasms"]:
        fill(r, (40, 40, 40))
    for r in scene["walls"]:
        fill(r, (140, 140, 155))
    for r in scene["blocks"]:
        fill(r, (150, 100, 50))
    ax, ay = scene["agent"]
    fill([ax - 0.5, ay - 0.5, ax + 0.5, ay + 0.5], (40, 90, 220))
    return img
