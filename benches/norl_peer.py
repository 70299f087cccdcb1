"""The norl representation update in PyTorch (CPU), same shapes and loss as goalspace's
`norl` (docs/reference.md §4; paper variant per Algorithm 1), to time against
`goalspace bench --representation norl [--repr-set variant=paper]`. Not part of CI.

    python benches/norl_peer.py --obs 30 --act 8 --threads 1 [--variant paper]

f = obs → 100 → 100 → 2, φ = [c·A actions, obs] → 400 → 300 → 2, D = τ Σ Huber_κ (τ 2, κ 0.1),
batch 100, c = 10, Adam 1e-4. reference: one sampled horizon per element, 1024-entry FIFO
memory for the log-partition, the previous element's target as negative. paper: every horizon
weighted by w_k γ^(k−1)/W̄, the log-partition over one state of every other segment and the
batch's targets (`--no-partition-targets`: the other segments' states only).
"""
import argparse
import json
import math
import time

import torch


def huber_d(z, tau=2.0, kappa=0.1):
    a = z.abs()
    h = torch.where(a <= kappa, 0.5 * z * z / kappa, a - 0.5 * kappa)
    return tau * h.sum(-1)


def mlp(inp, hidden, out):
    layers, d = [], inp
    for h in hidden:
        layers += [torch.nn.Linear(d, h), torch.nn.ReLU()]
        d = h
    layers.append(torch.nn.Linear(d, out))
    return torch.nn.Sequential(*layers)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--obs", type=int, default=30)
    ap.add_argument("--act", type=int, default=8)
    ap.add_argument("--c", type=int, default=10)
    ap.add_argument("--batch", type=int, default=100)
    ap.add_argument("--updates", type=int, default=500)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--variant", choices=["reference", "paper"], default="reference")
    ap.add_argument("--no-partition-targets", dest="partition_targets", action="store_false",
                    help="paper: the log-partition over the other segments' states only (eq. 15 literally)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    B, c, od, ad = args.batch, args.c, args.obs, args.act
    f = mlp(od, [100, 100], 2)
    phi = mlp(c * ad + od, [400, 300], 2)
    opt = torch.optim.Adam(list(f.parameters()) + list(phi.parameters()), lr=1e-4)
    memory = torch.zeros(1024, 2)
    g = 0.99
    w = torch.tensor([g ** (k - 1) * (1 / (1 - g) if k == c else 1.0) for k in range(1, c + 1)])
    p = w / w.sum()
    # A replay's worth of segments to draw batches from.
    N = 2000
    states = torch.randn(N, c + 1, od)
    actions = torch.randn(N, c * ad)

    def update():
        nonlocal memory
        idx = torch.randint(0, N, (B,))
        st, ac = states[idx], actions[idx]
        s0 = st[:, 0]
        psi = f(s0) + phi(torch.cat([ac, s0], 1))
        if args.variant == "reference":
            k = torch.multinomial(p, B, replacement=True) + 1
            e2 = f(st[torch.arange(B), k])
            memory = torch.cat([memory[B:], e2.detach()], 0)
            logz = torch.logsumexp(-huber_d(psi[:, None] - memory[None]), 1) - math.log(1024)
            close = huber_d(psi - e2).mean()
            far = torch.exp(-huber_d(psi[1:] - e2[:-1]) - logz[1:].detach()).mean()
        else:
            tg = f(st[:, 1:].reshape(B * c, od)).reshape(B, c, 2)
            close = (huber_d(psi[:, None] - tg) * p[None]).sum(1).mean()
            kn = torch.randint(0, c + 1, (B,))
            neg = f(st[torch.arange(B), kn])
            dn = -huber_d(psi[:, None] - neg[None])
            dn = dn.masked_fill(torch.eye(B, dtype=torch.bool), float("-inf"))
            if args.partition_targets:
                # S̃ also holds the batch's targets (goalspace's default `partition_targets`).
                dt = -huber_d(psi[:, None] - tg[:, -1][None])
                logz = torch.logsumexp(torch.cat([dt, dn], 1), 1) - math.log(2 * B - 1)
            else:
                logz = torch.logsumexp(dn, 1) - math.log(B - 1)
            far = torch.exp(-huber_d(psi - neg.roll(-1, 0)) - logz.detach()).mean()
        loss = close + far
        opt.zero_grad()
        loss.backward()
        opt.step()
        return loss.item()

    for _ in range(30):
        update()
    t = time.perf_counter()
    for _ in range(args.updates):
        update()
    us = (time.perf_counter() - t) / args.updates * 1e6
    print(json.dumps({"peer": "torch", "torch": torch.__version__, "variant": args.variant,
                      "threads": args.threads, "partition_targets": args.partition_targets, "obs": od, "act": ad, "norl_update_us": us}))


if __name__ == "__main__":
    main()
