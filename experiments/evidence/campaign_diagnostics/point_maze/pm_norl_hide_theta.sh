#!/bin/bash
# Diagnostic beside the campaign (issue 14): Point Maze norl, reference variant and settings
# (low-level exploration std 1.0), seed 0, but f does not see the heading theta
# (representation.hide, commit 12baaa9; not in the paper or the reference). The Ant Maze run is
# paused meanwhile and resumed after.
cd "$(git rev-parse --show-toplevel)"
~/goalspace-campaign/bin/goalspace-12baaa9 run experiments/point_maze.toml --quiet \
  --set representation.name=norl --set 'representation.hide=["theta"]' \
  --set agent.parallel=false --set representation.parallel=false \
  --set train.steps=400000 --set train.eval_every=50000 --set train.checkpoint_every=25000 \
  --set output.dir=$HOME/goalspace-campaign/diagnostics --set output.variant=norl_hide_theta "$@"
echo "diagnostic exited $?"
kill -CONT $(pgrep -f "goalspace-campaign-v1 run .*ant_maze") 2>/dev/null
