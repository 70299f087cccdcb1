#!/bin/bash
# Diagnostic beside the campaign (issue 14): Point Maze norl, reference variant, seed 0, the
# campaign's frozen binary and settings except the low-level exploration std (0.1, the value the
# reference's point_maze.gin comment suggests). The Ant Maze run is paused meanwhile, resumed after.
cd "$(git rev-parse --show-toplevel)"
~/goalspace-campaign/bin/goalspace-campaign-v1 run experiments/point_maze.toml --quiet \
  --set representation.name=norl --set agent.low_explore_std=0.1 \
  --set agent.parallel=false --set representation.parallel=false \
  --set train.steps=400000 --set train.eval_every=50000 --set train.checkpoint_every=25000 \
  --set output.dir=$HOME/goalspace-campaign/diagnostics --set output.variant=norl_low_explore_std_0.1
echo "diagnostic exited $?"
kill -CONT $(pgrep -f "goalspace-campaign-v1 run .*ant_maze") 2>/dev/null
