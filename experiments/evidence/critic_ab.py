"""The critic A/B of issue 13 as markdown tables: HIRO + xy on ant_maze, seed 0, with the old
critic (a after the first layer only; experiments/evidence/ant_maze_xy_seed0_*.csv) against the
reference critic ([s, g, a] in, a again; the campaign's run). Python's standard library only.

    python3 experiments/evidence/critic_ab.py OLD_DIR_OR_PREFIX NEW_RUN_DIR [--window 50000]

OLD is a prefix such that OLD_metrics.csv and OLD_eval.csv exist, or a run directory.
"""
import csv
import sys
from collections import defaultdict


def tables(src):
    import os

    if os.path.isdir(src):
        return os.path.join(src, "metrics.csv"), os.path.join(src, "eval.csv")
    return src + "_metrics.csv", src + "_eval.csv"


def windows(metrics_csv, window):
    """Per window of `window` steps: mean subgoal initial and final distance over its log rows."""
    acc = defaultdict(lambda: [0.0, 0.0, 0])
    with open(metrics_csv) as f:
        for row in csv.DictReader(f):
            ini, fin = row.get("low/subgoal_initial_distance"), row.get("low/subgoal_final_distance")
            if not ini or not fin:
                continue
            w = (int(row["step"]) - 1) // window
            a = acc[w]
            a[0] += float(ini)
            a[1] += float(fin)
            a[2] += 1
    return {w: (a[0] / a[2], a[1] / a[2]) for w, a in acc.items() if a[2]}


def evals(eval_csv):
    """Per (step, goal): success rate and median final distance."""
    by = defaultdict(list)
    with open(eval_csv) as f:
        for row in csv.DictReader(f):
            by[(int(row["step"]), row["eval_goal"])].append(
                (row["success"] == "true", float(row["final_distance"]))
            )
    out = {}
    for k, v in by.items():
        d = sorted(x[1] for x in v)
        n = len(d)
        med = d[n // 2] if n % 2 else 0.5 * (d[n // 2 - 1] + d[n // 2])
        out[k] = (sum(x[0] for x in v) / n, med, n)
    return out


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    window = 50000
    if "--window" in sys.argv:
        window = int(sys.argv[sys.argv.index("--window") + 1])
        args = [a for a in args if a != str(window)]
    old, new = args[0], args[1]
    (om, oe), (nm, ne) = tables(old), tables(new)
    wo, wn = windows(om, window), windows(nm, window)
    print(f"| steps | old: subgoal initial → final (progress) | reference critic: initial → final (progress) |")
    print("|---|---|---|")
    for w in sorted(set(wo) | set(wn)):
        if w not in wn:
            continue
        cell = lambda t: f"{t[0]:.2f} → {t[1]:.2f} ({t[0] - t[1]:+.3f})" if t else "–"
        print(f"| {w * window // 1000}–{(w + 1) * window // 1000}k | {cell(wo.get(w))} | {cell(wn.get(w))} |")
    eo, en = evals(oe), evals(ne)
    goals = ["(16,0)", "(16,16)", "(0,16)"]
    print()
    print("| step | old critic: success (median final distance) " + " / ".join(goals) +
          " | reference critic: " + " / ".join(goals) + " |")
    print("|---|---|---|")
    for step in sorted({s for s, _ in en}):
        cell = lambda e: " / ".join(
            f"{e[(step, g)][0]:.2f} ({e[(step, g)][1]:.1f})" if (step, g) in e else "–" for g in goals
        )
        print(f"| {step} | {cell(eo)} | {cell(en)} |")


if __name__ == "__main__":
    main()
