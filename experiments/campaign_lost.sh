#!/usr/bin/env bash
# After a lost machine: moves the exported evidence of every run that had not finished (no
# `done`) from experiments/evidence/campaign/ to campaign_lost/<LABEL>/ (git mv), and writes there
# a README.md that starts with what each run had reached (steps, last evaluation, provenance), for
# the session to complete with what the runs showed. Finished runs stay: their tables are the
# campaign's. Run it before the restarted runs' first export, which would otherwise replace them.
#   experiments/campaign_lost.sh LABEL        # e.g. machine5-2026-12-22
#   (CAMPAIGN_EVIDENCE=DIR: another evidence folder than experiments/evidence/campaign)
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -eq 1 ] || { echo "usage: $0 LABEL (e.g. machine5-$(date -u +%F))" >&2; exit 2; }
src=${CAMPAIGN_EVIDENCE:-experiments/evidence/campaign}
dst=$(dirname "$src")/campaign_lost/$1
[ -e "$dst" ] && { echo "$dst exists: pick another label" >&2; exit 1; }
moved=()
for run in "$src"/*/seed-*; do
  [ -f "$run/config.toml" ] || continue
  [ -f "$run/done" ] && continue
  rel=${run#"$src"/}
  mkdir -p "$dst/$(dirname "$rel")"
  if git ls-files --error-unmatch "$run" > /dev/null 2>&1; then
    git mv "$run" "$dst/$rel"
  else
    mv "$run" "$dst/$rel"
  fi
  rmdir "$(dirname "$run")" 2> /dev/null || true
  moved+=("$rel")
done
if [ ${#moved[@]} -eq 0 ]; then
  echo "no unfinished run in $src: nothing to keep"
  rmdir "$dst" 2> /dev/null || true
  exit 0
fi
python3 - "$dst" "$1" "${moved[@]}" > "$dst/README.md" <<'PY'
import csv, json, os, sys

dst, label, runs = sys.argv[1], sys.argv[2], sys.argv[3:]
print(f"# Runs lost with the campaign's machine `{label}`\n")
print("The machine was lost with `~/goalspace-campaign`: every checkpoint. The runs it had not")
print("finished restart from step 0; their tables up to the last export are kept here.\n")
print("| run | steps reached (exported) | last evaluation | provenance |")
print("|---|---|---|---|")


def last_step(p):
    try:
        with open(p) as fh:
            rows = list(csv.DictReader(fh))
        return int(rows[-1]["step"]) if rows else None
    except OSError:
        return None


for rel in runs:
    d = os.path.join(dst, rel)
    steps, ev = last_step(os.path.join(d, "metrics.csv")), last_step(os.path.join(d, "eval.csv"))
    try:
        with open(os.path.join(d, "provenance.json")) as fh:
            segs = json.load(fh)["segments"]
        commits = sorted({s["commit"][:7] + ("+dirty" if s.get("dirty") else "") for s in segs})
        kernels = sorted({s.get("kernel", "?") for s in segs})
        prov = f"{len(segs)} segment{'' if len(segs) == 1 else 's'}, {', '.join(commits)}, {', '.join(kernels)}"
    except (OSError, ValueError, KeyError):
        prov = "no provenance.json"
    fmt = lambda n: "—" if n is None else f"{n:,}".replace(",", " ")
    print(f"| `{rel}` | {fmt(steps)} | {fmt(ev)} | {prov} |")
print("\nWhat they showed: (to write). Whether the restarted runs repeat them:")
print("`experiments/campaign_repeat_check.sh` (the export writes each run's `repeats.txt`).")
PY
echo "kept ${#moved[@]} unfinished runs in $dst (README.md to complete):"
printf '  %s\n' "${moved[@]}"
