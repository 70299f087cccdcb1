#!/bin/bash
# Point Maze checkpoints traced toward (0,8), 50 deterministic episodes each, as they ran and with
# the point's wall contact (`goalspace trace --set env.wall_push_out=0.1`): how many end within 5
# of the goal (the evaluation's success), how many meta periods the point stood still and how many
# of those had a wall on the straight line to the subgoal. With no arguments: the panel's six runs
# (trained with the manual collision alone, wall_push_out 0) into wall_push_out_traces.txt here;
# with OUT and run directories (each labelled by its variant and seed), those runs into OUT.
#   experiments/evidence/campaign_point_maze_wrapped/wall_push_out_traces.sh [OUT RUN...]   # GOALSPACE=BIN
set -euo pipefail
G=${GOALSPACE:-target/release/goalspace}
if [ $# -eq 1 ]; then
  echo "usage: $0 [OUT RUN...]: OUT $1 names no run to trace" >&2
  exit 2
elif [ $# -ge 2 ]; then
  out=$1
  shift
  runs=("$@")
else
  out=experiments/evidence/campaign_point_maze_wrapped/wall_push_out_traces.txt
  runs=()
  for v in norl xy; do
    for s in 0 1 2; do
      runs+=("$HOME/goalspace-campaign/diagnostics/point_maze/${v}_velocity_decay_0.82_wrapped_heading/seed-$s")
    done
  done
fi
{
  echo "# $("$G" --version), $(date -u +%Y-%m-%dT%H:%MZ)"
  for R in "${runs[@]}"; do
    # The panel's label: "norl" from norl_velocity_decay_0.82_wrapped_heading, then the seed.
    label="$(basename "$(dirname "$R")" | sed 's/_velocity_decay_0.82_wrapped_heading$//') seed ${R##*seed-}"
    for w in 0 0.1; do
      o=$("$G" trace "$R" --episodes 50 --set env.wall_push_out=$w)
      n=$(echo "$o" | grep '^final' | cut -d: -f2 | tr ' ' '\n' | awk 'NF && $1 < 5 { c++ } END { print c + 0 }')
      step=$(echo "$o" | head -n 1 | grep -o 'step [0-9]*')
      still=$(echo "$o" | grep -o '^still [0-9]* of [0-9]*')
      blocked=$(echo "$o" | grep '^line_blocked' | grep -o '[0-9]* of the [0-9]* still periods')
      echo "$label, $step, wall_push_out $w: within 5 of (0,8) in $n of 50; $still periods; line_blocked in $blocked"
    done
  done
} | tee "$out"
