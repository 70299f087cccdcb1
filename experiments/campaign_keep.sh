#!/usr/bin/env bash
# Exports the campaign and commits its evidence every INTERVAL minutes (default 40), in the
# background beside a session's work, so that a machine lost mid-session costs at most that much
# of the evidence (session 20's was lost with its machine before its end-of-session export).
# Commits only experiments/evidence/campaign (`git commit -- PATH`: other staged work stays
# staged); a commit that finds git busy is tried again at the next round. Stop it before the
# session's own last export: kill $(cat ~/goalspace-campaign/keep.pid).
#   nohup experiments/campaign_keep.sh [INTERVAL_MIN] > ~/goalspace-campaign/keep.log 2>&1 &
set -uo pipefail
cd "$(dirname "$0")/.."
interval=${1:-40}
# However it was started, its pid is where the stop command looks.
mkdir -p "$HOME/goalspace-campaign" && echo $$ > "$HOME/goalspace-campaign/keep.pid"
# CAMPAIGN_VERSION=v1 keeps campaign.toml's runs; v2 (the default) campaign_v2.toml's.
if [ "${CAMPAIGN_VERSION:-v2}" = v1 ]; then
  dst=experiments/evidence/campaign src=$HOME/goalspace-campaign/campaign manifest=experiments/campaign.toml
else
  dst=experiments/evidence/campaign_v2 src=$HOME/goalspace-campaign/campaign_v2 manifest=experiments/campaign_v2.toml
fi
# The sleep runs in the background so that a kill stops it too (a foreground sleep outlives it).
trap 'kill "$sleeper" 2>/dev/null; exit 0' TERM INT
while sleep $((interval * 60)) & sleeper=$! && wait "$sleeper"; do
  echo "== $(date -u +%FT%TZ) export"
  if ! CAMPAIGN_EVIDENCE=$dst CAMPAIGN_MANIFEST=$manifest experiments/campaign_export.sh "$src" > /tmp/campaign_keep_export.log 2>&1; then
    echo "export failed, nothing committed: $(tail -n 1 /tmp/campaign_keep_export.log)"
    continue
  fi
  # The running runs' steps, for the message: "ant_maze norl s1 350k, ...".
  steps=$(grep '^running' "$dst/status.txt" | sed -E 's|^running +([0-9.kM]+) /.*env\.name=([a-z_]+),representation\.name=([a-z0-9_]+)(,representation\.variant=([a-z]+))?/seed-([0-9]+).*|\2 \3 \5 s\6 \1|' | sed 's/  / /' | paste -sd, - | sed 's/,/, /g')
  if git add -- "$dst" && git commit -q -m "campaign ${CAMPAIGN_VERSION:-v2}: export at $(date -u +%H:%M) UTC (${steps:-nothing running})" -- "$dst"; then
    echo "committed $(git log --oneline -1)"
  else
    echo "not committed this round (nothing new, or git busy)"
  fi
done
