#!/usr/bin/env bash
# The README's picture: ILC site2/F4's default weight file (`magloc export
# --config configs/ilc-site2-f4.toml`, the localiser its survey chooses)
# on two of its test walks, through the int8 pipeline as the board runs it
# (`magloc eval`, start draw 1): the true paths (black) and the estimates
# (red) over the floor map's walkable cells (grey), written to
# docs/paths-ilc-site2-f4.png; prints the walks' error line.
#   tools/picture.sh [MAGLOC]
set -euo pipefail
cd "$(dirname "$0")/.."
M=${1:-${CARGO_TARGET_DIR:-target}/release/magloc}
DATA=${MAGLOC_DATA:-../shared/data}
OUT=$(mktemp -d)
D="$DATA/indoor-location-competition-20-sample/data/site2/F4/path_data_files"
"$M" export --config configs/ilc-site2-f4.toml --output "$OUT/ilc.mlw" 2>&1 | grep '^localiser:' | cut -c1-60
"$M" import --format ilc --input "$D/5dd3ac7144333f00067aa670.txt" "$D/5dd3bbd627889b0006b76fcb.txt" \
    --output "$OUT/test" >/dev/null 2>&1
"$M" eval --model "$OUT/ilc.mlw" --input "$OUT"/test/*.mlt --output "$OUT/eval" --seed 1 2>/dev/null | grep '^| all |'
cp "$OUT/eval/paths.png" docs/paths-ilc-site2-f4.png
echo "docs/paths-ilc-site2-f4.png: $(wc -c <docs/paths-ilc-site2-f4.png) bytes"
