#!/bin/bash
# Diagnostic beside the campaign (issue 14): Point Maze norl, reference variant and settings,
# seed 0, but vx and vy decay by 0.82 a step as MuJoCo's floor friction takes them
# (env.velocity_decay, experiments/evidence/point_mujoco/; default 1 keeps them constant).
# Normal priority: it takes one core, the campaign's two nice-19 runs share the other.
# Extra arguments (e.g. --set 'representation.hide=["theta"]' --set output.variant=...) go last.
cd "$(git rev-parse --show-toplevel)"
~/goalspace-campaign/bin/goalspace-523536a run experiments/point_maze.toml --quiet \
  --set representation.name=norl --set env.velocity_decay=0.82 \
  --set agent.parallel=false --set representation.parallel=false \
  --set train.steps=400000 --set train.eval_every=50000 --set train.checkpoint_every=25000 \
  --set output.dir=$HOME/goalspace-campaign/diagnostics --set output.variant=norl_velocity_decay_0.82 "$@"
echo "diagnostic exited $?"
