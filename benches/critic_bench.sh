#!/bin/bash
# The critic A/B timings of BENCHMARKS.md: goalspace and the PyTorch peer, both critic
# forms, two rounds, with the campaign paused (SIGSTOP) and resumed after. Needs /tmp/torchvenv with torch.
# Pause the campaign's runs for the timings, resume them after.
cd "$(dirname "$0")/.."
PIDS=$(pgrep -f "goalspace-campaign-v1 run" | tr "\n" " ")
kill -STOP $PIDS
trap "kill -CONT $PIDS" EXIT
G=target/release/goalspace
P=/tmp/torchvenv/bin/python
for round in 1 2; do
  for ca in input_and_hidden hidden; do
    echo "== round $round critic $ca"
    $G bench --steps 2000 --agent-set critic_action=$ca | grep -E "full training|low-level update|meta update"
    $G bench --steps 2000 --serial --agent-set critic_action=$ca | grep -E "full training"
    $G bench --env ant_maze --representation norl --steps 1000 --agent-set critic_action=$ca | grep -E "full training|low-level update|repr"
    $P benches/torch_peer.py --steps 1000 --threads 2 --critic-action $ca --json 2>/dev/null
    $P benches/torch_peer.py --steps 1000 --threads 1 --critic-action $ca --json 2>/dev/null
  done
done
