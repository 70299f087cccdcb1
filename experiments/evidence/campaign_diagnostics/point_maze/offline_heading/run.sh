#!/bin/bash
# Offline norl fits on Point Maze (issue 14, session 17): what f keys on when the data are fixed.
# Each fit: `goalspace repr fit` of the reference norl learner, 30 000 updates of batch 100, then
# the affine R² to x,y, Spearman's ρ to maze distances and the sensitivity per observation entry
# on held-out episodes of the same behaviour. Usage: run.sh GOALSPACE_BINARY OUT_DIR
#   random actions, seeds 0-2, heading unwrapped (the reference) and wrapped to (−π, π];
#   diagnostic 3's own replay (norl online, 400k, velocity_decay 0.82), θ seen and θ hidden.
set -euo pipefail
gs=${1:?goalspace binary}; out=${2:?output dir}
d3=$HOME/goalspace-campaign/diagnostics/point_maze/norl_velocity_decay_0.82/seed-0
mkdir -p "$out"
summary="$out/summary.csv"
echo "data,seed,heading,hidden,affine_r2,geodesic_spearman,sens_x,sens_y,sens_theta" > "$summary"
fit() { # name seed heading hidden args...
  local name=$1 seed=$2 heading=$3 hidden=$4; shift 4
  local o
  o=$("$gs" repr fit "$d3/config.toml" --updates 30000 --seed "$seed" --out "$out/$name" "$@" 2>&1)
  echo "$o" > "$out/$name/stdout.txt"
  get() { echo "$o" | awk -v k="$1" '$1 == k || ($1 == "sensitivity" && $2 == k) { print ($1 == "sensitivity" ? $3 : $2); exit }'; }
  echo "$name,$seed,$heading,$hidden,$(get affine_r2),$(get geodesic_spearman),$(get x),$(get y),$(get theta)" >> "$summary"
  tail -1 "$summary"
}
for s in 0 1 2; do
  for h in unwrapped wrapped; do
    fit "random_${h}_seed$s" $s $h no --behaviour random-actions --set env.heading=$h
  done
done
fit replay_d3_theta_seen 0 unwrapped no --behaviour replay --from "$d3"
fit replay_d3_theta_hidden 0 unwrapped yes --behaviour replay --from "$d3" --set 'representation.hide=["theta"]'
