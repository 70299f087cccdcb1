#!/usr/bin/env bash
# Regenerate the golden runs (only when numbers change on purpose, and say so in the commit):
# for xy and norl, the small run of small.toml cut after its checkpoint at step 600 (run/) and
# the same run uninterrupted to step 1200 (expected/). tests/golden.rs resumes run/ with the
# binary under test and compares with expected/.
set -euo pipefail
cd "$(dirname "$0")"
B=${GOALSPACE:-../../target/release/goalspace}
T=$(mktemp -d)
NORL=(--set representation.name=norl --set 'representation.f_hidden=[16]' --set 'representation.phi_hidden=[16]')
for v in xy norl; do
  sets=(); [ "$v" = norl ] && sets=("${NORL[@]}")
  "$B" run small.toml --quiet --set output.dir="$T/$v-full" "${sets[@]}" > /dev/null
  "$B" run small.toml --quiet --set output.dir="$T/$v-cut" --crash-after-checkpoint "${sets[@]}" > /dev/null 2>&1 || true
  rm -rf "$v" && mkdir -p "$v/run" "$v/expected"
  cut="$T/$v-cut/small/default/seed-3"
  cp -r "$cut"/{checkpoint,config.toml,provenance.json,eval.csv,eval.parquet,metrics.csv,metrics.parquet} "$v/run/"
  sed -i "s#^dir = \"$T/$v-cut\"#dir = \"runs\"#" "$v/run/config.toml"
  cp "$T/$v-full/small/default/seed-3"/{eval,metrics}.csv "$v/expected/"
done
rm -rf "$T"
