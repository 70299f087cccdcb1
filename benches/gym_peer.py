"""Env steps/s of the MuJoCo peers: gymnasium-robotics' AntMaze_UMaze-v5 and
gymnasium's Ant-v5, random actions, one thread, resets when an episode ends, as
`goalspace bench-env` does. Not part of CI (needs `pip install gymnasium gymnasium-robotics mujoco`).

    python benches/gym_peer.py --steps 20000
"""
import argparse
import json
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np


def bench(env_id, steps, seed=0):
    if env_id.startswith("AntMaze"):
        import gymnasium_robotics

        gym.register_envs(gymnasium_robotics)
    env = gym.make(env_id)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    lo, hi = env.action_space.low, env.action_space.high
    acts = rng.uniform(lo, hi, size=(4096,) + lo.shape).astype(lo.dtype)

    def run(n):
        for i in range(n):
            _, _, term, trunc, _ = env.step(acts[i % 4096])
            if term or trunc:
                env.reset()

    run(200)
    t = time.perf_counter()
    run(steps)
    return steps / (time.perf_counter() - t)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=20000)
    args = ap.parse_args()
    out = []
    for env_id in ["AntMaze_UMaze-v5", "Ant-v5"]:
        sps = bench(env_id, args.steps)
        print(f"{env_id:<40} {sps:>9.0f} env steps/s", flush=True)
        out.append({"env": env_id, "env_steps_per_s": sps, "steps": args.steps})
    print(json.dumps(out))
