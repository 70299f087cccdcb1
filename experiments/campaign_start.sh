#!/usr/bin/env bash
# A session's start for the campaign, from the checkout's root: rebuilds the frozen binary if the
# machine is new (a worktree of the campaign's tag beside the checkout, built into this
# checkout's target/ so main's build reuses the dependencies, then main's own packages cleaned:
# the campaign README's "If the machine is lost"), checks its sha256 against the builds recorded
# so far, and starts the sweep (`--jobs 2`, nice 19) and the periodic export (campaign_keep.sh)
# unless they already run. Prints what it did; the sweep's log is
# ~/goalspace-campaign/sweep-<version>-<time>.log.
#   experiments/campaign_start.sh [--build-only]   # CAMPAIGN_JOBS=1 for one process, KEEP_MIN=40
#   (experiments/campaign_stop.sh stops it with fresh checkpoints, or leaves one run alone on two threads)
#   CAMPAIGN_VERSION=v1: campaign.toml on campaign-v1 (a8ac026); v2 (the default):
#   campaign_v2.toml on campaign-v2 (b5b3896, the first commit with `goalspace snapshot`).
set -euo pipefail
build_only=0
[ "${1:-}" = --build-only ] && build_only=1
cd "$(dirname "$0")/.."
repo=$(pwd)
home=$HOME/goalspace-campaign
version=${CAMPAIGN_VERSION:-v2}
case $version in
  v1)
    commit=a8ac026da4b5e56efd1d6e8eca771438a1635b81 manifest=experiments/campaign.toml
    # sha256 of the builds so far: Intel (machine 1), AMD EPYC (machines 2-5).
    known="464dc59fa0ecefd393719328d31cc17e1537289a8edc4916a6eb25e35b2655b3 40fe2c795180c1a563d04a7f1477ed57f39c6e4c8b94f0ffaa5d137c17044e9a"
    ;;
  v2)
    commit=b5b38969a38e8de27d9b73472d8e66ca5614bde2 manifest=experiments/campaign_v2.toml
    # AMD EPYC Zen 5 (machine 7, 2026-12-24).
    known="8133a46bac3d5f47627df0bbe0ea0d46030d802eb38f8d5dbb60265e4c59ac67"
    ;;
  *) echo "CAMPAIGN_VERSION is v1 or v2, not $version" >&2; exit 2 ;;
esac
tag=campaign-$version
bin=$home/bin/goalspace-$tag
mkdir -p "$home/bin/$tag"
if [ ! -x "$bin" ]; then
  echo "no frozen binary at $bin: a new machine, building $tag ($commit)"
  git rev-parse -q --verify "refs/tags/$tag" > /dev/null || git tag "$tag" "$commit"
  wt=${CAMPAIGN_WORKTREE:-$(dirname "$repo")/c$version}
  if [ ! -e "$wt/Cargo.toml" ]; then
    git worktree prune
    git worktree add --detach "$wt" "$tag"
  fi
  [ "$(git -C "$wt" rev-parse HEAD)" = "$commit" ] || { echo "$wt is not at $commit" >&2; exit 1; }
  [ -z "$(git -C "$wt" status --porcelain)" ] || { echo "$wt has changes: the frozen binary needs a clean tree" >&2; exit 1; }
  # The two checkouts' workspace packages share names: after one has built in the shared target,
  # the other's build fails (its build script's GOALSPACE_COMMIT goes missing) until both are
  # cleaned, so clean them before and after; the dependencies stay.
  clean_ours() {
    cargo clean --release -p goalspace -p goalspace-core -p goalspace-autodiff -p goalspace-envs \
      -p goalspace-hiro -p goalspace-representations -p goalspace-analysis 2>&1 | tail -n 1
  }
  start=$(date +%s)
  [ -d target/release ] && clean_ours
  (cd "$wt" && CARGO_TARGET_DIR="$repo/target" cargo build --release)
  cp "$repo/target/release/goalspace" "$bin"
  echo "built in $(( ($(date +%s) - start) / 60 )) min"
  clean_ours
  echo "main's own binary went with that clean: built again at the end (the export needs it)"
  echo "a new machine: the unfinished runs' checkpoints are lost; keep their exported tables before the"
  echo "  next export: experiments/campaign_lost.sh machine<N>-$(date -u +%F), then complete its README"
fi
ln -sf "../goalspace-$tag" "$home/bin/$tag/goalspace"
sum=$(sha256sum "$bin" | cut -d' ' -f1)
case " $known " in
  *" $sum "*) echo "frozen binary $bin: sha256 $sum (a known build of $commit)" ;;
  *) echo "WARNING: frozen binary sha256 $sum is none of the recorded builds; record it in the campaign README's table" ;;
esac
# The export (campaign_keep.sh's first round, in KEEP_MIN minutes) runs this checkout's binary.
build_main() {
  [ -x target/release/goalspace ] && return 0
  echo "building this checkout's binary for the export (cargo build --release; a sweep runs at nice 19 beside it)"
  cargo build --release 2>&1 | tail -n 1
}
[ $build_only = 0 ] || { build_main; exit 0; }
out_dir=campaign_$version
[ "$version" = v1 ] && out_dir=campaign
if pgrep -f "$tag/goalspace sweep $manifest" > /dev/null; then
  echo "the sweep already runs: $(pgrep -af "$tag/goalspace sweep" | head -n 1)"
elif pgrep -f "goalspace[^ ]* run [^ ]*$out_dir/\.sweep/" > /dev/null; then
  # A run resumed alone (campaign_stop.sh --alone): the sweep would find its directory locked,
  # count it failed and start two other runs beside it. It starts when that run is done.
  echo "a run of the campaign runs alone, so the sweep is not started (it would run two more beside it):"
  echo "  $(pgrep -af "goalspace[^ ]* run [^ ]*$out_dir/\.sweep/" | head -n 1)"
  echo "  run experiments/campaign_start.sh again when it is done, or experiments/campaign_stop.sh first"
else
  # On a new machine the runs a lost machine finished would be trained again before the runs
  # still to do unless the manifest has them last (campaign_order_check.sh says which).
  # Against this version's evidence: a v2 run that v1 finished (the same variant) is not a lost one.
  evidence=experiments/evidence/$out_dir
  [ -n "${CAMPAIGN_FORCE:-}" ] || CAMPAIGN_EVIDENCE=$evidence GOALSPACE=$bin experiments/campaign_order_check.sh "$manifest" \
    || { echo "refusing to start the sweep (CAMPAIGN_FORCE=1 starts it anyway)" >&2; exit 1; }
  log=$home/sweep-$version-$(date +%Y%m%d-%H%M).log
  nohup nice -n 19 "$home/bin/$tag/goalspace" sweep "$manifest" \
    --jobs "${CAMPAIGN_JOBS:-2}" > "$log" 2>&1 &
  echo "started the sweep (pid $!, --jobs ${CAMPAIGN_JOBS:-2}), log $log"
fi
if pgrep -f "experiments/campaign_keep.sh" > /dev/null; then
  echo "the periodic export already runs"
else
  CAMPAIGN_VERSION=$version nohup experiments/campaign_keep.sh "${KEEP_MIN:-40}" >> "$home/keep.log" 2>&1 &
  echo "started the periodic export every ${KEEP_MIN:-40} min (pid $!), log $home/keep.log;" \
    "stop it before the session's last export: kill \$(cat $home/keep.pid)"
fi
build_main
