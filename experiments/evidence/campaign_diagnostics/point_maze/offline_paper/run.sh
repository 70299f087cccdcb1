#!/bin/bash
# Offline fits of norl's `paper` variant (Algorithm 1) on Point Maze (issue 14, session 22): what
# its f keys on. The campaign's run (frozen a8ac026: velocity_decay 1, wall_push_out 0, heading
# unwrapped) ended 1M steps at (0,8) 0.00 with f keyed on vx (`repr score`: 85 f-units per std).
# Each fit: `goalspace repr fit` of that run's config, 30 000 updates of batch 100, then the affine
# R² to x,y, Spearman's ρ to maze distances and the sensitivity per observation entry on held-out
# episodes of the same behaviour. Usage: run.sh GOALSPACE_BINARY OUT_DIR
#   random actions, seeds 0-2: velocity_decay 1 / 0.82 × heading unwrapped / wrapped;
#   the run's own replay (its policy's states, velocity_decay 1): all seen, velocities hidden.
set -euo pipefail
gs=${1:?goalspace binary}; out=${2:?output dir}
run=$HOME/goalspace-campaign/campaign/env.name=point_maze,representation.name=norl,representation.variant=paper/seed-0
mkdir -p "$out"
summary="$out/summary.csv"
names="theta x y vx vy vtheta"
echo "data,seed,velocity_decay,heading,hidden,affine_r2,geodesic_spearman,$(echo $names | sed 's/\([a-z]*\)/sens_\1/g; s/ /,/g')" > "$summary"
fit() { # name seed velocity_decay heading hidden args...
  local name=$1 seed=$2 vd=$3 heading=$4 hidden=$5; shift 5
  local o row
  o=$("$gs" repr fit "$run/config.toml" --updates 30000 --seed "$seed" --out "$out/$name" \
    --set env.velocity_decay=$vd --set env.wall_push_out=0 --set env.heading=$heading "$@" 2>&1)
  echo "$o" > "$out/$name/stdout.txt"
  get() { echo "$o" | awk -v k="$1" '$1 == k || ($1 == "sensitivity" && $2 == k) { print ($1 == "sensitivity" ? $3 : $2); exit }'; }
  row="$name,$seed,$vd,$heading,$hidden,$(get affine_r2),$(get geodesic_spearman)"
  for n in $names; do row="$row,$(get $n)"; done
  echo "$row" >> "$summary"
  tail -1 "$summary"
}
for s in 0 1 2; do
  for vd in 1 0.82; do
    for h in unwrapped wrapped; do
      fit "random_vd${vd}_${h}_seed$s" $s $vd $h none --behaviour random-actions
    done
  done
done
fit replay_seen 0 1 unwrapped none --behaviour replay --from "$run"
fit replay_velocities_hidden 0 1 unwrapped vx.vy.vtheta --behaviour replay --from "$run" \
  --set 'representation.hide=["vx","vy","vtheta"]'
fit replay_velocities_theta_hidden 0 1 unwrapped vx.vy.vtheta.theta --behaviour replay --from "$run" \
  --set 'representation.hide=["vx","vy","vtheta","theta"]'
