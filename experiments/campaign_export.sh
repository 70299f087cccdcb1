#!/bin/bash
# The campaign's progress into the repository, run before a session ends: each run's
# config.toml, provenance.json and eval/metrics tables under experiments/evidence/campaign/, then
# `goalspace analyze --partial` over them (summary.{csv,parquet}, figure3.png and the printed
# table in analyze.txt). Tables are replaced atomically by the runs, so copying while they train
# reads whole files.
#
#   experiments/campaign_export.sh [CAMPAIGN_DIR]     # default ~/goalspace-campaign/campaign
set -euo pipefail
SRC=${1:-$HOME/goalspace-campaign/campaign}
DST=experiments/evidence/campaign
G=${GOALSPACE:-target/release/goalspace}
n=0
for run in "$SRC"/*/seed-*; do
  [ -f "$run/config.toml" ] || continue
  rel=${run#"$SRC"/}
  mkdir -p "$DST/$rel"
  for f in config.toml provenance.json eval.parquet eval.csv metrics.csv done; do
    if [ -f "$run/$f" ]; then cp "$run/$f" "$DST/$rel/$f"; fi
  done
  n=$((n + 1))
done
echo "copied $n runs from $SRC"
"$G" analyze "$DST" --partial --pair xy,norl --out "$DST" | tee "$DST/analyze.txt"
