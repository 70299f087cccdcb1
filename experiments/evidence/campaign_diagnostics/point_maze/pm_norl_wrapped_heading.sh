#!/bin/bash
# Diagnostic beside the campaign (issue 14): Point Maze norl, reference variant and settings,
# seed 0, on the MuJoCo-like point (env.velocity_decay = 0.82, the default since 2a69560), but
# the observation's heading wrapped to (−π, π] (env.heading = "wrapped", 5613130) instead of the
# reference's unwrapped running sum of the turns, which offline fits show f keys on.
# Normal priority: it takes one core.
cd "$(git rev-parse --show-toplevel)"
~/goalspace-campaign/bin/goalspace-5613130 run experiments/point_maze.toml --quiet \
  --set representation.name=norl --set env.velocity_decay=0.82 --set env.heading=wrapped \
  --set agent.parallel=false --set representation.parallel=false \
  --set train.steps=400000 --set train.eval_every=50000 --set train.checkpoint_every=25000 \
  --set output.dir=$HOME/goalspace-campaign/diagnostics --set output.variant=norl_velocity_decay_0.82_wrapped_heading "$@"
echo "diagnostic exited $?"
