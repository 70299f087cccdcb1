"""goalspace's gymnasium envs and its native vector env (run by .ci/run after `pip install ./python`)."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import goalspace

IDS = sorted(goalspace.IDS)


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("images", [False, True])
def test_gymnasiums_own_checker_passes(env_id, images):
    env = gym.make(env_id, images=images, render_mode="rgb_array").unwrapped
    check_env(env, skip_render_check=False)
    obs, _ = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    spec = env.spec_json
    if images:
        # The Images variant: 75 view values, and x, y hidden from the agent.
        assert spec["images"] and spec["obs"]["dim"] >= 75
        assert obs["observation"][0] == 0.0 and obs["observation"][1] == 0.0
    else:
        assert not spec["images"]


def rollout(env, seed, steps, rng_seed=0):
    rng = np.random.default_rng(rng_seed)
    obs, _ = env.reset(seed=seed)
    out = [obs["observation"].copy()]
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(rng.uniform(env.action_space.low, env.action_space.high).astype(np.float32))
        out.append(np.concatenate([obs["observation"], [r]]).astype(np.float64))
        if term or trunc:
            obs, _ = env.reset()
    return out


@pytest.mark.parametrize("env_id", ["goalspace/PointMaze-v0", "goalspace/AntPush-v0"])
def test_a_seed_repeats_bit_for_bit(env_id):
    a = rollout(gym.make(env_id, episode_len=30), seed=7, steps=80)
    b = rollout(gym.make(env_id, episode_len=30), seed=7, steps=80)
    c = rollout(gym.make(env_id, episode_len=30), seed=8, steps=80)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))


def test_the_task_reward_and_success_follow_the_reference():
    env = gym.make("goalspace/AntMaze-v0").unwrapped
    obs, info = env.reset(seed=0, options={"goal": [16.0, 0.0]})
    assert np.allclose(obs["desired_goal"], [16.0, 0.0])
    obs, r, term, trunc, info = env.step(np.zeros(8, np.float32))
    d = np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"])
    assert abs(r + d) < 1e-3 and not term
    assert info["is_success"] == (d < 5.0)
    assert np.allclose(env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info), r, atol=1e-3)
    with pytest.raises(ValueError, match="goal"):
        env.reset(options={"goal": [1.0, 2.0, 3.0]})


def test_a_wrong_setting_is_named():
    with pytest.raises(ValueError, match="no_such_setting"):
        gym.make("goalspace/AntMaze-v0", no_such_setting=1)


def test_the_vector_env_equals_n_single_envs_step_for_step():
    n, steps, seed = 4, 25, 3
    envs = goalspace.VectorEnv("goalspace/PointMaze-v0", num_envs=n, threads=2, episode_len=7)
    singles = [gym.make("goalspace/PointMaze-v0", episode_len=7).unwrapped for _ in range(n)]
    obs, _ = envs.reset(seed=seed)
    for i, e in enumerate(singles):
        o, _ = e.reset(seed=seed + i)
        for k in o:
            assert np.array_equal(obs[k][i], o[k]), (k, i)
    rng = np.random.default_rng(0)
    ended = [False] * n
    for t in range(steps):
        acts = rng.uniform(envs.single_action_space.low, envs.single_action_space.high, (n, 2)).astype(np.float32)
        obs, rew, term, trunc, info = envs.step(acts)
        for i, e in enumerate(singles):
            if ended[i]:
                # Gymnasium's next-step autoreset: this step reset env i, its action unused.
                o, _ = e.reset()
                r, tr = 0.0, False
                assert info["autoreset"][i]
            else:
                o, r, _, tr, _ = e.step(acts[i])
            for k in o:
                assert np.array_equal(obs[k][i], o[k]), (t, i, k)
            assert rew[i] == np.float32(r) and trunc[i] == tr and not term[i]
            ended[i] = tr
    assert obs["observation"].shape == (n, 7)


def test_a_short_training_loop_runs():
    """A CleanRL-style loop without a deep-learning framework: random search on a linear
    policy over 3 000 steps of Point Maze, through the vector env."""
    envs = goalspace.VectorEnv("goalspace/PointMaze-v0", num_envs=4, episode_len=50)
    od, ad = envs.single_observation_space["observation"].shape[0], envs.single_action_space.shape[0]
    rng = np.random.default_rng(0)
    w = np.zeros((od + 2, ad), np.float32)
    obs, _ = envs.reset(seed=0)
    best = -np.inf
    for it in range(15):
        noise = rng.normal(0, 0.1, w.shape).astype(np.float32)
        total = 0.0
        for _ in range(50):
            x = np.concatenate([obs["observation"], obs["desired_goal"]], axis=1)
            a = np.clip(x @ (w + noise), envs.single_action_space.low, envs.single_action_space.high)
            obs, r, term, trunc, info = envs.step(a.astype(np.float32))
            assert np.all(np.isfinite(r)) and np.all(np.isfinite(obs["observation"]))
            total += float(r.sum())
        if total > best:
            best, w = total, w + noise
    assert np.isfinite(best)
