#!/bin/bash
# The campaign's progress into the repository, run before a session ends: each run's
# config.toml, provenance.json and eval/metrics tables under experiments/evidence/campaign/, the
# representation's fidelity at its checkpoint (repr_score.csv: affine R², geodesic ρ, and f-units
# per maze unit, which turn f-unit diagnostics into maze units) with its embedding (embedding.png,
# the paper's Figure 2 panel at that checkpoint) and what its high level asks at that checkpoint
# (trace.txt, trace.png), whether a run restarted after a lost machine repeats that machine's kept
# tables (repeats.txt), then `goalspace analyze --partial`
# over them (summary.{csv,parquet}, milestones.csv and its markdown table.md, pairs.csv and
# pairs_distance.csv (the paired norl − xy in success and in median final distance), pairs_window.csv
# (in each seed's mean success over the last 500k steps, CAMPAIGN_WINDOW),
# learned_by.csv (the step each run first reached 0.5 at each goal; learned_by_smooth3.csv: on the
# mean of its last 3 evaluations),
# figure3.png, distance.csv and figure3_distance.png (the median final distance to the headline
# goal: how near the runs come where success is still 0) and the printed tables in analyze.txt). Tables are replaced atomically by the runs,
# so copying while they train reads whole files.
#
#   experiments/campaign_export.sh [CAMPAIGN_DIR]     # default ~/goalspace-campaign/campaign
#   (CAMPAIGN_EVIDENCE=DIR writes elsewhere than experiments/evidence/campaign, GOALSPACE=BIN;
#   status.txt: `sweep status` of experiments/campaign.toml, or of CAMPAIGN_MANIFEST, with
#   CAMPAIGN_STATUS_ARGS;
#   CAMPAIGN_AT=1M,2M,3M,5M,10M: the milestones of the later stages)
set -euo pipefail
SRC=${1:-$HOME/goalspace-campaign/campaign}
DST=${CAMPAIGN_EVIDENCE:-experiments/evidence/campaign}
G=${GOALSPACE:-target/release/goalspace}
n=0
first_start() {
  python3 -c 'import json,sys
try: print(json.load(open(sys.argv[1]+"/provenance.json"))["segments"][0]["started"])
except Exception: print("none")' "$1"
}
# The representation's fidelity at the run's checkpoint (`goalspace repr score`: affine R² to the
# true x,y and Spearman's ρ against shortest-path distances, on the trained policy's states),
# one row per checkpoint step in repr_score.csv, kept across exports: how f evolves over a run.
score_repr() {
  local run=$1 out=$2 f=$2/repr_score.csv step s after started
  [ -f "$run/checkpoint/meta.json" ] || return 0
  step=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["step"])' "$run/checkpoint/meta.json")
  [ -f "$f" ] || echo "step,run_started,states,affine_r2,geodesic_spearman,pairs,f_per_xy_1,f_per_xy_2" > "$f"
  # Tables from before f's scale was recorded: two more columns, empty in the old rows.
  if [ "$(head -n 1 "$f")" = "step,run_started,states,affine_r2,geodesic_spearman,pairs" ]; then
    awk 'NR == 1 { print $0 ",f_per_xy_1,f_per_xy_2"; next } { print $0 ",," }' "$f" > "$f.tmp" && mv "$f.tmp" "$f"
  fi
  started=$(first_start "$run")
  if grep -q "^$step,$started," "$f"; then
    # Scored before f's scale was recorded (its last two cells empty): scored again below.
    if grep -qE "^$step,$started,.*,[^,]+,[^,]+$" "$f"; then return 0; fi
    grep -v "^$step,$started," "$f" > "$f.tmp" && mv "$f.tmp" "$f"
  fi
  if ! s=$("$G" repr score "$run" --plot "$out/embedding.tmp.png" 2>&1); then
    rm -f "$out/embedding.tmp.png"
    echo "repr score of $run failed, not recorded: $(echo "$s" | tail -n 1)"
    return 0
  fi
  after=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["step"])' "$run/checkpoint/meta.json")
  # The run wrote a newer checkpoint while it was scored: the score's step is not known.
  if [ "$after" != "$step" ] || ! echo "$s" | grep -qx "step $step"; then
    echo "repr score of $run: checkpoint moved on ($step → $after), not recorded"
    rm -f "$out/embedding.tmp.png"
    return 0
  fi
  # Figure 2's panel of the scored checkpoint: the first deterministic episode per goal.
  mv "$out/embedding.tmp.png" "$out/embedding.png"
  echo "$s" | awk -v step="$step" -v started="$(first_start "$run")" '
    $1 == "states" { n = $2 } $1 == "affine_r2" { r2 = $2 }
    $1 == "geodesic_spearman" { rho = $2; pairs = ($3 ~ /^\(/) ? substr($3, 2) : "" }
    $1 == "f_per_xy_unit" { s1 = $2; s2 = $3 }
    END { printf "%s,%s,%s,%s,%s,%s,%s,%s\n", step, started, n, r2, (rho == "-" ? "" : rho), pairs, s1, s2 }' >> "$f"
  # Rows in step order (a row scored again is appended last).
  { head -n 1 "$f"; tail -n +2 "$f" | sort -t, -k1,1n; } > "$f.tmp" && mv "$f.tmp" "$f"
  # What f encodes at that checkpoint (`sensitivity` lines: how far f moves when one observation
  # entry moves by its std, its 8 largest), in repr_sensitivity.csv, kept across exports too.
  local sf=$out/repr_sensitivity.csv
  [ -f "$sf" ] || echo "step,run_started,entry,f_moves,entry_std" > "$sf"
  grep -v "^$step,$started," "$sf" > "$sf.tmp" && mv "$sf.tmp" "$sf"
  echo "$s" | awk -v step="$step" -v started="$started" '
    $1 == "sensitivity" && $4 == "(std" { sub(/\)$/, "", $5); printf "%s,%s,%s,%s,%s\n", step, started, $2, $3, $5 }' >> "$sf"
}
# What the high level asks of the low level at the run's checkpoint (`goalspace trace`, 10
# deterministic episodes toward the headline goal): trace.txt and trace.png, redone when the
# checkpoint has moved on.
trace_run() {
  local run=$1 out=$2 step
  [ -f "$run/checkpoint/meta.json" ] || return 0
  step=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["step"])' "$run/checkpoint/meta.json")
  if [ -f "$out/trace.txt" ] && head -n 1 "$out/trace.txt" | grep -q "checkpoint at step $step,"; then return 0; fi
  if "$G" trace "$run" --episodes 10 --plot "$out/trace.tmp.png" > "$out/trace.tmp.txt" 2>&1; then
    grep -v '^wrote ' "$out/trace.tmp.txt" | sed "s|$HOME|~|g" > "$out/trace.txt"
    mv "$out/trace.tmp.png" "$out/trace.png"
  else
    echo "trace of $run failed, not recorded: $(tail -n 1 "$out/trace.tmp.txt")"
    rm -f "$out/trace.tmp.png"
  fi
  rm -f "$out/trace.tmp.txt"
}
# A run restarted after a lost machine against that machine's kept tables of the same run
# (campaign_lost/<machine>/<variant>/seed-<n>): repeats.txt says, per lost machine, whether the
# rows both have are equal (campaign_repeat_check.sh).
repeat_check() {
  local run=$1 out=$2 rel=$3 lost found=0
  for lost in "${CAMPAIGN_LOST:-$(dirname "$DST")/campaign_lost}"/*/"$rel"; do
    [ -f "$lost/metrics.csv" ] || continue
    [ $found = 1 ] || : > "$out/repeats.tmp"
    found=1
    { echo "== against ${lost#"$(dirname "$DST")"/}"; "$(dirname "$0")/campaign_repeat_check.sh" "$lost" "$run" || true; } >> "$out/repeats.tmp" 2>&1
  done
  if [ $found = 1 ]; then mv "$out/repeats.tmp" "$out/repeats.txt"; fi
}
# A finished run's trained networks without its replay (`goalspace snapshot --verify`: its last
# evaluation again from the snapshot, bit for bit), so that they outlive the machine; made once
# per finished run (again if the run was resumed to more steps).
snapshot_run() {
  local run=$1 out=$2 step have
  [ -f "$run/done" ] && [ -f "$run/checkpoint/meta.json" ] || return 0
  step=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["step"])' "$run/checkpoint/meta.json")
  have=$(python3 -c 'import json,sys
try: print(json.load(open(sys.argv[1]))["step"])
except Exception: print("none")' "$out/snapshot/meta.json")
  [ "$have" = "$step" ] && return 0
  if "$G" snapshot "$run" --out "$out" --verify > "$out/snapshot.tmp.txt" 2>&1; then
    sed "s|$HOME|~|g" "$out/snapshot.tmp.txt" > "$out/snapshot.txt"
    echo "snapshot of $run at $step: $(tail -n 1 "$out/snapshot.txt")"
  else
    echo "snapshot of $run failed, not recorded: $(tail -n 1 "$out/snapshot.tmp.txt")"
  fi
  rm -f "$out/snapshot.tmp.txt"
}
for run in "$SRC"/*/seed-*; do
  [ -f "$run/config.toml" ] || continue
  rel=${run#"$SRC"/}
  # A finished run in the evidence is never replaced by another run in its directory (a restart
  # after a lost machine): same run = same start of its first provenance segment.
  if [ -f "$DST/$rel/done" ]; then
    now=$(first_start "$run") was=$(first_start "$DST/$rel")
    if [ "$now" != "$was" ]; then
      echo "kept $DST/$rel: finished there, and $run is another run (first segment started $now, the kept one $was)"
      continue
    fi
  fi
  mkdir -p "$DST/$rel"
  for f in config.toml provenance.json eval.parquet eval.csv metrics.csv done; do
    if [ -f "$run/$f" ]; then cp "$run/$f" "$DST/$rel/$f"; fi
  done
  # A finished run resumed for more steps (a later stage) is unfinished again.
  [ -f "$run/done" ] || rm -f "$DST/$rel/done"
  score_repr "$run" "$DST/$rel"
  trace_run "$run" "$DST/$rel"
  repeat_check "$run" "$DST/$rel" "$rel"
  snapshot_run "$run" "$DST/$rel"
  n=$((n + 1))
done
echo "copied $n runs from $SRC"
# --window: each seed's mean success over its evaluations in the last 500k steps (5 at Ant Maze's
# 100k interval) beside the single evaluation at each milestone, and its paired differences
# (pairs_window.csv): norl seed 1 scored 0.96 at 2.9M and 0.58 at 3M.
"$G" analyze "$DST" --partial --pair xy,norl --at "${CAMPAIGN_AT:-1M,2M,3M}" --window "${CAMPAIGN_WINDOW:-500k}" \
  --out "$DST" | tee "$DST/analyze.txt"
# The same steps-until tables on the mean success of the last 3 evaluations (learned_by_smooth3.csv):
# one evaluation's success swings (norl seed 1 scored 0.68 at 1.7M, 0.00 at 1.8M), three in a row
# less so.
sm=$(mktemp -d)
"$G" analyze "$DST" --partial --pair xy,norl --at "${CAMPAIGN_AT:-1M,2M,3M}" --smooth 3 --no-figure --out "$sm" > "$sm/analyze.txt"
cp "$sm/learned_by.csv" "$DST/learned_by_smooth3.csv"
sed -n '/^steps until/,/^wrote /p' "$sm/analyze.txt" | grep -v '^wrote ' | tee -a "$DST/analyze.txt"
rm -rf "$sm"
# The campaign's table (issue 14) as markdown, from milestones.csv: per task and method, success at
# the headline goal at each milestone, next to HIRO's published best.
python3 - "$DST/milestones.csv" > "$DST/table.md" <<'PY'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
steps = sorted({int(r["step"]) for r in rows})
# A step count as analyze writes it: 550k, 1M, 2.9M.
name_k = lambda s: f"{s / 1e6:g}M" if s >= 1_000_000 else f"{s / 1e3:g}k"
name = name_k
print("| task | method | goal | " + " | ".join(name(s) for s in steps) + " | HIRO published (best in 10M) | commits |")
print("|---|---|---|" + "---|" * len(steps) + "---|---|")
groups = {}
for r in rows:
    groups.setdefault((r["env"], r["representation"], r["variant"]), []).append(r)
def cells(rs, pre, n):
    """One method's cells at each step from milestones.csv's `{pre}median`, `{pre}p30`, `{pre}p70`
    and seed count `n`: "runs end at" past the planned steps, "not reached" before them."""
    out = []
    planned = rs[0].get("planned_steps", "")
    for s in steps:
        r = next((r for r in rs if int(r["step"]) == s), None)
        if (r is None or r.get(pre + "median", "") == "") and planned and int(planned) < s:
            out.append(f"— (runs end at {name_k(int(planned))})")
        elif r is None or r.get(pre + "median", "") == "":
            out.append(f"not reached (0/{rs[0]['seeds']})")
        else:
            out.append(f"{float(r[pre + 'median']):.2f} [{float(r[pre + 'p30']):.2f}, {float(r[pre + 'p70']):.2f}] ({r[n]}/{r['seeds']})")
    return out
for (env, rep, var), rs in groups.items():
    hiro = f"{float(rs[0]['hiro_published_best_10m']):.2f} ± {float(rs[0]['hiro_sd']):.2f}" if rs[0]["hiro_published_best_10m"] else "—"
    method = rep if var == "default" else f"{rep} ({var})"
    commits = ", ".join(c[:7] for c in rs[0]["commits"].split())
    print(f"| {env} | {method} | {rs[0]['goal']} | " + " | ".join(cells(rs, "", "seeds_reached")) + f" | {hiro} | {commits} |")
print()
# The same per method from another measure's columns, under its own heading.
def measure_table(title, heads, pre):
    print(title)
    print()
    print("| task | method | goal | " + " | ".join(heads) + " |")
    print("|---|---|---|" + "---|" * len(steps))
    for (env, rep, var), rs in groups.items():
        method = rep if var == "default" else f"{rep} ({var})"
        print(f"| {env} | {method} | {rs[0]['goal']} | " + " | ".join(cells(rs, pre, pre + "seeds")) + " |")
    print()
measure_table("Each seed's best evaluation up to the step (HIRO's measure), median [p30, p70] over the seeds that reached it:",
              [f"best by {name(s)}" for s in steps], "best_")
window = next((int(r["window"]) for r in rows if r.get("window")), None)
if window:
    measure_table(f"Each seed's mean success over its evaluations in the last {name(window)} up to the step, "
                  "median [p30, p70] over the seeds that reached it:",
                  [f"mean in ({name(s - window) if s > window else '0'}, {name(s)}]" for s in steps], "window_")
print("Cells: median [p30, p70] over the seeds that reached the step (reached/seeds). "
      "The paper reports Figure 3 as curves only (Ours near the x,y oracle on the ant tasks, "
      "10 seeds, 10M steps); HIRO's numbers are its own goal space's best policy within 10M steps.")
print()
# How soon each goal was learned, from learned_by.csv (analyze: the first evaluation at ≥ 0.5) and
# learned_by_smooth3.csv (the first whose mean with the two before it is ≥ 0.5).
for name_csv, what in (("learned_by.csv", "success ≥ 0.5"),
                       ("learned_by_smooth3.csv", "the mean success of the last 3 evaluations ≥ 0.5")):
  try:
    learned = list(csv.DictReader(open(sys.argv[1].replace("milestones.csv", name_csv))))
  except FileNotFoundError:
    learned = []
  if learned:
    print(f"Steps until {what} at each evaluation goal (* the headline goal): the median over seeds, "
          "then each seed (>L: not learned by its last evaluation L; —: a run that has not learned yet could still move the median):")
    print()
    print("| task | method | goal | median | per seed |")
    print("|---|---|---|---|---|")
    by = {}
    for r in learned:
        by.setdefault((r["env"], r["representation"], r["variant"], r["goal"]), []).append(r)
    order = sorted(by, key=lambda k: (k[0], k[1], k[2], by[k][0]["headline"] != "true", k[3]))
    for key in order:
        rs = by[key]
        env, rep, var, goal = key
        star = "*" if rs[0]["headline"] == "true" else ""
        med = name_k(float(rs[0]["median_over_seeds"])) if rs[0]["median_over_seeds"] else "—"
        seeds = ", ".join(f"seed {r['seed']} " + (name_k(int(r["learned_at"])) if r["learned_at"] else f">{name_k(int(r['last_step']))}") for r in rs)
        method = rep if var == "default" else f"{rep} ({var})"
        print(f"| {env} | {method} | {goal}{star} | {med} | {seeds} |")
    print()
PY
echo "wrote $DST/table.md"
# Where every run of the manifest stands (state, steps, steps/s, time left), for the campaign's
# own directory only (another CAMPAIGN_DIR has no manifest here).
MANIFEST=${CAMPAIGN_MANIFEST:-}
[ -n "$MANIFEST" ] || [ $# -gt 0 ] || MANIFEST=experiments/campaign.toml
if [ -n "$MANIFEST" ]; then
  # shellcheck disable=SC2086  # CAMPAIGN_STATUS_ARGS: e.g. a stage's `--set train.steps=N`
  "$G" sweep status "$MANIFEST" ${CAMPAIGN_STATUS_ARGS:-} | sed "s|$HOME|~|g" | tee "$DST/status.txt"
fi
