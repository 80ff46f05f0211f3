#!/usr/bin/env bash
# Runs the trainer over model kinds x channel sets on one config and prints a
# Markdown table of the deployable validation errors (from each run's
# report.json). Usage: tools/table.sh CONFIG OUTDIR "gru:9:true fc:9:false ..."
# (kind:channels:levels[:reverse]). Build first: cargo build --release --bin magloc.
set -euo pipefail
mkdir -p "$2"
config=$1; out=$2; runs=$3
magloc=${MAGLOC:-target/release/magloc}
echo "| model | channels | levels | reverse | mean | median | p75 | p90 | train time |"
echo "|---|---:|---|---|---:|---:|---:|---:|---:|"
for r in $runs; do
    IFS=: read -r kind ch lv rev <<<"$r"
    rev=${rev:-false}
    dir="$out/$kind-c$ch-l$lv-r$rev"
    args=(train --config "$config" --output "$dir" --kind "$kind" --channels "$ch" --levels "$lv")
    if [ "$rev" = true ]; then
        tmp=$(mktemp --suffix .toml); sed 's/^reverse = false/reverse = true/' "$config" > "$tmp"; args[2]=$tmp
    fi
    "$magloc" "${args[@]}" > "$dir.log" 2>&1 || { echo "| $kind | $ch | $lv | $rev | failed, see $dir.log |"; continue; }
    python3 - "$dir/report.json" "$kind" "$ch" "$lv" "$rev" <<'PY'
import json, sys
d = json.load(open(sys.argv[1])); o = d["validation"]["overall"]
print(f"| {sys.argv[2]} | {sys.argv[3]} | {sys.argv[4]} | {sys.argv[5]} | {o['mean']:.2f} m | {o['median']:.2f} m | {o['p75']:.2f} m | {o['p90']:.2f} m | {d['train_seconds']:.0f} s |")
PY
done
