#!/usr/bin/env bash
# The floor localiser's table (docs/localisers.md, "Localising any walk"): each
# protocol with the field as the survey decides (auto), off and on, five
# start draws each; dead reckoning alone beside it; then the same with the
# filter's fixed motion noise (fit_motion = false). Prints the lines the
# table is made of.
#   tools/floor.sh [MAGLOC]
set -euo pipefail
M=${1:-${CARGO_TARGET_DIR:-target}/release/magloc}
for c in ilc-site2-f4 sim-new-routes sim-new-routes-tune ipin-floor0 ipin-floor-2; do
    for f in auto off on; do
        echo "== $c field=$f"
        "$M" localise --config "configs/$c.toml" --seeds 5 --set "field=\"$f\"" | grep -v "^  seed"
    done
done
for c in ilc-site2-f4 sim-new-routes ipin-floor0; do
    echo "== $c no start"
    "$M" localise --config "configs/$c.toml" --seeds 5 --no-start | grep "localiser ("
done
# The same with the filter's fixed motion noise (the table's brackets).
for c in ilc-site2-f4 sim-new-routes sim-new-routes-tune ipin-floor0 ipin-floor-2; do
    for f in auto off on; do
        echo "== $c field=$f fit_motion=false"
        "$M" localise --config "configs/$c.toml" --seeds 5 --set fit_motion=false --set "field=\"$f\"" | grep "localiser ("
    done
done
for c in ilc-site2-f4 sim-new-routes ipin-floor0; do
    echo "== $c no start fit_motion=false"
    "$M" localise --config "configs/$c.toml" --seeds 5 --no-start --set fit_motion=false | grep "localiser ("
done
