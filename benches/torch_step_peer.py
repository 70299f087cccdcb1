"""PyTorch peer of `goalspace bench --env ant_maze --representation norl`, update workload only:
per agent step, the 1-row low-level action, one low-level TD3 update, one norl update (reference
variant) and a tenth of a meta TD3 update with HIRO relabelling (10 candidates × c = 10 states ×
batch 100 rows through the low actor). Ant shapes: obs 30, action 8 (±30 as the reference's
ant), goal 2, task goal 2; hidden 300-300; f 100-100, φ 400-300. There is no env here: compare
with goalspace's step less its env step. `--autocast` runs every forward pass under
torch.autocast("cpu", torch.bfloat16). Not part of CI (torch is a 5–6 GB venv):

    python benches/torch_step_peer.py --threads 1|2 [--autocast] [--steps 1000]
"""
import argparse
import contextlib
import json
import math
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

OBS, ACT, GOAL, TASK, C, K, B, H = 30, 8, 2, 2, 10, 10, 100, 300


def linear(inp, out, last):
    layer = nn.Linear(inp, out)
    bound = 0.003 if last else 1.0 / math.sqrt(inp)
    nn.init.uniform_(layer.weight, -bound, bound)
    nn.init.zeros_(layer.bias)
    return layer


class Actor(nn.Module):
    def __init__(self, inp, out, half):
        super().__init__()
        self.l1, self.l2, self.l3 = linear(inp, H, False), linear(H, H, False), linear(H, out, True)
        self.half = half

    def forward(self, x):
        return self.half * torch.tanh(self.l3(F.relu(self.l2(F.relu(self.l1(x))))))


class Critic(nn.Module):
    """The reference's critic (reference §3.2): the action at the input and after the first layer."""

    def __init__(self, inp, act):
        super().__init__()
        self.l1, self.l2, self.l3 = linear(inp + act, H, False), linear(H + act, H, False), linear(H, 1, True)

    def forward(self, x, a):
        h = F.relu(self.l1(torch.cat([x, a], 1)))
        return self.l3(F.relu(self.l2(torch.cat([h, a], 1)))).squeeze(1)


class TD3:
    def __init__(self, inp, act, half, cast):
        self.cast = cast
        self.actor, self.actor_t = Actor(inp, act, half), Actor(inp, act, half)
        self.c1, self.c2, self.c1_t, self.c2_t = (Critic(inp, act) for _ in range(4))
        for t, s in [(self.actor_t, self.actor), (self.c1_t, self.c1), (self.c2_t, self.c2)]:
            t.load_state_dict(s.state_dict())
        self.opt_a = torch.optim.Adam(self.actor.parameters(), lr=1e-4)
        self.opt_c = torch.optim.Adam(list(self.c1.parameters()) + list(self.c2.parameters()), lr=1e-3)
        self.calls = 0

    def update(self, x, a, r, x2):
        with torch.no_grad(), self.cast():
            a2 = self.actor_t(x2) + (0.2 * torch.randn_like(a)).clamp(-0.5, 0.5)
            y = (r + 0.99 * torch.min(self.c1_t(x2, a2), self.c2_t(x2, a2))).float()
        with self.cast():
            q = torch.cat([self.c1(x, a), self.c2(x, a)]).float()
        loss = F.huber_loss(q, torch.cat([y, y]))
        self.opt_c.zero_grad()
        loss.backward()
        self.opt_c.step()
        scale = 1.0 if self.calls % 2 == 0 else 0.0
        with self.cast():
            actor_loss = -scale * self.c1(x, self.actor(x)).float().mean()
        self.opt_a.zero_grad()
        actor_loss.backward()
        self.opt_a.step()
        if self.calls % 2 == 0:
            with torch.no_grad():
                for t, s in [(self.actor_t, self.actor), (self.c1_t, self.c1), (self.c2_t, self.c2)]:
                    for pt, ps in zip(t.parameters(), s.parameters()):
                        pt.mul_(0.995).add_(ps, alpha=0.005)
        self.calls += 1


def huber_d(z, tau=2.0, kappa=0.1):
    a = z.abs()
    return tau * torch.where(a <= kappa, 0.5 * z * z / kappa, a - 0.5 * kappa).sum(-1)


