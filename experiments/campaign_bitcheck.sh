#!/usr/bin/env bash
# Does a newer binary continue a campaign run bit for bit? Copies RUN_DIR's last checkpoint
# twice, trains each copy STEPS more steps (default 20000), one with the frozen campaign binary
# and one with NEW, and compares the checkpoints (agent, representation, env) byte for byte and
# the metrics and eval tables row for row (all but throughput and commit). A run moves to NEW
# only if this says IDENTICAL.
#   experiments/campaign_bitcheck.sh RUN_DIR NEW_BINARY [STEPS]
set -euo pipefail
run=$1; new=$2; steps=${3:-20000}
frozen=${FROZEN:-$HOME/goalspace-campaign/bin/goalspace-campaign-v1}
work=$(mktemp -d)
step=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['step'])" "$run/checkpoint/meta.json")
exp=$(basename "$(dirname "$(dirname "$run")")"); var=$(basename "$(dirname "$run")"); seed=$(basename "$run")
for v in frozen new; do
  d="$work/$v/$exp/$var/$seed"; mkdir -p "$d"
  cp -r "$run"/{checkpoint,config.toml,provenance.json,eval.csv,eval.parquet,metrics.csv,metrics.parquet} "$d/"
done
for v in frozen new; do
  b=$frozen; [ "$v" = new ] && b=$new
  "$b" run "$work/$v/$exp/$var/$seed/config.toml" --resume --quiet --set output.dir="$work/$v" \
    --set train.steps=$((step + steps)) > "$work/$v.log" 2>&1
done
ok=1
for f in agent.bin representation.bin env.bin; do
  cmp -s "$work/frozen/$exp/$var/$seed/checkpoint/$f" "$work/new/$exp/$var/$seed/checkpoint/$f" || { echo "$f differs"; ok=0; }
done
# The tables row for row, all but throughput and commit (the two runs end at the same step).
"$(dirname "$0")/campaign_repeat_check.sh" "$work/frozen/$exp/$var/$seed" "$work/new/$exp/$var/$seed" || ok=0
echo "$run from step $step, $steps steps: $([ $ok = 1 ] && echo IDENTICAL || echo DIFFERENT) (frozen $(basename "$frozen"), new $new)"
rm -rf "$work"
