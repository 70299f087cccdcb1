#!/usr/bin/env bash
# The paper's Figure 2 on Ant Maze (issue 47): every method fitted offline (`goalspace repr fit`)
# on the same experience of a trained Ant Maze policy, from a committed snapshot, and drawn side
# by side (`goalspace repr panels`): one held-out trajectory toward the headline goal (0,16) over
# the maze, black → yellow in time, beside each method's f(s) of the same states. XY, Ours,
# Ours (Images), VAE, VAE (Images), E2C, E2C (Images) as the paper's figure, then β-VAE and CPC.
# Each method is fitted with SEEDS (each seed collects its own data, the same for every method:
# `repr panels` checks the fingerprints); the table gives the median over them.
#
#   experiments/figure2_ant.sh SNAPSHOT [OUT]          # OUT: experiments/evidence/figure2_ant
#   BEHAVIOUR=random-high experiments/figure2_ant.sh SNAPSHOT experiments/evidence/figure2_ant_random_high
#       # the appendix's figure: a random high level over the trained low level (XY, Ours, Ours (Images))
#
# Settings (environment): EPISODES (100) of training data, UPDATES per fit (default: one per collected
# step, EPISODES × 500, the reference's online rate of one representation update per env step,
# docs/reference.md §3.3; 10 000 left Ours' fits short of converged), SEEDS ("0 1 2"),
# GOAL (0,16; policy behaviour only), MANIFEST (experiments/ant_maze.toml: the env the methods
# learn on, the reference's settings), METHODS (which, e.g. "xy norl norl:images"), WORK
# (runs/figure2_ant: the fits, resumable: a fit of the same snapshot and settings is not redone), JOBS (fits at a
# time, 2; each uses up to two threads), GOALSPACE (the binary, target/release/goalspace).
# OUT gets figure2.{png,rrd,csv,parquet}, figure2.txt (the printed table) and fits/<method>-seed-<s>/fit.json (what made each f: data, updates, commit).
set -euo pipefail
cd "$(dirname "$0")/.."
snap=${1:?"a trained Ant Maze run or a snapshot of one, e.g. experiments/evidence/campaign_v2/env.name=ant_maze,representation.name=xy/seed-0"}
behaviour=${BEHAVIOUR:-policy}
out=${2:-experiments/evidence/figure2_ant}
[ "$behaviour" = policy ] || out=${2:?"with BEHAVIOUR=$behaviour give OUT too"}
G=${GOALSPACE:-target/release/goalspace}
work=${WORK:-runs/figure2_ant}/$behaviour
manifest=${MANIFEST:-experiments/ant_maze.toml}
episodes=${EPISODES:-100}
updates=${UPDATES:-$((episodes * 500))}
if [ "$behaviour" = policy ]; then
  methods=${METHODS:-"xy norl norl:images vae vae:images e2c e2c:images beta_vae cpc"}
  goal=(--held-out-goal "${GOAL:-0,16}")
else
  methods=${METHODS:-"xy norl norl:images"}
  goal=()
fi
[ -x "$G" ] || { echo "$G is missing: cargo build --release first" >&2; exit 2; }
[ -f "$snap/config.toml" ] && { [ -d "$snap/checkpoint" ] || [ -d "$snap/snapshot" ]; } ||
  { echo "$snap is not a run directory or a snapshot (config.toml with checkpoint/ or snapshot/)" >&2; exit 2; }
mkdir -p "$work" "$out/fits"
# A fit already in WORK is kept only if it was made from this snapshot with these episodes and
# updates (a run with other settings redoes it, rather than mixing two settings in one figure).
snap_abs=$(cd "$snap" && pwd -P)
done_with_these() {
  [ -f "$1" ] && grep -q "\"episodes\": $episodes," "$1" && grep -q "\"updates\": $updates," "$1" &&
    grep -qF "\"from\": \"$snap_abs\"" "$1"
}
# One fit: its own data (the seed's, the same for every method) and its own f.
fit() {
  local tag=$1 name=$2 images=$3 s=$4 dir=$work/$1
  echo "$(date -u +%T) fitting $tag"
  rm -rf "$dir"
  "$G" repr fit "$manifest" --behaviour "$behaviour" --from "$snap" "${goal[@]}" \
    --episodes "$episodes" --updates "$updates" --seed "$s" \
    --set "representation.name=$name" --set "env.images=$images" --out "$dir" > "$work/$tag.txt" 2>&1 ||
    { echo "fit $tag failed: $(tail -n 3 "$work/$tag.txt")" >&2; rm -rf "$dir"; return 1; }
}
tags=()
for s in ${SEEDS:-0 1 2}; do
  for m in $methods; do
    name=${m%%:*} images=false tag=${m%%:*}-seed-$s
    if [ "$m" = "$name:images" ]; then images=true tag=$name-images-seed-$s; fi
    tags+=("$tag")
    done_with_these "$work/$tag/fit.json" && continue
    # JOBS fits at a time; a failed one is reported when all have ended.
    while [ "$(jobs -rp | wc -l)" -ge "${JOBS:-2}" ]; do wait -n || true; done
    fit "$tag" "$name" "$images" "$s" &
  done
done
wait || true
missing=0
for tag in "${tags[@]}"; do
  if [ -f "$work/$tag/fit.json" ]; then
    # Paths relative to the repository, so that the committed record reads the same in any clone.
    mkdir -p "$out/fits/$tag" && sed "s|$PWD/||g" "$work/$tag/fit.json" > "$out/fits/$tag/fit.json"
  else
    missing=$((missing + 1))
  fi
done
[ "$missing" = 0 ] || { echo "$missing fits failed (their logs: $work/*.txt); rerun to retry them" >&2; exit 1; }
# The seed-0 fits come first in each method's group, so they are the ones drawn.
"$G" repr panels "${tags[@]/#/$work/}" --out "$out/figure2" | sed "s|$PWD/||g" | tee "$out/figure2.txt"
