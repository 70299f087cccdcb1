#!/bin/bash
# The Point Maze wrapped-heading panel (experiments/campaign_point_maze_wrapped.toml) into
# experiments/evidence/campaign_point_maze_wrapped/: campaign_export.sh over its two variants
# only (the norl runs live among the session-17 diagnostics, whose other variants stay out).
#
#   experiments/campaign_point_maze_wrapped_export.sh      # GOALSPACE=BIN as campaign_export.sh
#   (STAGE_STEPS: the steps the sweep runs to now, for status.txt; 400000 in stage 1)
set -euo pipefail
src=$(mktemp -d)
trap 'rm -rf "$src"' EXIT
for v in norl xy; do
  d=$HOME/goalspace-campaign/diagnostics/point_maze/${v}_velocity_decay_0.82_wrapped_heading
  if [ -d "$d" ]; then ln -s "$d" "$src/"; fi
done
# The panel's binary (5613130) predates env.wall_push_out, so its runs ran with 0, which is
# what its sweep resolves to; status.txt is read by today's goalspace, whose default is 0.1.
CAMPAIGN_EVIDENCE=experiments/evidence/campaign_point_maze_wrapped \
  CAMPAIGN_MANIFEST=experiments/campaign_point_maze_wrapped.toml \
  CAMPAIGN_AT=${CAMPAIGN_AT:-200k,400k,1M} \
  CAMPAIGN_STATUS_ARGS="--set train.steps=${STAGE_STEPS:-400000} --set env.wall_push_out=0" \
  experiments/campaign_export.sh "$src"
