#!/bin/bash
# The offline Figure-2 fidelity table: every learner fitted on the same fixed data
# with `goalspace repr fit`, scored by affine R² (f(s) → x,y) and the geodesic Spearman ρ.
#
#   experiments/figure2_offline.sh POINT_RUN [E2E_RUN] [E2E_IMAGES_RUN]
#
# POINT_RUN: a trained HIRO + xy Point Maze run (its low level drives the random high level);
# E2E_RUN / E2E_IMAGES_RUN: trained e2e runs (plain / images), scored on the same data with
# --representation-from. Ant Maze data are uniform random actions (no trained ant low level
# walked when the table was made, see experiments/evidence/README.md). Each fit's output lands in $OUT/<tag>/ and
# its printout in $OUT/<tag>.txt; the script skips tags already done, so it resumes.
set -euo pipefail
G=${GOALSPACE:-target/release/goalspace}
OUT=${OUT:-runs/figure2_offline}
R=$1
E2E=${2:-}
E2EI=${3:-}
mkdir -p "$OUT"
fit() { # tag manifest behaviour args...
  local tag=$1 man=$2 beh=$3; shift 3
  [ -f "$OUT/$tag.txt" ] && return 0
  "$G" repr fit "$man" --behaviour "$beh" --out "$OUT/$tag" "$@" > "$OUT/$tag.tmp" 2>&1
  mv "$OUT/$tag.tmp" "$OUT/$tag.txt"
}
learners() { # tag-prefix manifest behaviour args...
  local t=$1 man=$2 beh=$3; shift 3
  fit "$t-xy" "$man" "$beh" "$@" --set representation.name=xy
  fit "$t-norl" "$man" "$beh" "$@" --set representation.name=norl
  fit "$t-vae" "$man" "$beh" "$@" --set representation.name=vae
  fit "$t-bvae4" "$man" "$beh" "$@" --set representation.name=beta_vae
  fit "$t-bvae8" "$man" "$beh" "$@" --set representation.name=beta_vae --set representation.beta=8
  fit "$t-e2c" "$man" "$beh" "$@" --set representation.name=e2c
  fit "$t-cpc" "$man" "$beh" "$@" --set representation.name=cpc
  fit "$t-cpcdot" "$man" "$beh" "$@" --set representation.name=cpc --set representation.energy=dot
}
for img in false true; do
  learners "point-$img" experiments/point_maze.toml random-high --from "$R" --episodes 100 --updates 20000 --set env.images=$img
  learners "ant-$img" experiments/ant_maze.toml random-actions --episodes 60 --updates 10000 --set env.images=$img
done
[ -n "$E2E" ] && fit point-false-e2e experiments/point_maze.toml random-high --from "$R" --episodes 100 --representation-from "$E2E"
[ -n "$E2EI" ] && fit point-true-e2e experiments/point_maze.toml random-high --from "$R" --episodes 100 --set env.images=true --representation-from "$E2EI"
printf '%-20s %10s %12s\n' data-learner affine_r2 geodesic_rho
for f in "$OUT"/*.txt; do
  printf '%-20s %10s %12s\n' "$(basename "$f" .txt)" "$(awk '/^affine_r2/ {print $2}' "$f")" "$(awk '/^geodesic_spearman/ {print $2}' "$f")"
done
