"""Env steps/s from Python: goalspace's gymnasium Ant Maze against gymnasium-robotics' MuJoCo
`AntMaze_UMaze-v5`, one env and a vector of 8 (goalspace's native `VectorEnv` against
gymnasium's `AsyncVectorEnv`, one process per env). Random actions, resets at each episode's end
(goalspace: 500 steps; gymnasium-robotics: its 700-step limit). gymnasium-robotics simulates 0.05 s
per step (5 × 0.01 s), the reference and goalspace 0.1 s (5 × 0.02 s): `*_equal` runs goalspace
at gymnasium's 5 × 0.01 s with one contact solve each, the same work per step. Not part of CI:

    python -m venv /tmp/gsvenv && /tmp/gsvenv/bin/pip install ./python gymnasium-robotics mujoco
    /tmp/gsvenv/bin/python benches/python_env_peer.py [--steps 20000] [--rounds 3]
"""

import argparse
import json
import time

import gymnasium as gym
import numpy as np

EQUAL = {"physics_dt": 0.01, "solver_iterations": 1}


def single(make, steps):
    env = make()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    lo, hi = env.action_space.low, env.action_space.high
    acts = rng.uniform(lo, hi, (steps, lo.shape[0])).astype(np.float32)
    t0 = time.perf_counter()
    for a in acts:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t0)


def vector(envs, steps):
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    lo, hi = envs.single_action_space.low, envs.single_action_space.high
    n = envs.num_envs
    t0 = time.perf_counter()
    for _ in range(steps // n):
        envs.step(rng.uniform(lo, hi, (n, lo.shape[0])).astype(np.float32))
    dt = time.perf_counter() - t0
    envs.close()
    return (steps // n) * n / dt


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    import gymnasium_robotics  # noqa: F401  (registers AntMaze_UMaze-v5)
    import goalspace

    gym.register_envs(gymnasium_robotics)
    for r in range(args.rounds):
        row = {
            "round": r + 1,
            "goalspace_1": single(lambda: gym.make("goalspace/AntMaze-v0"), args.steps),
            "mujoco_1": single(lambda: gym.make("AntMaze_UMaze-v5"), args.steps),
            "goalspace_8": vector(goalspace.VectorEnv("goalspace/AntMaze-v0", num_envs=8), args.steps),
            "mujoco_8": vector(
                gym.vector.AsyncVectorEnv([lambda: gym.make("AntMaze_UMaze-v5") for _ in range(8)]), args.steps
            ),
            # The same simulated time and solves per step as gymnasium-robotics (5 × 0.01 s, one
            # contact solve each) instead of the reference's 5 × 0.02 s.
            "goalspace_1_equal": single(lambda: gym.make("goalspace/AntMaze-v0", **EQUAL), args.steps),
            "goalspace_8_equal": vector(goalspace.VectorEnv("goalspace/AntMaze-v0", num_envs=8, **EQUAL), args.steps),
        }
        row["ratio_1"] = row["goalspace_1"] / row["mujoco_1"]
        row["ratio_8"] = row["goalspace_8"] / row["mujoco_8"]
        row["ratio_1_equal"] = row["goalspace_1_equal"] / row["mujoco_1"]
        row["ratio_8_equal"] = row["goalspace_8_equal"] / row["mujoco_8"]
        print(json.dumps({k: round(v, 2) if isinstance(v, float) else v for k, v in row.items()}), flush=True)


if __name__ == "__main__":
    main()
