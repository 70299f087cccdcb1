#!/usr/bin/env bash
# Does a run restarted after a machine loss repeat the lost one? Compares the lost run's kept
# tables (experiments/evidence/campaign_lost/<machine>/<variant>/seed-<n>) with the restarted
# run's, row for row up to the last step both reached, in every cell but throughput and commit.
# A restarted run that says REPEATS will show what the lost one showed when it gets there.
#   experiments/campaign_repeat_check.sh LOST_DIR RUN_DIR
set -euo pipefail
[ $# -eq 2 ] || { echo "usage: $0 LOST_DIR RUN_DIR" >&2; exit 2; }
python3 - "$1" "$2" <<'PY'
import csv, os, sys

lost, run = sys.argv[1], sys.argv[2]
SKIP = ("steps_per_s", "commit")


def rows(d, f):
    p = os.path.join(d, f)
    if not os.path.exists(p):
        sys.exit(f"{p}: no such table")
    with open(p) as fh:
        return [{k: v for k, v in r.items() if k not in SKIP} for r in csv.DictReader(fh)]


# The matmul kernels each was trained with (gemm's avx2 and avx512 paths give other bits by
# design, so a run of another kernel is not expected to repeat).
import json


def kernels(d):
    try:
        with open(os.path.join(d, "provenance.json")) as fh:
            return sorted({s.get("kernel", "?") for s in json.load(fh)["segments"]})
    except (OSError, ValueError, KeyError):
        return ["unknown"]


ka, kb = kernels(lost), kernels(run)
print(f"kernels: lost {'+'.join(ka)}, restarted {'+'.join(kb)}" + ("" if ka == kb else " (differ: other bits by design)"))
ok = True
for f in ("metrics.csv", "eval.csv"):
    a, b = rows(lost, f), rows(run, f)
    if not a or not b:
        print(f"{f}: {'lost' if not a else 'restarted'} table has no rows yet, nothing to compare")
        continue
    last = min(int(a[-1]["step"]), int(b[-1]["step"]))
    a = [r for r in a if int(r["step"]) <= last]
    b = [r for r in b if int(r["step"]) <= last]
    if a == b:
        print(f"{f}: {len(a)} rows to step {last} equal ({len(a) * len(a[0])} cells)")
        continue
    ok = False
    if len(a) != len(b):
        print(f"{f}: to step {last} the lost run has {len(a)} rows, the restarted {len(b)}")
    for i, (x, y) in enumerate(zip(a, b)):
        if x != y:
            cols = [k for k in x if x.get(k) != y.get(k)]
            print(f"{f}: first difference at row {i + 2} (step {x['step']}): {', '.join(cols[:6])}")
            break
print("REPEATS" if ok else "DIFFERS")
sys.exit(0 if ok else 1)
PY
