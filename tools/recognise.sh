#!/usr/bin/env bash
# The place recogniser (`magloc recognise`) on the one-localiser issue's
# protocols: for each config and each of three training seeds, the
# recogniser trained on the config's survey and written with the place
# filter (`recogniser.mlw`) and without it (`places.mlw`, byte for byte
# `magloc export --config C --localiser places`), then both files through
# `magloc eval` (the board's arithmetic) on the config's test walks: five
# start draws, and no start; for IPIN floor 0 also the test walks played
# backwards (`magloc backwards`).
# Prints the recogniser's own lines (its calibration on held-out survey
# walks, its skill on the test walks) and one line a protocol and file:
# the five means and their mean, or the no-start mean and the metres each
# walk went before it was within 2 m for good.
#   tools/recognise.sh [MAGLOC] [OUTDIR]
# CONFIGS="ipin-floor0 ipin-floor-2 sim-new-routes" (the default) and
# SEEDS="1 2 3" pick what runs (ILC's test walks are shorter than a
# window: `magloc eval` refuses them for the place filter). About 30
# minutes with a release build.
set -euo pipefail
cd "$(dirname "$0")/.."
M=${1:-${CARGO_TARGET_DIR:-target}/release/magloc}
OUT=${2:-$(mktemp -d)}
DATA=${MAGLOC_DATA:-../shared/data}
export MAGLOC_DATA=$DATA
CONFIGS=${CONFIGS:-ipin-floor0 ipin-floor-2 sim-new-routes}
SEEDS=${SEEDS:-1 2 3}
# More of `magloc recognise`'s arguments (for example `--levels true`).
ARGS=${ARGS:-}
mkdir -p "$OUT"

# "m1 .. m5 | mean" of five start draws of `eval` ($1: the file, $2: the
# config, the rest: eval's other arguments).
five() {
    local w=$1 c=$2 means=()
    shift 2
    for s in 1 2 3 4 5; do
        means+=("$("$M" eval --model "$w" --config "$c" "$@" --seed "$s" --output "$OUT/eval" 2>/dev/null |
            grep '^| all |' | awk -F'|' '{gsub(/ m/, "", $4); print $4 + 0}')")
    done
    printf '%s ' "${means[@]}"
    printf '| mean %.2f m\n' "$(printf '%s\n' "${means[@]}" | awk '{s += $1} END {print s / NR}')"
}

# The no-start mean and each walk's metres to within 2 m for good.
nostart() {
    local w=$1 c=$2 row good
    row=$("$M" eval --model "$w" --config "$c" --no-start --output "$OUT/eval" 2>/dev/null)
    good=$(echo "$row" | grep 'for good\|not within' | sed -e 's/.*after \([0-9.-]*\) m walked/\1/' -e 's/.*not within.*/never/' | paste -sd, -)
    printf '%.2f m; within 2 m for good after %s m\n' \
        "$(echo "$row" | grep '^| all |' | awk -F'|' '{gsub(/ m/, "", $4); print $4 + 0}')" "$good"
}

for name in $CONFIGS; do
    c=configs/$name.toml
    for seed in $SEEDS; do
        d=$OUT/$name-$seed
        echo "== $name, training seed $seed"
        # shellcheck disable=SC2086
        "$M" recognise --config "$c" --seed "$seed" --draws 1 --output "$d" $ARGS 2>/dev/null |
            grep -v '^    [0-9]' | grep -v 'place filter' | sed 's/^/  /'
        for f in places recogniser; do
            echo "  $name $f, five draws: $(five "$d/$f.mlw" "$c")"
            echo "  $name $f, no start: $(nostart "$d/$f.mlw" "$c")"
        done
        if [ "$name" = ipin-floor0 ]; then
            if [ ! -d "$OUT/rep3-backwards" ]; then
                IPIN="$DATA/ipin2023-track3/01 Logfiles/01 IPIN2023_T3_TrainingTrials (training)"
                "$M" import --format ipin --origin 49.461,11.110 --input "$IPIN"/IPIN2023_T3_TrainingTrial0?_repetition03.txt --output "$OUT/rep3" 2>/dev/null
                "$M" backwards --input "$OUT"/rep3/*.mlt --output "$OUT/rep3-backwards" 2>/dev/null
            fi
            for f in places recogniser; do
                means=()
                for s in 1 2 3 4 5; do
                    means+=("$("$M" eval --model "$d/$f.mlw" --input "$OUT"/rep3-backwards/*.mlt --seed "$s" --output "$OUT/eval" 2>/dev/null |
                        grep '^| all |' | awk -F'|' '{gsub(/ m/, "", $4); print $4 + 0}')")
                done
                printf '  %s %s, played backwards, five draws: %s| mean %.2f m\n' "$name" "$f" "$(printf '%s ' "${means[@]}")" \
                    "$(printf '%s\n' "${means[@]}" | awk '{s += $1} END {print s / NR}')"
            done
        fi
    done
done
