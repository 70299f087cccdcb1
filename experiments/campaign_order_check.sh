#!/usr/bin/env bash
# Before a sweep starts on a new machine: the runs that a lost machine finished have no directory
# here, so the sweep would train them again from step 0, in their place in the manifest's order,
# before the runs still to do. Exits 1 and names them while such a run (finished in the evidence,
# no directory here) comes before a run the evidence does not hold finished; they belong in the
# re-run group at the end of the manifest. Exits 0 otherwise. campaign_start.sh runs it.
#   experiments/campaign_order_check.sh [MANIFEST]   # default experiments/campaign.toml
#   (GOALSPACE=BIN: the binary that expands the manifest, default the frozen campaign binary;
#    CAMPAIGN_EVIDENCE=DIR: the evidence folder, default experiments/evidence/campaign)
set -euo pipefail
cd "$(dirname "$0")/.."
manifest=${1:-experiments/campaign.toml}
g=${GOALSPACE:-$HOME/goalspace-campaign/bin/goalspace-campaign-v1}
evidence=${CAMPAIGN_EVIDENCE:-experiments/evidence/campaign}
plan=$("$g" sweep "$manifest" --dry-run) || { echo "$g sweep $manifest --dry-run failed" >&2; exit 2; }
again=() todo=0
while read -r dir; do
  # The evidence holds each run as <variant>/seed-<n>, the last two parts of its directory.
  rel=$(basename "$(dirname "$dir")")/$(basename "$dir")
  if [ -f "$evidence/$rel/done" ]; then
    [ -e "$dir" ] || again+=("$rel")
  else
    todo=${#again[@]}
  fi
done < <(sed -n 's/^run [0-9]*: .* -> \(.*\): [a-z].*/\1/p' <<< "$plan")
if [ "$todo" -gt 0 ]; then
  echo "these runs are finished in $evidence/ but have no directory here, and the sweep of" >&2
  echo "  $manifest would train them again from step 0 before runs still to do; move them to the" >&2
  echo "  re-run group at the end of the manifest:" >&2
  printf '  %s\n' "${again[@]:0:$todo}" >&2
  exit 1
fi
