#!/usr/bin/env bash
# A session's last steps of the campaign, unattended: waits for one run to finish (its `done`
# marker) or for the deadline, whichever comes first.
#  - Finished: exports (which snapshots it, `--verify`), traces its policy toward each of its
#    evaluation goals (trace_goals.txt; TRACE_GOALS="-8,0 8,8" picks others), commits, then starts
#    what --then says and waits for the deadline.
#  - At the deadline: experiments/campaign_stop.sh (every run writes a checkpoint), the final
#    export, commit. A machine that survives the session resumes from those checkpoints.
# The periodic export (campaign_keep.sh) is stopped before the last export, so that the two never
# commit at once.
#   experiments/campaign_finish.sh PATTERN HH:MM [--then sweep | --then alone PATTERN2]
#   e.g. experiments/campaign_finish.sh "ant_maze,representation.name=vae/" 23:20 --then sweep
# PATTERN picks one run directory (as campaign_stop.sh --alone, but of the run, e.g. ".../seed-0");
# HH:MM (UTC, today) is a few minutes before the session's hard end. CAMPAIGN_VERSION as
# campaign_start.sh. Its log says what it did and when.
set -uo pipefail
cd "$(dirname "$0")/.."
pattern=${1:?"a pattern of the run's directory, e.g. ant_maze,representation.name=vae/"}
deadline=$(date -u -d "${2:?"a deadline HH:MM (UTC), a few minutes before the session ends"}" +%s) ||
  { echo "not a time: $2" >&2; exit 2; }
then=none then_pattern=""
if [ "${3:-}" = --then ]; then
  then=${4:?"--then sweep or --then alone PATTERN"}
  case $then in
    sweep) ;;
    alone) then_pattern=${5:?"--then alone needs the next run's pattern"} ;;
    *) echo "--then $then: allowed are sweep and alone PATTERN" >&2; exit 2 ;;
  esac
fi
[ "$deadline" -gt "$(date +%s)" ] || { echo "the deadline $2 UTC has passed" >&2; exit 2; }
version=${CAMPAIGN_VERSION:-v2}
home=$HOME/goalspace-campaign
out=$home/campaign_$version dst=experiments/evidence/campaign_$version
manifest=experiments/campaign_$version.toml
[ "$version" = v1 ] && out=$home/campaign dst=experiments/evidence/campaign manifest=experiments/campaign.toml
# Directories only (a run's `seed-N.lock` beside it is a file).
matches=$(ls -d "$out"/*/seed-*/ | sed 's|/$||' | grep -F -- "$pattern" || true)
[ "$(echo "$matches" | grep -c .)" = 1 ] || {
  echo "$pattern matches $(echo "$matches" | grep -c .) runs of $out, not one:" >&2
  echo "$matches" >&2
  exit 2
}
run=$matches rel=${matches#"$out"/}
G=target/release/goalspace
[ -x "$G" ] || { echo "$G is missing: cargo build --release first" >&2; exit 2; }
log() { echo "$(date -u +%T) $*"; }
export_commit() {
  local t0=$SECONDS
  if CAMPAIGN_EVIDENCE=$dst CAMPAIGN_MANIFEST=$manifest experiments/campaign_export.sh "$out" \
    > "$home/finish_export.log" 2>&1; then
    log "exported in $((SECONDS - t0)) s"
  else
    log "export failed: $(tail -n 1 "$home/finish_export.log")"
  fi
  git add -- "$dst" && git commit -q -m "campaign $version: $1 at $(date -u +%H:%M) UTC" -- "$dst" &&
    log "committed $(git log --oneline -1)"
}
log "waiting for $rel to finish, or for $(date -u -d "@$deadline" +%H:%M) UTC"
while [ ! -f "$run/done" ] && [ "$(date +%s)" -lt "$deadline" ]; do sleep 20; done
if [ -f "$run/done" ]; then
  log "$rel is done"
  [ -f "$home/keep.pid" ] && kill "$(cat "$home/keep.pid")" 2>/dev/null && log "stopped the periodic export"
  export_commit "$rel finished"
  # Toward every evaluation goal (eval.csv's eval_goal column, "(16,0)") unless TRACE_GOALS says.
  goals=${TRACE_GOALS:-$(python3 -c 'import csv,sys
print(" ".join(dict.fromkeys(r["eval_goal"].strip("()") for r in csv.DictReader(open(sys.argv[1])))))' "$run/eval.csv")}
  step=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["step"])' "$run/checkpoint/meta.json")
  {
    echo "# $rel at step $step toward each goal (goalspace trace RUN --episodes 10 --goal G; binary of" \
      "commit $(git log --format=%h -1 -- src plugins core analysis), the last to change the code)"
    for g in $goals; do
      echo
      echo "## --goal $g"
      "$G" trace "$run" --episodes 10 --goal="$g" 2>&1 | grep -v '^wrote ' | sed "s|$HOME|~|g"
    done
  } > "$dst/$rel/trace_goals.txt"
  git add -- "$dst/$rel/trace_goals.txt" &&
    git commit -q -m "campaign $version: $rel traced toward $goals" -- "$dst/$rel/trace_goals.txt" &&
    log "committed $(git log --oneline -1)"
  case $then in
    sweep) experiments/campaign_start.sh 2>&1 | sed 's/^/  /' ;;
    alone) experiments/campaign_stop.sh --alone "$then_pattern" 2>&1 | sed 's/^/  /' ;;
    none) log "nothing started after it (no --then)" ;;
  esac
  while [ "$(date +%s)" -lt "$deadline" ]; do sleep 20; done
fi
log "the deadline: stopping the campaign with fresh checkpoints"
experiments/campaign_stop.sh 2>&1 | sed 's/^/  /'
[ -f "$home/keep.pid" ] && kill "$(cat "$home/keep.pid")" 2>/dev/null && log "stopped the periodic export"
sleep 2
export_commit "last export of the session"
