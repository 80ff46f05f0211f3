#!/usr/bin/env bash
# The protocols of the one-localiser issue, for the three localisers (the
# path filter, the floor localiser and the place filter), each from its
# weight file (`magloc export --config C --localiser L`) in the deployable
# mode, five start draws (`magloc eval --seed K` for K = 1..5), and which of the three
# the default file (`magloc export --config C`, the localiser chosen on the
# survey) holds, byte for byte:
#   - IPIN floor 0, reps 1-2 -> 3, as walked and played backwards
#     (`magloc backwards`: mirrored times, the gyroscope's rates negated),
#     and backwards facing the way walked (`--turned`: the device turned
#     half a turn about its up axis too);
#   - IPIN floor 0 rep 3 without a start (`eval --no-start`);
#   - IPIN floor 0, leave one route out: each trial's rep 3 with a map of
#     the other four trials' reps 1-2.
# The place filter's parameters are chosen on each survey when its weight
# file is made.
# Prints one line a protocol and localiser: the five means, their mean, and
# the median and p90 of the first draw.
#   tools/protocols.sh [MAGLOC] [OUTDIR]
# LOCALISERS="path floor places" (the default) picks which run; DEFAULT=0
# skips the default files.
set -euo pipefail
cd "$(dirname "$0")/.."
M=${1:-${CARGO_TARGET_DIR:-target}/release/magloc}
OUT=${2:-$(mktemp -d)}
DATA=${MAGLOC_DATA:-../shared/data}
IPIN="$DATA/ipin2023-track3/01 Logfiles/01 IPIN2023_T3_TrainingTrials (training)"
mkdir -p "$OUT"
LOCALISERS=${LOCALISERS:-path floor places}
DEFAULT=${DEFAULT:-1}

# Which of the localisers' files the default file of config $1 is, written
# as $2.mlw beside them.
chosen() {
    local c=$1 name=$2 loc
    "$M" export --config "$c" --output "$OUT/$name.mlw" 2>/dev/null | grep '^localiser:' | sed 's/^/  /' >&2
    for loc in $LOCALISERS; do
        if cmp -s "$OUT/$name.mlw" "$OUT/${name%-default}-$loc.mlw"; then
            echo "$loc"
            return
        fi
    done
    echo "none of: $LOCALISERS"
}

# A copy of configs/ipin-floor0.toml with the data root made absolute and
# sed expressions applied.
config() {
    local name=$1
    shift
    sed -e "s|^\[data\]|[data]\nroot = \"$(cd "$DATA" && pwd)\"|" "$@" configs/ipin-floor0.toml >"$OUT/$name.toml"
    echo "$OUT/$name.toml"
}

# "m1 .. m5 | mean (median, p90)" from the first draw's median and p90 and
# the five means.
summary() {
    local med=$1 p90=$2
    shift 2
    printf '%s ' "$@"
    printf '| mean %.2f m (median %.2f, p90 %.2f)\n' \
        "$(printf '%s\n' "$@" | awk '{s += $1} END {print s / NR}')" "$med" "$p90"
}

# Five start draws of `eval` on the traces given: "m1 m2 m3 m4 m5 | mean
# (median, p90 of draw 1)".
five() {
    local w=$1
    shift
    local means=() med p90
    for s in 1 2 3 4 5; do
        local row
        row=$("$M" eval --model "$w" --input "$@" --output "$OUT/eval" --seed "$s" 2>/dev/null | grep '^| all |')
        means+=("$(echo "$row" | awk -F'|' '{gsub(/ m/, "", $4); print $4 + 0}')")
        if [ "$s" = 1 ]; then
            med=$(echo "$row" | awk -F'|' '{gsub(/ m/, "", $5); print $5 + 0}')
            p90=$(echo "$row" | awk -F'|' '{gsub(/ m/, "", $7); print $7 + 0}')
        fi
    done
    summary "$med" "$p90" "${means[@]}"
}

# The map's origin: every IPIN floor 0 trace of these protocols is imported
# in the frame of the weight files (a file brings others into its own, but
# the protocol should not depend on that).
ORIGIN=49.461,11.110
"$M" import --format ipin --origin "$ORIGIN" --input "$IPIN"/IPIN2023_T3_TrainingTrial0?_repetition03.txt --output "$OUT/rep3" 2>/dev/null
"$M" backwards --input "$OUT"/rep3/*.mlt --output "$OUT/rep3-backwards" 2>/dev/null
"$M" backwards --turned --input "$OUT"/rep3/*.mlt --output "$OUT/rep3-turned" 2>/dev/null

for loc in $LOCALISERS; do
    c=$(config "floor0")
    "$M" export --config "$c" --localiser "$loc" --output "$OUT/floor0-$loc.mlw" >/dev/null 2>&1
    echo "ipin-floor0 reps 1-2 -> 3, $loc: $(five "$OUT/floor0-$loc.mlw" "$OUT"/rep3/*.mlt)"
    echo "ipin-floor0 reps 1-2 -> 3 played backwards, $loc: $(five "$OUT/floor0-$loc.mlw" "$OUT"/rep3-backwards/*.mlt)"
    echo "ipin-floor0 reps 1-2 -> 3 played backwards facing the way walked, $loc: $(five "$OUT/floor0-$loc.mlw" "$OUT"/rep3-turned/*.mlt)"
    echo "ipin-floor0 rep 3 without a start, $loc: $(five "$OUT/floor0-$loc.mlw" "$OUT"/rep3/*.mlt --no-start)"
done
if [ "$DEFAULT" = 1 ]; then
    echo "ipin-floor0 default file: $(chosen "$(config floor0)" floor0-default)"
fi

for t in 1 2 3 4 5; do
    others=$(for o in 1 2 3 4 5; do
        if [ "$o" != "$t" ]; then
            printf '"IPIN2023_T3_TrainingTrial0%s_repetition01.txt", "IPIN2023_T3_TrainingTrial0%s_repetition02.txt", ' "$o" "$o"
        fi
    done)
    for loc in $LOCALISERS; do
        c=$(config "lor$t" \
            -e "s|^train = .*|train = [${others%, }]|" \
            -e "s|^test = .*|test = [\"IPIN2023_T3_TrainingTrial0${t}_repetition03.txt\"]|")
        "$M" export --config "$c" --localiser "$loc" --output "$OUT/lor$t-$loc.mlw" >/dev/null 2>&1
        echo "ipin-floor0 leave route $t out, $loc: $(five "$OUT/lor$t-$loc.mlw" "$OUT/rep3/IPIN2023_T3_TrainingTrial0${t}_repetition03.mlt")"
    done
    if [ "$DEFAULT" = 1 ]; then
        echo "ipin-floor0 leave route $t out, default file: $(chosen "$OUT/lor$t.toml" "lor$t-default")"
    fi
done
