#!/usr/bin/env bash
# The path filter alone and fused with every CNN+GRU that tools/table.sh
# trained into OUTDIR, on CONFIG's split; prints a Markdown table next to
# each network's own deployable error. Usage: tools/fused.sh CONFIG OUTDIR
# (after tools/table.sh CONFIG OUTDIR "..."). SET="NAME=VALUE ..." passes
# `--set` overrides of the filter (SET="turn_sigma=0": the field alone, as
# the tables measured before the turn cue). Build first:
# cargo build --release --bin magloc.
set -euo pipefail
config=$1; out=$2
magloc=${MAGLOC:-target/release/magloc}
sets=()
for kv in ${SET:-}; do sets+=(--set "$kv"); done
row() { # report.json, label columns
    python3 - "$@" <<'PY'
import json, sys
d = json.load(open(sys.argv[1])); o = d["overall"]
print(f"| {' | '.join(sys.argv[2:])} | {o['mean']:.2f} m | {o['median']:.2f} m | {o['p75']:.2f} m | {o['p90']:.2f} m |")
PY
}
echo "| model | channels | levels | reverse | CNN+GRU alone, mean | mean | median | p75 | p90 |"
echo "|---|---:|---|---|---:|---:|---:|---:|---:|"
"$magloc" pathfilter --config "$config" "${sets[@]}" --output "$out/pathfilter" > "$out/pathfilter.log" 2>&1
row "$out/pathfilter/report.json" "path filter alone" "-" "-" "-" "-"
for dir in "$out"/gru-c*-l*-r*; do
    [ -f "$dir/model.json" ] || continue
    name=$(basename "$dir")
    IFS=- read -r _ ch lv rev <<<"$name"
    alone=$(python3 -c 'import json,sys; print("%.2f m" % json.load(open(sys.argv[1]))["validation"]["overall"]["mean"])' "$dir/report.json")
    "$magloc" pathfilter --config "$config" "${sets[@]}" --model "$dir" --output "$dir-fused" > "$dir-fused.log" 2>&1
    row "$dir-fused/report.json" "CNN+GRU + path filter" "${ch#c}" "${lv#l}" "${rev#r}" "$alone"
done
