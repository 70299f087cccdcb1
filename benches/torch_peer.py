"""PyTorch peer of `goalspace bench`: the same per-step update schedule on the CPU.

Point Maze dims (obs 7, action 2, goal 2, task goal 2), hidden 300-300, batch 100, c = 10,
10 relabelling candidates. One agent step = act (1-row low-level actor) + a point-maze env step
+ one low-level TD3 update + 1/10 of a meta TD3 update with HIRO relabelling, exactly the work
`goalspace bench` times. Replay is pre-filled with random data (the numbers do not matter for
speed). Usage:  python benches/torch_peer.py [--steps 1000] [--threads N] [--json]
"""

import argparse
import json
import math
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

OBS, ACT, GOAL, TASK, C, K, B, H = 7, 2, 2, 2, 10, 10, 100, 300
ACT_LO = torch.tensor([-1.0, -0.25])
ACT_HI = torch.tensor([1.0, 0.25])
CRITIC_ACTION = "input_and_hidden"


def init_linear(layer, out):
    bound = 0.003 if out else 1.0 / math.sqrt(layer.in_features)
    nn.init.uniform_(layer.weight, -bound, bound)
    nn.init.zeros_(layer.bias)
    return layer


class Actor(nn.Module):
    def __init__(self, inp, out, lo, hi):
        super().__init__()
        self.l1 = init_linear(nn.Linear(inp, H), False)
        self.l2 = init_linear(nn.Linear(H, H), False)
        self.l3 = init_linear(nn.Linear(H, out), True)
        self.register_buffer("mid", (lo + hi) / 2)
        self.register_buffer("halfrange", (hi - lo) / 2)

    def forward(self, x):
        return self.mid + self.halfrange * torch.tanh(self.l3(F.relu(self.l2(F.relu(self.l1(x))))))


class Critic(nn.Module):
    """The reference's TD3 critic (reference §3.2): [s, g, a] in, a again after the first layer;
    `--critic-action hidden` leaves a out of the input (goalspace's `critic_action = "hidden"`)."""

    def __init__(self, inp, act):
        super().__init__()
        self.a_in = CRITIC_ACTION == "input_and_hidden"
        self.l1 = init_linear(nn.Linear(inp + (act if self.a_in else 0), H), False)
        self.l2 = init_linear(nn.Linear(H + act, H), False)
        self.l3 = init_linear(nn.Linear(H, 1), True)

    def forward(self, x, a):
        h = F.relu(self.l1(torch.cat([x, a], 1) if self.a_in else x))
        return self.l3(F.relu(self.l2(torch.cat([h, a], 1)))).squeeze(1)


class TD3:
    def __init__(self, inp, act, lo, hi):
        self.actor, self.actor_t = Actor(inp, act, lo, hi), Actor(inp, act, lo, hi)
        self.c1, self.c2 = Critic(inp, act), Critic(inp, act)
        self.c1_t, self.c2_t = Critic(inp, act), Critic(inp, act)
        for t, s in [(self.actor_t, self.actor), (self.c1_t, self.c1), (self.c2_t, self.c2)]:
            t.load_state_dict(s.state_dict())
        self.opt_a = torch.optim.Adam(self.actor.parameters(), lr=1e-4)
        self.opt_c = torch.optim.Adam(list(self.c1.parameters()) + list(self.c2.parameters()), lr=1e-3)
        self.calls = 0

    def update(self, x, a, r, x2):
        with torch.no_grad():
            a2 = self.actor_t(x2) + (0.2 * torch.randn_like(a)).clamp(-0.5, 0.5)
            y = r + 0.99 * torch.min(self.c1_t(x2, a2), self.c2_t(x2, a2))
        loss = F.huber_loss(torch.cat([self.c1(x, a), self.c2(x, a)]), torch.cat([y, y]))
        self.opt_c.zero_grad()
        loss.backward()
        self.opt_c.step()
        scale = 1.0 if self.calls % 2 == 0 else 0.0
        actor_loss = -scale * self.c1(x, self.actor(x)).mean()
        self.opt_a.zero_grad()
        actor_loss.backward()
        self.opt_a.step()
        if self.calls % 2 == 0:
            with torch.no_grad():
                for t, s in [(self.actor_t, self.actor), (self.c1_t, self.c1), (self.c2_t, self.c2)]:
                    for pt, ps in zip(t.parameters(), s.parameters()):
                        pt.mul_(0.995).add_(ps, alpha=0.005)
        self.calls += 1