def mlp(inp, hidden, out):
    layers, d = [], inp
    for h in hidden:
        layers += [linear(d, h, False), nn.ReLU()]
        d = h
    return nn.Sequential(*layers, linear(d, out, True))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--autocast", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    cast = (lambda: torch.autocast("cpu", dtype=torch.bfloat16)) if args.autocast else contextlib.nullcontext
    low = TD3(OBS + GOAL, ACT, 30.0, cast)
    meta = TD3(OBS + TASK, GOAL, 10.0, cast)
    f, phi = mlp(OBS, [100, 100], GOAL), mlp(C * ACT + OBS, [400, 300], GOAL)
    opt_r = torch.optim.Adam(list(f.parameters()) + list(phi.parameters()), lr=1e-4)
    memory = torch.zeros(1024, GOAL)
    w = torch.tensor([0.99 ** (k - 1) * (100.0 if k == C else 1.0) for k in range(1, C + 1)])
    p = w / w.sum()
    N, M = 20000, 2000
    low_s, low_s2, low_a = torch.randn(N, OBS), torch.randn(N, OBS), 30 * (torch.rand(N, ACT) - 0.5)
    low_g, low_g2 = torch.randn(N, GOAL), torch.randn(N, GOAL)
    m_states, m_actions = torch.randn(M, C + 1, OBS), 30 * (torch.rand(M, C, ACT) - 0.5)
    m_goal, m_r, m_G = torch.randn(M, GOAL), torch.randn(M), torch.randn(M, TASK)

    def encode(x):
        with torch.no_grad(), cast():
            return f(x).float()

    def low_update():
        i = torch.randint(0, N, (B,))
        s, s2, g = low_s[i], low_s2[i], low_g[i]
        fs, fs2 = encode(s), encode(s2)
        r = -torch.sqrt(((fs + g - fs2) ** 2).sum(1) + 1e-10)
        low.update(torch.cat([s, g], 1), low_a[i], r, torch.cat([s2, low_g2[i]], 1))

    def norl_update():
        nonlocal memory
        i = torch.randint(0, M, (B,))
        st, ac = m_states[i], m_actions[i].reshape(B, C * ACT)
        s0 = st[:, 0]
        k = torch.multinomial(p, B, replacement=True) + 1
        with cast():
            psi = (f(s0) + phi(torch.cat([ac, s0], 1))).float()
            e2 = f(st[torch.arange(B), k]).float()
        memory = torch.cat([memory[B:], e2.detach()], 0)
        logz = torch.logsumexp(-huber_d(psi[:, None] - memory[None]), 1) - math.log(1024)
        loss = huber_d(psi - e2).mean() + torch.exp(-huber_d(psi[1:] - e2[:-1]) - logz[1:].detach()).mean()
        opt_r.zero_grad()
        loss.backward()
        opt_r.step()

    def relabel(i):
        states, actions = m_states[i, :C], m_actions[i]
        fs = encode(states.reshape(B * C, OBS)).reshape(B, C, GOAL)
        fe = encode(m_states[i, C])
        delta = fe - fs[:, 0]
        cands = torch.cat([m_goal[i][:, None], delta[:, None], delta[:, None] + 5.0 * torch.randn(B, K - 2, GOAL)], 1)
        cands = cands.clamp(-10, 10)
        g = cands[:, :, None, :] + (fs[:, None, :1] - fs[:, None])
        x = torch.cat([states[:, None].expand(B, K, C, OBS), g], 3).reshape(B * K * C, OBS + GOAL)
        with torch.no_grad(), cast():
            pred = low.actor(x).float().reshape(B, K, C, ACT)
        score = -(((actions[:, None] - pred) / 30.0) ** 2).sum((2, 3))
        return cands[torch.arange(B), score.argmax(1)]

    def meta_update():
        i = torch.randint(0, M, (B,))
        g = relabel(i)
        s, e = m_states[i, 0], m_states[i, C]
        meta.update(torch.cat([s, m_G[i]], 1), g, m_r[i], torch.cat([e, m_G[i]], 1))

    obs_goal = torch.zeros(1, OBS + GOAL)

    def agent_step(t):
        with torch.no_grad(), cast():
            (low.actor(obs_goal)[0].float() + torch.randn(ACT)).clamp(-30, 30).tolist()
        low_update()
        norl_update()
        if t % 10 == 0:
            meta_update()

    for t in range(100):
        agent_step(t)
    t0 = time.perf_counter()
    for t in range(args.steps):
        agent_step(t)
    full = time.perf_counter() - t0
    parts = {}
    for name, fn, n in [("low_update_us", low_update, 300), ("norl_update_us", norl_update, 300), ("meta_update_us", meta_update, 50)]:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        parts[name] = (time.perf_counter() - t0) / n * 1e6
    out = {"peer": f"pytorch {torch.__version__}", "threads": torch.get_num_threads(), "autocast_bf16": args.autocast,
           "update_steps_per_s": args.steps / full, "update_us_per_step": full / args.steps * 1e6, **parts}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
