#!/usr/bin/env bash
# Regenerate the golden runs of this machine's matmul path (only when numbers change on purpose,
# and say so in the commit; each path, avx512 or avx2, gives its own bits and has its own set in
# <kernel>/): for xy and norl, the small run of small.toml cut after its checkpoint at step 600
# (run/) and the same run uninterrupted to step 1200 (expected/). tests/cli.rs resumes run/ with
# the binary under test and compares with expected/, on a machine of the same path.
set -euo pipefail
cd "$(dirname "$0")"
B=${GOALSPACE:-../../target/release/goalspace}
T=$(mktemp -d)
ENVSET=(--set env.velocity_decay=1.0 --set env.wall_push_out=0)  # made before the defaults became 0.82, 0.1
NORL=(--set representation.name=norl --set 'representation.f_hidden=[16]' --set 'representation.phi_hidden=[16]')
for v in xy norl; do
  sets=("${ENVSET[@]}"); [ "$v" = norl ] && sets+=("${NORL[@]}")
  "$B" run small.toml --quiet --set output.dir="$T/$v-full" "${sets[@]}" > /dev/null
  "$B" run small.toml --quiet --set output.dir="$T/$v-cut" --crash-after-checkpoint "${sets[@]}" > /dev/null 2>&1 || true
  cut="$T/$v-cut/small/default/seed-3"
  k=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["kernel"])' "$cut/checkpoint/meta.json")
  g="$k/$v"
  rm -rf "$g" && mkdir -p "$g/run" "$g/expected"
  cp -r "$cut"/{checkpoint,config.toml,provenance.json,eval.csv,eval.parquet,metrics.csv,metrics.parquet} "$g/run/"
  sed -i "s#^dir = \"$T/$v-cut\"#dir = \"runs\"#" "$g/run/config.toml"
  cp "$T/$v-full/small/default/seed-3"/{eval,metrics}.csv "$g/expected/"
  echo "wrote $g"
done
rm -rf "$T"