def point_step(state, a):
    x, y, th = state
    a0 = max(-1.0, min(1.0, a[0])) * 0.2
    th += max(-0.25, min(0.25, a[1]))
    return (x + math.cos(th) * a0, y + math.sin(th) * a0, th)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--critic-action", choices=["input_and_hidden", "hidden"], default="input_and_hidden")
    args = ap.parse_args()
    global CRITIC_ACTION
    CRITIC_ACTION = args.critic_action
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    low = TD3(OBS + GOAL, ACT, ACT_LO, ACT_HI)
    glo, ghi = torch.full((GOAL,), -10.0), torch.full((GOAL,), 10.0)
    meta = TD3(OBS + TASK, GOAL, glo, ghi)
    N = 20000
    low_s, low_a, low_s2 = torch.randn(N, OBS), torch.rand(N, ACT) - 0.5, torch.randn(N, OBS)
    low_g, low_g2 = torch.randn(N, GOAL), torch.randn(N, GOAL)
    M = 2000
    m_start, m_end, m_goal = torch.randn(M, OBS), torch.randn(M, OBS), torch.randn(M, GOAL)
    m_states, m_actions = torch.randn(M, C, OBS), torch.rand(M, C, ACT) - 0.5
    m_r, m_G = torch.randn(M), torch.randn(M, TASK)
    half2 = ((ACT_HI - ACT_LO) / 2) ** 2

    def low_update():
        i = torch.randint(0, N, (B,))
        s, s2, g = low_s[i], low_s2[i], low_g[i]
        r = -torch.sqrt(((s[:, :2] + g - s2[:, :2]) ** 2).sum(1) + 1e-10)
        low.update(torch.cat([s, g], 1), low_a[i], r, torch.cat([s2, low_g2[i]], 1))

    def relabel(i):
        with torch.no_grad():
            states, actions = m_states[i], m_actions[i]
            f0 = states[:, 0, :2]
            delta = m_end[i][:, :2] - f0
            cands = torch.cat(
                [m_goal[i][:, None], delta[:, None], delta[:, None] + 5.0 * torch.randn(B, K - 2, GOAL)], 1
            ).clamp(-10, 10)
            g = cands[:, :, None, :] + (f0[:, None, None, :] - states[:, None, :, :2])
            x = torch.cat([states[:, None].expand(B, K, C, OBS), g], 3).reshape(B * K * C, OBS + GOAL)
            pred = low.actor(x).reshape(B, K, C, ACT)
            score = -(((actions[:, None] - pred) ** 2) / half2).sum((2, 3))
            return cands[torch.arange(B), score.argmax(1)]

    def meta_update():
        i = torch.randint(0, M, (B,))
        g = relabel(i)
        meta.update(torch.cat([m_start[i], m_G[i]], 1), g, m_r[i], torch.cat([m_end[i], m_G[i]], 1))

    state = (0.0, 0.0, 0.0)
    obs_goal = torch.zeros(1, OBS + GOAL)

    def agent_step(t):
        nonlocal state
        with torch.no_grad():
            a = (low.actor(obs_goal)[0] + torch.randn(ACT)).clamp(ACT_LO, ACT_HI).tolist()
        state = point_step(state, a)
        low_update()
        if t % 10 == 0:
            meta_update()

    for t in range(100):
        agent_step(t)
    t0 = time.perf_counter()
    for t in range(args.steps):
        agent_step(t)
    full = time.perf_counter() - t0
    parts = {}
    for name, fn, n in [("low_update_us", low_update, 300), ("meta_update_us", meta_update, 50)]:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        parts[name] = (time.perf_counter() - t0) / n * 1e6
    out = {
        "peer": f"pytorch {torch.__version__}",
        "threads": torch.get_num_threads(),
        "agent_steps_per_s": args.steps / full,
        **parts,
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(f"pytorch {torch.__version__} CPU, {out['threads']} threads: {out['agent_steps_per_s']:.1f} agent steps/s")
        print(f"  low-level TD3 update       {parts['low_update_us']:10.1f} µs")
        print(f"  meta update + relabelling  {parts['meta_update_us']:10.1f} µs")


if __name__ == "__main__":
    main()
