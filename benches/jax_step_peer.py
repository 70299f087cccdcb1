"""JAX peer of `goalspace bench --env ant_maze --representation norl`, update workload only, with
every update compiled by `jax.jit`: per agent step, the 1-row low-level action, one low-level TD3
update (the reference's critic: the action at the input and after the first layer, reference §3.2),
one norl update (reference variant: the memory partition, sampled horizons, Huber D with τ 2,
κ 0.1) and a tenth of a meta TD3 update with HIRO relabelling (10 candidates × c = 10 states ×
batch 100 rows through the low actor). Ant shapes: obs 30, action 8 (±30), goal 2, task goal 2;
hidden 300-300; f 100-100, φ 400-300; Adam (lr 1e-4 actors and f/φ, 1e-3 critics), Polyak 0.005
and the delayed actor every second update. The same workload as benches/torch_step_peer.py.
There is no env here: compare with goalspace's step less its env step. Not part of CI:

    python -m venv /tmp/jaxvenv && /tmp/jaxvenv/bin/pip install "jax[cpu]"
    /tmp/jaxvenv/bin/python benches/jax_step_peer.py --threads 1|2 [--steps 1000]

`--threads N` pins the process to N cores (`sched_setaffinity`); with 1, XLA's Eigen pool is off too
(`--xla_cpu_multi_thread_eigen=false`).
"""
import argparse
import json
import math
import os
import sys
import time


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    if args.threads == 1:
        os.environ["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false"
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    if args.threads == 1:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    else:
        os.sched_setaffinity(0, set(sorted(os.sched_getaffinity(0))[: args.threads]))
    import jax
    import jax.numpy as jnp

    OBS, ACT, GOAL, TASK, C, K, B, H = 30, 8, 2, 2, 10, 10, 100, 300
    N, M, MEM = 20000, 2000, 1024

    def linear(key, inp, out, last):
        bound = 0.003 if last else 1.0 / math.sqrt(inp)
        return {"w": jax.random.uniform(key, (inp, out), minval=-bound, maxval=bound), "b": jnp.zeros(out)}

    def actor_init(key, inp, out):
        k = jax.random.split(key, 3)
        return [linear(k[0], inp, H, False), linear(k[1], H, H, False), linear(k[2], H, out, True)]

    def actor(p, x, half):
        h = jax.nn.relu(x @ p[0]["w"] + p[0]["b"])
        h = jax.nn.relu(h @ p[1]["w"] + p[1]["b"])
        return half * jnp.tanh(h @ p[2]["w"] + p[2]["b"])

    def critic_init(key, inp, act):
        k = jax.random.split(key, 3)
        return [linear(k[0], inp + act, H, False), linear(k[1], H + act, H, False), linear(k[2], H, 1, True)]

    def critic(p, x, a):
        h = jax.nn.relu(jnp.concatenate([x, a], 1) @ p[0]["w"] + p[0]["b"])
        h = jax.nn.relu(jnp.concatenate([h, a], 1) @ p[1]["w"] + p[1]["b"])
        return (h @ p[2]["w"] + p[2]["b"])[:, 0]

    def mlp_init(key, inp, hidden, out):
        dims = [inp] + hidden + [out]
        k = jax.random.split(key, len(dims) - 1)
        return [linear(k[i], dims[i], dims[i + 1], i == len(dims) - 2) for i in range(len(dims) - 1)]

    def mlp(p, x):
        for layer in p[:-1]:
            x = jax.nn.relu(x @ layer["w"] + layer["b"])
        return x @ p[-1]["w"] + p[-1]["b"]

    def adam_init(p):
        z = jax.tree_util.tree_map(jnp.zeros_like, p)
        return {"m": z, "v": z, "t": jnp.zeros((), jnp.int32)}

    def adam(p, g, s, lr):
        t = s["t"] + 1
        m = jax.tree_util.tree_map(lambda m, g: 0.9 * m + 0.1 * g, s["m"], g)
        v = jax.tree_util.tree_map(lambda v, g: 0.999 * v + 0.001 * g * g, s["v"], g)
        c1, c2 = 1 - 0.9**t, 1 - 0.999**t
        p = jax.tree_util.tree_map(lambda p, m, v: p - lr * (m / c1) / (jnp.sqrt(v / c2) + 1e-8), p, m, v)
        return p, {"m": m, "v": v, "t": t}

    def huber(x, d=1.0):
        a = jnp.abs(x)
        return jnp.where(a <= d, 0.5 * x * x, d * (a - 0.5 * d))

    def td3_init(key, inp, act):
        k = jax.random.split(key, 3)
        a, c1, c2 = actor_init(k[0], inp, act), critic_init(k[1], inp, act), critic_init(k[2], inp, act)
        return {
            "actor": a, "actor_t": a, "c1": c1, "c2": c2, "c1_t": c1, "c2_t": c2,
            "opt_a": adam_init(a), "opt_c": adam_init((c1, c2)), "calls": jnp.zeros((), jnp.int32),
        }

    def td3_update(st, key, x, a, r, x2, half):
        noise = jnp.clip(0.2 * half * jax.random.normal(key, a.shape), -0.5 * half, 0.5 * half)
        a2 = jnp.clip(actor(st["actor_t"], x2, half) + noise, -half, half)
        y = r + 0.99 * jnp.minimum(critic(st["c1_t"], x2, a2), critic(st["c2_t"], x2, a2))
        y = jax.lax.stop_gradient(y)

        def critic_loss(cs):
            return huber(critic(cs[0], x, a) - y).mean() + huber(critic(cs[1], x, a) - y).mean()

        gc = jax.grad(critic_loss)((st["c1"], st["c2"]))
        (c1, c2), opt_c = adam((st["c1"], st["c2"]), gc, st["opt_c"], 1e-3)
        # The delayed actor (every second update) and the Polyak averaging with it.
        scale = jnp.where(st["calls"] % 2 == 0, 1.0, 0.0)

        def actor_loss(ap):
            return -scale * critic(c1, x, actor(ap, x, half)).mean()

        ga = jax.grad(actor_loss)(st["actor"])
        act_p, opt_a = adam(st["actor"], ga, st["opt_a"], 1e-4)
        tau = jnp.where(st["calls"] % 2 == 0, 0.005, 0.0)
        soft = lambda t, s: jax.tree_util.tree_map(lambda t, s: (1 - tau) * t + tau * s, t, s)
        return {
            "actor": act_p, "actor_t": soft(st["actor_t"], act_p), "c1": c1, "c2": c2,
            "c1_t": soft(st["c1_t"], c1), "c2_t": soft(st["c2_t"], c2),
            "opt_a": opt_a, "opt_c": opt_c, "calls": st["calls"] + 1,
        }

    def huber_d(z, tau=2.0, kappa=0.1):
        a = jnp.abs(z)
        return tau * jnp.where(a <= kappa, 0.5 * z * z / kappa, a - 0.5 * kappa).sum(-1)

    key = jax.random.PRNGKey(0)
    ks = jax.random.split(key, 12)
    low, meta = td3_init(ks[0], OBS + GOAL, ACT), td3_init(ks[1], OBS + TASK, GOAL)
    repr_p = (mlp_init(ks[2], OBS, [100, 100], GOAL), mlp_init(ks[3], C * ACT + OBS, [400, 300], GOAL))
    repr_opt = adam_init(repr_p)
    memory = jnp.zeros((MEM, GOAL))
    w = jnp.array([0.99 ** (k - 1) * (100.0 if k == C else 1.0) for k in range(1, C + 1)])
    logp = jnp.log(w / w.sum())
    data = {
        "low_s": jax.random.normal(ks[4], (N, OBS)), "low_s2": jax.random.normal(ks[5], (N, OBS)),
        "low_a": 30 * (jax.random.uniform(ks[6], (N, ACT)) - 0.5),
        "low_g": jax.random.normal(ks[7], (N, GOAL)), "low_g2": jax.random.normal(ks[8], (N, GOAL)),
        "m_states": jax.random.normal(ks[9], (M, C + 1, OBS)),
        "m_actions": 30 * (jax.random.uniform(ks[10], (M, C, ACT)) - 0.5),
        "m_goal": jax.random.normal(ks[11], (M, GOAL)),
        "m_r": jnp.zeros(M), "m_G": jnp.zeros((M, TASK)),
    }

    @jax.jit
    def act(low, obs_goal, key):
        return jnp.clip(actor(low["actor"], obs_goal, 30.0)[0] + jax.random.normal(key, (ACT,)), -30, 30)

    @jax.jit
    def low_update(low, f, key):
        k1, k2 = jax.random.split(key)
        i = jax.random.randint(k1, (B,), 0, N)
        s, s2, g = data["low_s"][i], data["low_s2"][i], data["low_g"][i]
        fs, fs2 = mlp(f, s), mlp(f, s2)
        r = -jnp.sqrt(((fs + g - fs2) ** 2).sum(1) + 1e-10)
        return td3_update(low, k2, jnp.concatenate([s, g], 1), data["low_a"][i], r,
                          jnp.concatenate([s2, data["low_g2"][i]], 1), 30.0)

    @jax.jit
    def norl_update(repr_p, repr_opt, memory, key):
        k1, k2 = jax.random.split(key)
        i = jax.random.randint(k1, (B,), 0, M)
        st, ac = data["m_states"][i], data["m_actions"][i].reshape(B, C * ACT)
        s0 = st[:, 0]
        k = jax.random.categorical(k2, logp, shape=(B,)) + 1
        e2_rows = st[jnp.arange(B), k]

        def loss_fn(rp):
            f, phi = rp
            psi = mlp(f, s0) + mlp(phi, jnp.concatenate([ac, s0], 1))
            e2 = mlp(f, e2_rows)
            logz = jax.nn.logsumexp(-huber_d(psi[:, None] - memory[None]), 1) - math.log(MEM)
            attract = huber_d(psi - e2).mean()
            repel = jnp.exp(-huber_d(psi[1:] - e2[:-1]) - jax.lax.stop_gradient(logz[1:])).mean()
            return attract + repel, e2

        (_, e2), g = jax.value_and_grad(loss_fn, has_aux=True)(repr_p)
        repr_p, repr_opt = adam(repr_p, g, repr_opt, 1e-4)
        memory = jnp.concatenate([memory[B:], jax.lax.stop_gradient(e2)], 0)
        return repr_p, repr_opt, memory

    @jax.jit
    def meta_update(meta, low, f, key):
        k1, k2, k3 = jax.random.split(key, 3)
        i = jax.random.randint(k1, (B,), 0, M)
        states, actions = data["m_states"][i, :C], data["m_actions"][i]
        fs = mlp(f, states.reshape(B * C, OBS)).reshape(B, C, GOAL)
        fe = mlp(f, data["m_states"][i, C])
        delta = fe - fs[:, 0]
        cands = jnp.concatenate(
            [data["m_goal"][i][:, None], delta[:, None], delta[:, None] + 5.0 * jax.random.normal(k2, (B, K - 2, GOAL))], 1
        )
        cands = jnp.clip(cands, -10, 10)
        g = cands[:, :, None, :] + (fs[:, None, :1] - fs[:, None])
        x = jnp.concatenate([jnp.broadcast_to(states[:, None], (B, K, C, OBS)), g], 3).reshape(B * K * C, OBS + GOAL)
        pred = actor(low["actor"], x, 30.0).reshape(B, K, C, ACT)
        score = -(((actions[:, None] - pred) / 30.0) ** 2).sum((2, 3))
        goal = cands[jnp.arange(B), score.argmax(1)]
        s, e = data["m_states"][i, 0], data["m_states"][i, C]
        G = data["m_G"][i]
        return td3_update(meta, k3, jnp.concatenate([s, G], 1), goal, data["m_r"][i], jnp.concatenate([e, G], 1), 10.0)

    obs_goal = jnp.zeros((1, OBS + GOAL))
    state = {"low": low, "meta": meta, "repr": repr_p, "opt": repr_opt, "mem": memory, "key": jax.random.PRNGKey(1)}

    def agent_step(t, st):
        key, ka, kl, kr, km = jax.random.split(st["key"], 5)
        # The action goes to the env as host floats, as an agent's does every step.
        act(st["low"], obs_goal, ka).block_until_ready().tolist()
        st["low"] = low_update(st["low"], st["repr"][0], kl)
        st["repr"], st["opt"], st["mem"] = norl_update(st["repr"], st["opt"], st["mem"], kr)
        if t % 10 == 0:
            st["meta"] = meta_update(st["meta"], st["low"], st["repr"][0], km)
        st["key"] = key
        return st

    for t in range(100):  # compile and warm up
        state = agent_step(t, state)
    jax.block_until_ready(state)
    t0 = time.perf_counter()
    for t in range(args.steps):
        state = agent_step(t, state)
    jax.block_until_ready(state)
    full = time.perf_counter() - t0

    def timed(fn, n):
        out = fn()
        jax.block_until_ready(out)
        t0 = time.perf_counter()
        for _ in range(n):
            out = fn()
        jax.block_until_ready(out)
        return (time.perf_counter() - t0) / n * 1e6

    k = jax.random.PRNGKey(2)
    parts = {
        "low_update_us": timed(lambda: low_update(state["low"], state["repr"][0], k), 300),
        "norl_update_us": timed(lambda: norl_update(state["repr"], state["opt"], state["mem"], k), 300),
        "meta_update_us": timed(lambda: meta_update(state["meta"], state["low"], state["repr"][0], k), 50),
    }
    out = {
        "peer": f"jax {jax.__version__} (jit)", "threads": args.threads, "python": sys.version.split()[0],
        "update_steps_per_s": args.steps / full, "update_us_per_step": full / args.steps * 1e6, **parts,
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
