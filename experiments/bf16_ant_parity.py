"""Ant parity of bf16 (BENCHMARKS.md, bf16 section): two continuations of one ant checkpoint,
f32 and bf16, compared over the steps they add. Usage:

    python3 experiments/bf16_ant_parity.py F32_RUN_DIR BF16_RUN_DIR FROM_STEP

Prints, per 25k-step window after FROM_STEP, the low level's subgoal progress (initial − final
distance to its subgoal), both levels' mean Q, and the bf16 relabelling's agreement with f32,
then the evaluations both runs made after FROM_STEP. F32_DIR may be the campaign's own run
(the f32 path continues it bit for bit).
"""
import csv
import sys


def rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def mean(xs):
    xs = [float(x) for x in xs if x not in ("", None)]
    return sum(xs) / len(xs) if xs else float("nan")


def main():
    f32_dir, bf16_dir, start = sys.argv[1], sys.argv[2], int(sys.argv[3])
    runs = {"f32": rows(f32_dir + "/metrics.csv"), "bf16": rows(bf16_dir + "/metrics.csv")}
    end = min(max(int(r["step"]) for r in m) for m in runs.values())
    print("| steps | precision | subgoal progress | low/q | meta/q | relabel agree (all / clear) |")
    print("|---|---|---|---|---|---|")
    for lo in range(start, end, 25000):
        hi = lo + 25000
        for name, m in runs.items():
            w = [r for r in m if lo < int(r["step"]) <= hi]
            prog = mean(r["low/subgoal_initial_distance"] for r in w) - mean(r["low/subgoal_final_distance"] for r in w)
            agree = "—"
            if "meta/relabel_bf16_agree" in w[0]:
                a, c = mean(r["meta/relabel_bf16_agree"] for r in w), mean(r["meta/relabel_bf16_agree_clear"] for r in w)
                agree = f"{a:.3f} / {c:.3f}"
            print(f"| {lo // 1000}k–{hi // 1000}k | {name} | {prog:.3f} | {mean(r['low/q'] for r in w):.2f} "
                  f"| {mean(r['meta/q'] for r in w):.2f} | {agree} |")
    evals = {}
    for name, d in [("f32", f32_dir), ("bf16", bf16_dir)]:
        goals = {}
        for r in rows(d + "/eval.csv"):
            if int(r["step"]) > start:
                goals.setdefault(int(r["step"]), {}).setdefault(r["eval_goal"], []).append(
                    (1.0 if r["success"] == "true" else 0.0, float(r["final_distance"])))
        evals[name] = goals
    # Evaluations both runs made (a run also evaluates at its last step).
    for step in sorted(set(evals["f32"]) & set(evals["bf16"])):
        for name in ("f32", "bf16"):
            cells = []
            for g, v in evals[name][step].items():
                d = sorted(x[1] for x in v)
                cells.append(f"{g} {mean(x[0] for x in v):.2f} (median final distance {d[len(d) // 2]:.1f})")
            print(f"{name} eval at {step}: " + "; ".join(cells))


if __name__ == "__main__":
    main()
