#!/bin/bash
# The campaign's progress into the repository, run before a session ends: each run's
# config.toml, provenance.json and eval/metrics tables under experiments/evidence/campaign/, then
# `goalspace analyze --partial` over them (summary.{csv,parquet}, milestones.csv, pairs.csv,
# figure3.png and the printed tables in analyze.txt). Tables are replaced atomically by the runs, so copying while they train
# reads whole files.
#
#   experiments/campaign_export.sh [CAMPAIGN_DIR]     # default ~/goalspace-campaign/campaign
#   (CAMPAIGN_EVIDENCE=DIR writes elsewhere than experiments/evidence/campaign, GOALSPACE=BIN)
set -euo pipefail
SRC=${1:-$HOME/goalspace-campaign/campaign}
DST=${CAMPAIGN_EVIDENCE:-experiments/evidence/campaign}
G=${GOALSPACE:-target/release/goalspace}
n=0
first_start() {
  python3 -c 'import json,sys
try: print(json.load(open(sys.argv[1]+"/provenance.json"))["segments"][0]["started"])
except Exception: print("none")' "$1"
}
for run in "$SRC"/*/seed-*; do
  [ -f "$run/config.toml" ] || continue
  rel=${run#"$SRC"/}
  # A finished run in the evidence is never replaced by another run in its directory (a restart
  # after a lost machine): same run = same start of its first provenance segment.
  if [ -f "$DST/$rel/done" ]; then
    now=$(first_start "$run") was=$(first_start "$DST/$rel")
    if [ "$now" != "$was" ]; then
      echo "kept $DST/$rel: finished there, and $run is another run (first segment started $now, the kept one $was)"
      continue
    fi
  fi
  mkdir -p "$DST/$rel"
  for f in config.toml provenance.json eval.parquet eval.csv metrics.csv done; do
    if [ -f "$run/$f" ]; then cp "$run/$f" "$DST/$rel/$f"; fi
  done
  n=$((n + 1))
done
echo "copied $n runs from $SRC"
"$G" analyze "$DST" --partial --pair xy,norl --out "$DST" | tee "$DST/analyze.txt"
