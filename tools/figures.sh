#!/usr/bin/env bash
# Regenerates a table of the README or of docs/ from its own commands and
# prints it; with --check, compares it with the page's copy of the table
# (between `<!-- figures:NAME -->` and `<!-- /figures:NAME -->`, on exactly
# one page of README.md and docs/*.md) and fails on any difference beyond
# the printed precision.
#
#   tools/figures.sh aalto|survey|protocols|building|survey-check|choice|results|board|floors|attitude|baselines|places|localise|int8|network|calibration|localisers|robots|simbuilding|reliability|ipinbuilding [--ci] [--check] [--data DIR] [--out DIR]
#
# aalto: the cross-sensor alignment table. The full run imports InvenSense,
#   Nexus and Trivisio sequences 1-5, trains configs/aalto-invensense.toml
#   (about 6 min here), exports it to int8, aligns Nexus and Trivisio on
#   their sequence 1 (first 60 s; linear and deep), evaluates every weight
#   file on sequence 5 with the host's int8 pipeline and runs each on the
#   QEMU board, whose CSV must be the host's. It also says whether the
#   trained weight file is byte for byte tests/fixtures/aalto-invensense.mlw.
#   --ci skips the training and uses that committed weight file, and runs
#   the board on three of the seven files (InvenSense, Nexus linear,
#   Trivisio linear): this is what .ci/run checks on every change.
#
# survey: the surveying advice of docs/your-building.md, measured: the
#   default weight file (`magloc export --config C`, the localiser the
#   survey chooses) against the number of passes over each route and the
#   share of the routes surveyed, located on walks kept back (`magloc eval
#   --seed K`, K = 1..5: the mean over the draws, the first draw's median
#   and p90): the simulator (seed 4, four routes walked four times,
#   every route's fourth pass the test) and IPIN floor 0 (repetition 3 of
#   all five trials the test). The release checklist runs it.
#
# protocols: the place filter on IPIN floor 0's protocols of the
#   one-localiser issue (`tools/protocols.sh` with LOCALISERS=places
#   DEFAULT=0: its weight file, five start draws; as walked, played
#   backwards, backwards facing the way walked, no start, each route left
#   out of the survey), about 4 minutes here. The release checklist runs it.
#
# building: a building's figures in docs/buildings.md: IPIN's three-floor
#   walk (trial 51 repetition 2, configs/ipin-building.toml, five start
#   draws), ILC site2's F4 + F5 file on both floors' test walks without a
#   start (the belief over both floors' maps), and the simulator's
#   building (configs/sim-building.toml: six visitors who ride the lift;
#   five start draws, and no start); each file `magloc export --config C`,
#   each figure `magloc eval`'s report.json. About 10 minutes here. The
#   release checklist runs it.
#
# survey-check: what `magloc survey-check --no-fit` says of the project's
#   surveys (docs/your-building.md, step 3): IPIN floor 0 walked twice and
#   once, ILC site2/F4 with its floor plan, and the guide's simulated survey
#   (seed 4, three routes) walked twice, once, and one route of three,
#   with the simulation's corridors as its plan. Under a minute with a
#   release binary; .ci/run checks it.
#
# choice: which localiser each config's default file holds, and each
#   candidate's survey error as `magloc export --config C` prints it
#   (docs/localisers.md, "Which localiser a config's default file holds"):
#   eight configs, about 6 minutes here. The release checklist runs it.
#
# results: the README's results table: every protocol's default file
#   through `magloc eval` from five start draws (IPIN floor 0's protocols
#   by tools/protocols.sh, for the place filter and the floor localiser),
#   dead reckoning (`magloc localise --seeds 5`) and IPIN floor 0's CNN+GRU
#   as the paper trains it (`magloc train`). About half an hour here. The
#   release checklist runs it. `results-table` renders the table again
#   from an earlier run's outputs under --out.
#
# board: the README's board table, `magloc budget` on IPIN floor 0's
#   default file (trial 2 rep 3, the NUCLEO's limits). Under 3 minutes with
#   the test build; .ci/run checks it.
#
# attitude, calibration, baselines, places: the attitude filter against the
#   phones' own orientation and the magnetometer's calibration
#   (docs/traces.md), the kNN yardsticks (docs/trainer.md) and
#   the surveys' maps of places (docs/localisers.md). Seconds each; .ci/run
#   checks them.
#
# reliability: the place recogniser's calibration on held-out survey walks
#   (docs/recogniser.md). About 4 minutes here. The release checklist runs
#   it.
#
# ipinbuilding: IPIN's building on its three-floor walk, with floor -2's
#   map and without (docs/buildings.md). About 4 minutes here. The release
#   checklist runs it.
#
# simbuilding: the simulator's building, place maps and floor maps
#   (docs/buildings.md). About 5 minutes here. The release checklist runs
#   it.
#
# robots: two simulated robots and one map, aligned (docs/alignment.md).
#   About 10 minutes here. The release checklist runs it.
#
# localisers: the three localisers on IPIN floor 0's protocols
#   (docs/localisers.md). About 12 minutes here. The release checklist
#   runs it.
#
# localise: dead reckoning and the floor localiser on the host, the motion
#   fitted and fixed (docs/localisers.md). About a minute here (a few with
#   the test build); .ci/run checks it.
#
# network: `magloc budget` on the committed CNN+GRU file with floor 0's
#   path filter (docs/int8.md). Seconds; .ci/run checks it.
#
# int8: float against int8 on IPIN floor 0 (docs/int8.md), the network
#   alone and fused with the path filter, on the host and the QEMU board.
#   About 12 minutes here. The release checklist runs it.
#
# floors: the floor on IPIN's three-floor walk, between reference points
#   and in transit (tools/floors.py; docs/buildings.md). About 2
#   minutes here. The release checklist runs it.
#
# MAGLOC (default target/release/magloc, or $CARGO_TARGET_DIR's) is the
# binary; build it first.
set -euo pipefail
cd "$(dirname "$0")/.."

table=${1:-}
shift || true
ci=false check=false data=../shared/data out=out/figures
while [ $# -gt 0 ]; do
    case $1 in
        --ci) ci=true ;;
        --check) check=true ;;
        --data) data=$2; shift ;;
        --out) out=$2; shift ;;
        *) echo "figures.sh: unknown argument $1" >&2; exit 2 ;;
    esac
    shift
done
target=${CARGO_TARGET_DIR:-target}
magloc=${MAGLOC:-$target/release/magloc}
[ -x "$magloc" ] || { echo "figures.sh: no magloc binary at $magloc (cargo build --release --bin magloc, or set MAGLOC)" >&2; exit 2; }

aalto() {
    local a=$data/aalto-solin2018-robot-magnetic/data o=$out/aalto
    mkdir -p "$o"
    rm -f "$o"/board-* "$o"/host-*
    for s in invensense nexus trivisio; do
        "$magloc" import --format aalto --input "$a/$s"/[1-5]-mag.csv --output "$o/$s" > "$o/import-$s.log" 2>&1
    done
    local gru=$o/gru.mlw fixture=tests/fixtures/aalto-invensense.mlw
    if $ci; then
        cp "$fixture" "$gru"
        echo "weights: the committed $fixture (--ci: not trained)" > "$o/weights.txt"
    else
        "$magloc" train --config configs/aalto-invensense.toml --output "$o/model" > "$o/train.log" 2>&1
        "$magloc" export --model "$o/model" --output "$gru" > "$o/export.log" 2>&1
        if cmp -s "$gru" "$fixture"; then
            echo "weights: trained and exported here, byte for byte $fixture" > "$o/weights.txt"
        else
            echo "weights: trained and exported here, NOT the committed $fixture" > "$o/weights.txt"
        fi
    fi
    local refs=("$o"/invensense/invensense-{1,2,3,4}.mlt)
    for s in nexus trivisio; do
        for m in linear deep; do
            "$magloc" align --reference "${refs[@]}" --target "$o/$s/$s-1.mlt" --from 0 --to 60 \
                --method $m --weights "$gru" --output "$o/gru-$s-$m.mlw" > "$o/align-$s-$m.log" 2>&1
        done
    done
    # name:weights:sensor, and whether the board runs it in --ci.
    local runs=(invensense:gru:invensense:ci nexus-none:gru:nexus:- nexus-linear:gru-nexus-linear:nexus:ci
        nexus-deep:gru-nexus-deep:nexus:- trivisio-none:gru:trivisio:- trivisio-linear:gru-trivisio-linear:trivisio:ci
        trivisio-deep:gru-trivisio-deep:trivisio:-)
    for r in "${runs[@]}"; do
        IFS=: read -r name w s board <<<"$r"
        local trace=$o/$s/$s-5.mlt
        "$magloc" eval --model "$o/$w.mlw" --input "$trace" --output "$o/ev-$name" > "$o/ev-$name.log" 2>&1
        "$magloc" predict --model "$o/$w.mlw" --input "$trace" --output "$o/host-$name.csv" 2> "$o/host-$name.log"
        if ! $ci || [ "$board" = ci ]; then
            "$magloc" qemu --weights "$o/$w.mlw" --trace "$trace" --output "$o/board-$name.csv" > "$o/board-$name.log" 2>&1
            if cmp -s "$o/host-$name.csv" "$o/board-$name.csv"; then echo same > "$o/board-$name.cmp"; else echo differs > "$o/board-$name.cmp"; fi
        fi
    done
    python3 - "$o" <<'PY'
import json, os, re, sys
o = sys.argv[1]
def mean(name):
    return json.load(open(f"{o}/ev-{name}/report.json"))["overall"]
def board(name):
    log = f"{o}/board-{name}.log"
    if not os.path.exists(log):
        return "-"
    m = re.search(r"board \(QEMU\): mean error ([0-9.]+) m", open(log).read())
    same = open(f"{o}/board-{name}.cmp").read().strip()
    if not m:
        return "failed"
    return f"{float(m.group(1)):.2f} m ({'= host' if same == 'same' else 'NOT the host'})"
def resid(s, m):
    r = json.load(open(f"{o}/gru-{s}-{m}.mlw".replace(".mlw", ".json")))
    return r["residual_held_out"]["before"], r["residual_held_out"]["after"], r["method"]
n = mean("invensense")["n"]
print(f"| sequence 5 ({n} positions), int8 weight file | residual before -> after (held out, RMS) | no alignment | linear | deep | board (QEMU): none / linear / deep |")
print("|---|---|---:|---:|---:|---|")
print(f"| InvenSense (the map's own sensor) | - | {mean('invensense')['mean']:.2f} m | - | - | {board('invensense')} |")
for s, label in (("nexus", "Nexus 5"), ("trivisio", "Trivisio (other units)")):
    b, a, what = resid(s, "linear")
    _, d, _ = resid(s, "deep")
    cells = [f"{mean(f'{s}-{m}')['mean']:.2f} m" for m in ("none", "linear", "deep")]
    boards = " / ".join(board(f"{s}-{m}") for m in ("none", "linear", "deep"))
    print(f"| {label} | {b:.2f} -> {a:.2f} ({what}), {d:.2f} (deep) | {' | '.join(cells)} | {boards} |")
PY
    cat "$o/weights.txt"
}

# A copy of config $1 written to $2, its train patterns $3 (a TOML list;
# "-" or none keeps the config's) and its data root $4 (absolute; none
# keeps the config's).
config_copy() {
    python3 - "$@" <<'PY'
import re, sys
src, out = sys.argv[1:3]
train = sys.argv[3] if len(sys.argv) > 3 else "-"
root = sys.argv[4] if len(sys.argv) > 4 else None
text = open(src).read()
if root is not None:
    text = text.replace("[data]\n", f'[data]\nroot = "{root}"\n', 1)
if train != "-":
    text, n = re.subn(r"(?m)^train = .*$", lambda _: f"train = {train}", text)
    assert n == 1, f"{src}: one train line expected"
open(out, "w").write(text)
PY
}

# One survey's row: a config made from $4 with the train patterns $5, its
# default file, and that file's errors on the test walks (the rest: eval's
# --input and --format).
survey_row() {
    local o=$1 label=$2 what=$3 base=$4 train=$5
    shift 5
    local name chose
    name=$(printf '%s-%s' "$label" "$what" | tr -c 'a-zA-Z0-9' '-')
    config_copy "$base" "$o/$name.toml" "$train"
    "$magloc" export --config "$o/$name.toml" --output "$o/$name.mlw" > "$o/$name-export.log" 2>&1
    chose=$(grep -o '^localiser: [a-z]*' "$o/$name-export.log" | head -1 | cut -d' ' -f2)
    case $chose in
        places) chose="place filter" ;; path) chose="path filter" ;; floor) chose="floor localiser" ;;
    esac
    local seed
    for seed in 1 2 3 4 5; do
        "$magloc" eval --model "$o/$name.mlw" "$@" --output "$o/ev-$name-$seed" --seed $seed > "$o/ev-$name-$seed.log" 2>&1
    done
    # The mean over the five start draws, the first draw's median and p90.
    python3 - "$o/ev-$name" "$label" "$what" "$chose" <<'PY'
import json, sys
ev, label, what, chose = sys.argv[1:5]
r = [json.load(open(f"{ev}-{k}/report.json"))["overall"] for k in range(1, 6)]
mean = sum(x["mean"] for x in r) / len(r)
print(f"| {label} | {what} | {chose.strip()} | {mean:.2f} m ({r[0]['median']:.2f}, {r[0]['p90']:.2f}) |")
PY
}

survey() {
    local o=$out/survey
    mkdir -p "$o"
    # The simulator's walks, read as a user's recordings are (format mlt).
    "$magloc" simulate --seed 4 --walkers 4 --robots 0 --repeats 4 --output "$o/sim" > "$o/simulate.log" 2>&1
    printf '%s\n' 'name = "survey-sim"' \
        'defaults = ["features", "model", "train", "filter", "floor"]' '[data]' 'format = "mlt"' \
        "root = \"$(cd "$o" && pwd)\"" 'dir = "sim"' 'train = []' 'test = ["walk0?-rep04.mlt"]' \
        'rate = 50.0' > "$o/sim-base.toml"
    local simtest=("$o"/sim/walk0?-rep04.mlt)
    local ipin_dir="$data/ipin2023-track3/01 Logfiles/01 IPIN2023_T3_TrainingTrials (training)"
    local ipintest=("$ipin_dir"/IPIN2023_T3_TrainingTrial0?_repetition03.txt)
    local root
    root=$(cd "$data" && pwd)
    config_copy configs/ipin-floor0.toml "$o/ipin-base.toml" - "$root"
    echo "| survey | what it covers | default file | walks kept back: mean (median, p90) |"
    echo "|---|---|---|---:|"
    # The TOML list of the file names NAME (a printf format of the route or
    # trial and the repetition) gives for each route R (a digit of ROUTES)
    # and each repetition K: `files NAME ROUTES K...`.
    files() {
        local name=$1 r k out=()
        for r in $(fold -w1 <<<"$2"); do
            for k in "${@:3}"; do out+=("$(printf "$name" "$r" "$k")"); done
        done
        printf '"%s", ' "${out[@]}" | sed 's/, $//; s/^/[/; s/$/]/'
    }
    sim() { files 'walk0%s-rep0%s.mlt' "$@"; }
    ipin() { files 'IPIN2023_T3_TrainingTrial0%s_repetition0%s.txt' "$@"; }
    local s="simulator, 4 routes" c="simulator, 2 passes"
    survey_row "$o" "$s" "1 pass" "$o/sim-base.toml" "$(sim 0123 1)" --input "${simtest[@]}"
    survey_row "$o" "$s" "2 passes" "$o/sim-base.toml" "$(sim 0123 1 2)" --input "${simtest[@]}"
    survey_row "$o" "$s" "3 passes" "$o/sim-base.toml" "$(sim 0123 1 2 3)" --input "${simtest[@]}"
    survey_row "$o" "$c" "1 route of 4" "$o/sim-base.toml" "$(sim 0 1 2)" --input "${simtest[@]}"
    survey_row "$o" "$c" "2 routes of 4" "$o/sim-base.toml" "$(sim 01 1 2)" --input "${simtest[@]}"
    survey_row "$o" "$c" "3 routes of 4" "$o/sim-base.toml" "$(sim 012 1 2)" --input "${simtest[@]}"
    local i="IPIN floor 0, 5 trials" j="IPIN floor 0, 2 passes"
    survey_row "$o" "$i" "1 pass (repetition 1)" "$o/ipin-base.toml" "$(ipin 12345 1)" --format ipin --input "${ipintest[@]}"
    survey_row "$o" "$i" "2 passes (repetitions 1-2)" "$o/ipin-base.toml" "$(ipin 12345 1 2)" --format ipin --input "${ipintest[@]}"
    survey_row "$o" "$j" "trials 1-3 of 5" "$o/ipin-base.toml" "$(ipin 123 1 2)" --format ipin --input "${ipintest[@]}"
    survey_row "$o" "$j" "trials 1-4 of 5" "$o/ipin-base.toml" "$(ipin 1234 1 2)" --format ipin --input "${ipintest[@]}"
}

protocols() {
    local o=$out/protocols
    mkdir -p "$o"
    LOCALISERS=places DEFAULT=0 MAGLOC_DATA=$data tools/protocols.sh "$magloc" "$o" > "$o/protocols.log"
    echo "| IPIN floor 0, the place filter's weight file | five start draws | mean (median, p90 of draw 1) |"
    echo "|---|---|---:|"
    python3 - "$o/protocols.log" <<'PY'
import re, sys
names = [
    ("reps 1-2 -> 3, places:", "reps 1-2 -> 3"),
    ("reps 1-2 -> 3 played backwards, places:", "the same played backwards (the phone facing the survey's way)"),
    ("reps 1-2 -> 3 played backwards facing the way walked, places:", "the same played backwards facing the way walked"),
    ("rep 3 without a start, places:", "rep 3 without a start"),
] + [(f"leave route {r} out, places:", f"route {r} left out of the survey") for r in range(1, 6)]
lines = open(sys.argv[1]).read().splitlines()
for key, label in names:
    line = next(l for l in lines if l.startswith("ipin-floor0 " + key))
    draws, rest = line.split(key, 1)[1].split("|")
    m = re.search(r"mean ([0-9.]+) m \(median ([0-9.]+), p90 ([0-9.]+)\)", rest)
    d = " ".join(f"{float(v):.2f}" for v in draws.split())
    print(f"| {label} | {d} | {m.group(1)} m ({m.group(2)}, {m.group(3)}) |")
PY
}

building() {
    local o=$out/building
    mkdir -p "$o"
    "$magloc" export --config configs/ipin-building.toml --output "$o/ipin.mlw" > "$o/export-ipin.log" 2>&1
    "$magloc" export --config configs/ilc-site2-building.toml --output "$o/ilc.mlw" > "$o/export-ilc.log" 2>&1
    "$magloc" export --config configs/sim-building.toml --output "$o/sim.mlw" > "$o/export-sim.log" 2>&1
    local t51="$data/ipin2023-track3/multi-floor/IPIN2023_T3_TrainingTrial51_repetition02.txt"
    for k in 1 2 3 4 5; do
        "$magloc" eval --model "$o/ipin.mlw" --format ipin --input "$t51" --seed "$k" --output "$o/t51-$k" > "$o/t51-$k.log" 2>&1
        "$magloc" eval --model "$o/sim.mlw" --config configs/sim-building.toml --seed "$k" --output "$o/sim-$k" > "$o/sim-$k.log" 2>&1
    done
    for f in f4 f5; do
        "$magloc" eval --model "$o/ilc.mlw" --config "configs/ilc-site2-$f.toml" --no-start --output "$o/ilc-$f" > "$o/ilc-$f.log" 2>&1
    done
    "$magloc" eval --model "$o/sim.mlw" --config configs/sim-building.toml --no-start --output "$o/sim-none" > "$o/sim-none.log" 2>&1
    python3 - "$o" <<'PY'
import json, sys
o = sys.argv[1]
def floors(*runs):
    return [json.load(open(f"{o}/{r}/report.json"))["floors"] for r in runs]
def row(label, runs):
    fs = floors(*runs)
    first = fs[0]
    share = 100 * first["right"] / first["scored"]
    end = f"{first['walks_right_at_end']} of {first['walks']}"
    errs = " ".join(f"{f['error_on_right_m']:.2f}" for f in fs)
    b, a = first["before_change"], first["after_change"]
    change = f"{b[1]:.2f} / {a[1]:.2f} m" if a[0] > 0 else "-"
    print(f"| {label} | {share:.1f}% | {end} | {errs} m | {change} |")
def pooled(label, runs):
    fs = floors(*runs)
    right, scored = sum(f["right"] for f in fs), sum(f["scored"] for f in fs)
    end = f"{sum(f['walks_right_at_end'] for f in fs)} of {sum(f['walks'] for f in fs)}"
    err = sum(f["error_on_right_m"] * f["right"] for f in fs) / max(right, 1)
    print(f"| {label} | {100 * right / scored:.1f}% | {end} | {err:.2f} m | - |")
print("| protocol | the right floor (draw 1) | at the walk's end (draw 1) | error on the right floor, draws 1-5 | before / after the walk's first floor change (draw 1) |")
print("|---|---:|---:|---:|---:|")
row("IPIN trial 51 rep 2 (`configs/ipin-building.toml`: floors 0 and -2 mapped), a noisy start", [f"t51-{k}" for k in range(1, 6)])
pooled("ILC site2 F4 + F5 (`configs/ilc-site2-building.toml`), both floors' test walks, no start", ["ilc-f4", "ilc-f5"])
row("simulator building (`configs/sim-building.toml`), the six visitors, a noisy start", [f"sim-{k}" for k in range(1, 6)])
row("the same, no start", ["sim-none"])
PY
}

# The mean of five start draws of `magloc eval` of weight file $2 (the rest:
# eval's walks), each draw's report in $1-K; prints nothing (results reads
# the reports).
five_draws() {
    local ev=$1 w=$2 k
    shift 2
    for k in 1 2 3 4 5; do
        "$magloc" eval --model "$w" "$@" --seed "$k" --output "$ev-$k" > "$ev-$k.log" 2>&1
    done
}

results() {
    local o=$out/results c
    mkdir -p "$o"
    # The configs as they are, their recordings under --data.
    local MAGLOC_DATA
    MAGLOC_DATA=$(cd "$data" && pwd)
    export MAGLOC_DATA
    # The IPIN floor 0 protocols (as walked, backwards, no start, each route
    # left out) for the place filter and the floor localiser, and which the
    # default file holds.
    LOCALISERS="places floor" DEFAULT=1 tools/protocols.sh "$magloc" "$o/protocols" > "$o/protocols.log" 2> "$o/protocols.err"
    # Each single-floor config's default file on its test walks, and dead
    # reckoning from the same noise (`magloc localise`).
    for c in ipin-floor-2 ilc-site2-f4 ilc-site2-f5 sim-new-routes aalto-invensense; do
        "$magloc" export --config "configs/$c.toml" --output "$o/$c.mlw" > "$o/export-$c.log" 2>&1
        five_draws "$o/ev-$c" "$o/$c.mlw" --config "configs/$c.toml"
        if [ "$c" != aalto-invensense ]; then
            "$magloc" localise --config "configs/$c.toml" --seeds 5 > "$o/dr-$c.log" 2>&1
        fi
    done
    "$magloc" localise --config configs/ipin-floor0.toml --seeds 5 > "$o/dr-ipin-floor0.log" 2>&1
    # The paper's network: IPIN floor 0's CNN+GRU as the config trains it
    # (about 8 minutes here), and the Aalto robots' (the committed int8
    # file that `tools/figures.sh aalto` trains and checks).
    "$magloc" train --config configs/ipin-floor0.toml --output "$o/net-ipin-floor0" > "$o/net-ipin-floor0.log" 2>&1
    "$magloc" eval --model tests/fixtures/aalto-invensense.mlw --config configs/aalto-invensense.toml --output "$o/net-aalto" > "$o/net-aalto.log" 2>&1
    # Buildings: IPIN's three-floor walk; ILC's F4 + F5 file, each floor's
    # walks from a start on it and without a start; the simulator's.
    "$magloc" export --config configs/ipin-building.toml --output "$o/ipin-building.mlw" > "$o/export-ipin-building.log" 2>&1
    "$magloc" export --config configs/ilc-site2-building.toml --output "$o/ilc-building.mlw" > "$o/export-ilc-building.log" 2>&1
    "$magloc" export --config configs/sim-building.toml --output "$o/sim-building.mlw" > "$o/export-sim-building.log" 2>&1
    five_draws "$o/ev-t51" "$o/ipin-building.mlw" --format ipin --input "$data/ipin2023-track3/multi-floor/IPIN2023_T3_TrainingTrial51_repetition02.txt"
    five_draws "$o/ev-sim-building" "$o/sim-building.mlw" --config configs/sim-building.toml
    for c in f4 f5; do
        five_draws "$o/ev-ilc-building-$c" "$o/ilc-building.mlw" --config "configs/ilc-site2-$c.toml"
        "$magloc" eval --model "$o/ilc-building.mlw" --config "configs/ilc-site2-$c.toml" --no-start --output "$o/ev-ilc-building-$c-none" > "$o/ev-ilc-building-$c-none.log" 2>&1
    done
    results_table "$o"
}

# The README's results table from the runs of `results` in $1.
results_table() {
    python3 - "$1" <<'PY'
import json, re, sys
o = sys.argv[1]
proto = open(f"{o}/protocols.log").read().splitlines()
def chosen(log):
    m = re.search(r"^localiser: ([a-z]+)", open(log).read(), re.M)
    return {"places": "place filter", "path": "path filter", "floor": "floor localiser"}[m.group(1)]
def report(run):
    return json.load(open(f"{o}/{run}/report.json"))
def five(run):
    """Mean of the five draws (median, p90 of the first)."""
    r = [report(f"{run}-{k}")["overall"] for k in range(1, 6)]
    return f"**{sum(x['mean'] for x in r) / 5:.2f} m** ({r[0]['median']:.2f}, {r[0]['p90']:.2f})"
def dr(c):
    m = re.search(r"dead reckoning alone \(noisy start, 5 seeds\): mean ([0-9.]+) m", open(f"{o}/dr-{c}.log").read())
    return f"{float(m.group(1)):.2f} m"
def proto_line(key):
    line = next(l for l in proto if l.startswith("ipin-floor0 " + key))
    draws, rest = line.split(key, 1)[1].split("|")
    return [float(v) for v in draws.split()], re.search(r"mean ([0-9.]+) m \(median ([0-9.]+), p90 ([0-9.]+)\)", rest)
def proto_cell(key):
    _, m = proto_line(key)
    return f"**{m.group(1)} m** ({m.group(2)}, {m.group(3)})"
default = {"places": "place filter", "floor": "floor localiser"}
f0 = default[next(l for l in proto if l.startswith("ipin-floor0 default file:")).split(": ")[1]]
short = "places" if f0 == "place filter" else "floor"
net = json.load(open(f"{o}/net-ipin-floor0/report.json"))["validation"]["overall"]["mean"]
print("| protocol | magloc: mean (median, p90) | its localiser | dead reckoning alone | the paper's CNN+GRU | the command (W: the config's default file) |")
print("|---|---:|---|---:|---:|---|")
def ev(c):
    return f"`magloc eval --model W --config configs/{c}.toml --seed K`"
P = "`tools/protocols.sh`"
print(f"| IPIN floor 0, reps 1-2 -> 3 | {proto_cell(f'reps 1-2 -> 3, {short}:')} | {f0} | {dr('ipin-floor0')} | {net:.2f} m | {P} |")
print(f"| the same walks played backwards (the phone facing the survey's way) | {proto_cell(f'reps 1-2 -> 3 played backwards, {short}:')} | {f0} | | | {P} |")
print(f"| the same walks played backwards, facing the way walked | {proto_cell(f'reps 1-2 -> 3 played backwards facing the way walked, {short}:')} | {f0} | | | {P} |")
print(f"| IPIN floor 0 rep 3, no start | {proto_cell(f'rep 3 without a start, {short}:')} | {f0} | | | {P} |")
for r in range(1, 6):
    d = next(l for l in proto if l.startswith(f"ipin-floor0 leave route {r} out, default file:")).split(": ")[1]
    other = "floor" if d == "places" else "places"
    _, m = proto_line(f"leave route {r} out, {d}:")
    _, n = proto_line(f"leave route {r} out, {other}:")
    print(f"| IPIN floor 0, route {r} left out of the survey | **{m.group(1)} m** ({m.group(2)}, {m.group(3)}) | {default[d]} (the {default[other]}: {n.group(1)} m) | | | {P} |")
print(f"| IPIN floor -2, reps 1-2 -> 3 | {five('ev-ipin-floor-2')} | {chosen(o + '/export-ipin-floor-2.log')} | {dr('ipin-floor-2')} | | {ev('ipin-floor-2')} |")
for c, label in (("ilc-site2-f4", "ILC site2/F4, every 4th walk"), ("ilc-site2-f5", "ILC site2/F5, every 4th walk")):
    print(f"| {label} | {five('ev-' + c)} | {chosen(o + '/export-' + c + '.log')} | {dr(c)} | | {ev(c)} |")
print(f"| simulator, new routes incl. backwards | {five('ev-sim-new-routes')} | {chosen(o + '/export-sim-new-routes.log')} | {dr('sim-new-routes')} | | {ev('sim-new-routes')} |")
aalto = report("net-aalto")["overall"]["mean"]
print(f"| Aalto InvenSense robots, sequence 5 | {five('ev-aalto-invensense')} | {chosen(o + '/export-aalto-invensense.log')} | (no steps) | {aalto:.2f} m (int8) | {ev('aalto-invensense')} |")
def floors(run):
    return report(run)["floors"]
fs = [floors(f"ev-t51-{k}") for k in range(1, 6)]
print(f"| IPIN trial 51 rep 2: three floors, two mapped (`configs/ipin-building.toml`), on the right floor | **{sum(f['error_on_right_m'] for f in fs) / 5:.2f} m**, the right floor at {100 * fs[0]['right'] / fs[0]['scored']:.1f}% | {chosen(o + '/export-ipin-building.log')} | | | `magloc eval --model W --format ipin --input T --seed K` |")
for c, label in (("f4", "F4"), ("f5", "F5")):
    print(f"| ILC site2 F4 + F5 in one file (`configs/ilc-site2-building.toml`), {label}'s walks started on {label} | {five('ev-ilc-building-' + c)} | {chosen(o + '/export-ilc-building.log')} | | | {ev('ilc-site2-' + c)} |")
n = [floors(f"ev-ilc-building-{c}-none") for c in ("f4", "f5")]
right, walks = sum(f["walks_right_at_end"] for f in n), sum(f["walks"] for f in n)
print(f"| ILC site2 F4 + F5, no start: the right floor at the walk's end | {right} of {walks} walks | {chosen(o + '/export-ilc-building.log')} | | | `magloc eval --model W --config configs/ilc-site2-fN.toml --no-start` for N = 4, 5 |")
fs = [floors(f"ev-sim-building-{k}") for k in range(1, 6)]
print(f"| simulator building: three floors, a lift (`configs/sim-building.toml`), on the right floor | **{sum(f['error_on_right_m'] for f in fs) / 5:.2f} m**, the right floor at {100 * fs[0]['right'] / fs[0]['scored']:.1f}% | {chosen(o + '/export-sim-building.log')} | | | {ev('sim-building')} |")
PY
}

# The board's budgets as `magloc budget` prints them: IPIN floor 0's
# default file on trial 2 rep 3, the NUCLEO-F401RE's limits, the QEMU
# board's instructions under -icount (exact). Under a minute once the
# firmware is built; .ci/run checks it.
board() {
    local o=$out/board
    mkdir -p "$o"
    MAGLOC_DATA=$(cd "$data" && pwd) "$magloc" export --config configs/ipin-floor0.toml --output "$o/ipin-floor0.mlw" > "$o/export.log" 2>&1
    budget_table "$o" "$o/ipin-floor0.mlw" --board nucleo
}

# `magloc budget`'s table for weight file $2 on IPIN trial 2 rep 3 (its
# log in $1/budget.log; the rest: budget's arguments).
budget_table() {
    local o=$1 w=$2
    shift 2
    "$magloc" budget --weights "$w" --format ipin "$@" \
        --trace "$data/ipin2023-track3/01 Logfiles/01 IPIN2023_T3_TrainingTrials (training)/IPIN2023_T3_TrainingTrial02_repetition03.txt" \
        > "$o/budget.log" 2>&1
    grep '^|' "$o/budget.log"
}

# The floor on IPIN's three-floor walk between reference points and in
# transit (docs/buildings.md): configs/ipin-building.toml's file,
# `magloc eval --seed 1` on trial 51 rep 2, split by tools/floors.py.
# About 2 minutes here.
floors() {
    local o=$out/floors
    mkdir -p "$o"
    local t51="$data/ipin2023-track3/multi-floor/IPIN2023_T3_TrainingTrial51_repetition02.txt"
    MAGLOC_DATA=$(cd "$data" && pwd) "$magloc" export --config configs/ipin-building.toml --output "$o/ipin.mlw" > "$o/export.log" 2>&1
    "$magloc" eval --model "$o/ipin.mlw" --format ipin --input "$t51" --seed 1 --output "$o/t51" > "$o/t51.log" 2>&1
    python3 tools/floors.py "$o/t51/predictions.csv" "$t51" > "$o/floors.log"
    python3 - "$o/floors.log" <<'PY'
import re, sys
text = open(sys.argv[1]).read()
print("| windows | of them | on the truth's floor |")
print("|---|---:|---:|")
for key, label in (("between points on one floor", "between two reference points on one floor"),
                   ("in transit between floors", "in transit between reference points on two floors"),
                   ("every window", "every window")):
    m = re.search(rf"^{key}: (\d+) windows, on the truth's floor (\d+) \(([0-9.]+)%\)", text, re.M)
    print(f"| {label} | {m.group(1)} | {m.group(2)} ({m.group(3)}%) |")
m = re.search(r"^the best fixed height thresholds with hindsight \((-?[0-9.]+) m, (-?[0-9.]+) m\): (\d+) of (\d+) \(([0-9.]+)%\)", text, re.M)
print(f"| the best two fixed height thresholds, chosen with hindsight on this walk ({m.group(1)} m, {m.group(2)} m): a bound for any rule that reads the height alone, not a method | {m.group(4)} | {m.group(3)} ({m.group(5)}%) |")
PY
}

# The attitude filter against the phones' own orientation
# (docs/traces.md): `magloc attitude` on every IPIN walk of floors 0 and -2,
# ILC site2/F4's walks, and the simulator's walkers (seed 1, where the
# truth is known). Seconds; .ci/run checks it.
attitude() {
    local o=$out/attitude
    mkdir -p "$o"
    local ipin="$data/ipin2023-track3/01 Logfiles/01 IPIN2023_T3_TrainingTrials (training)"
    rm -rf "$o/ipin" "$o/ilc" "$o/sim"
    "$magloc" import --format ipin --input "$ipin"/*.txt --output "$o/ipin" > "$o/import-ipin.log" 2>&1
    "$magloc" import --format ilc --input "$data"/indoor-location-competition-20-sample/data/site2/F4/path_data_files/*.txt --output "$o/ilc" > "$o/import-ilc.log" 2>&1
    "$magloc" simulate --seed 1 --output "$o/sim" > "$o/simulate.log" 2>&1
    echo "| data | filter | samples | tilt median | tilt p95 | heading median | heading p95 |"
    echo "|---|---|---:|---:|---:|---:|---:|"
    local label set
    for set in "ipin:IPIN (21 walks):ipin/*.mlt" "ilc:ILC (26 walks):ilc/*.mlt" "sim:simulator, seed 1 (truth):sim/walk*.mlt"; do
        IFS=: read -r _ label glob <<<"$set"
        # shellcheck disable=SC2086
        "$magloc" attitude $(cd "$o" && printf "$o/%s " $glob) > "$o/${set%%:*}.log"
        python3 - "$o/${set%%:*}.log" "$label" <<'PY'
import sys
label = sys.argv[2]
for line in open(sys.argv[1]):
    c = [x.strip() for x in line.strip().strip("|").split("|")]
    if c[0] != "all":
        continue
    kind = "6-axis (acc + gyro)" if c[1].startswith("6-axis") else "9-axis (+ mag heading)"
    print(f"| {label} | {kind} | {int(c[2]):,} | {' | '.join(c[3:])} |")
PY
    done
}

# The yardsticks of docs/trainer.md: `magloc baseline --config C` (kNN on
# |m| and on the world-frame levels, and the training mean) on the data
# README's protocols. Seconds; .ci/run checks it.
baselines() {
    local o=$out/baselines c
    mkdir -p "$o"
    echo "| protocol | kNN on \|m\| mean / median | kNN on world-frame levels mean / median | predict the mean |"
    echo "|---|---|---|---|"
    for c in "ipin-floor0:IPIN floor 0 (reps 1-2 -> 3)" "ipin-floor-2:IPIN floor -2 (trials 21-22)" \
        "aalto-invensense:Aalto InvenSense 1-4 -> 5" "ilc-site2-f4:ILC site2/F4 (every 4th test)"; do
        MAGLOC_DATA=$(cd "$data" && pwd) "$magloc" baseline --config "configs/${c%%:*}.toml" > "$o/${c%%:*}.log" 2>&1
        python3 - "$o/${c%%:*}.log" "${c#*:}" <<'PY'
import re, sys
text, label = open(sys.argv[1]).read(), sys.argv[2]
def row(key):
    m = re.search(rf"^\| {re.escape(key)} \| ([0-9.]+ m) \| ([0-9.]+ m) \|", text, re.M)
    return m.group(1), m.group(2)
a, b, c = row("kNN (k=1) on |m|"), row("kNN (k=1) on world-frame levels"), row("predict the training mean")
print(f"| {label} | {a[0]} / {a[1]} | {b[0]} / {b[1]} | {c[0]} |")
PY
    done
}

# The map of places each survey makes (docs/localisers.md, "A map of
# places"): `magloc places --config C` (visits every 0.5 m pooled within
# 0.5 m), beside the path filter's nodes of passes of the same survey.
# Seconds; .ci/run checks it.
places() {
    local o=$out/places root
    mkdir -p "$o"
    root=$(cd "$data" && pwd)
    config_copy configs/ipin-floor0.toml "$o/f0.toml" - "$root"
    config_copy configs/ipin-floor0.toml "$o/f0-all.toml" '["IPIN2023_T3_TrainingTrial0?_repetition0?.txt"]' "$root"
    sed -i -e 's/^block = .*/block = 10/' -e 's/^test = .*/test = ["IPIN2023_T3_TrainingTrial21_repetition03.txt"]/' "$o/f0-all.toml"
    config_copy configs/ipin-floor-2.toml "$o/f-2.toml" - "$root"
    config_copy configs/ilc-site2-f4.toml "$o/ilc.toml" - "$root"
    echo "| survey (\`magloc places --config C\`) | visits | places | corridor | field spread within a place (median, \|m_h\| / m_z) | the path filter's nodes of passes |"
    echo "|---|---:|---:|---:|---:|---:|"
    local c
    for c in "f0:IPIN floor 0, reps 1-2 (10 walks)" "f0-all:IPIN floor 0, reps 1-3 (15 walks)" "f-2:IPIN floor -2, reps 1-2" \
        "ilc:ILC site2/F4, 20 survey walks" "sim-new-routes:simulator, new routes' survey"; do
        local cfg="$o/${c%%:*}.toml"
        [ "${c%%:*}" = sim-new-routes ] && cfg=configs/sim-new-routes.toml
        "$magloc" places --config "$cfg" > "$o/${c%%:*}.log" 2>&1
        python3 - "$o/${c%%:*}.log" "${c#*:}" <<'PY'
import re, sys
text, label = open(sys.argv[1]).read(), sys.argv[2]
m = re.search(r"(\d+) visits every [0-9.]+ m -> (\d+) places \(.*?; (\d+) pooled from more than one visit, (\d+) walked both ways\), \d+ edges, (\d+) m of corridor", text)
visits, places, pooled, both, metres = m.groups()
f = re.search(r"\|m_h\| ([0-9.]+) uT, m_z ([0-9.]+) uT", text)
n = re.search(r"(\d+) nodes of passes \(block = (\d+) readings\)", text)
print(f"| {label} | {int(visits):,} | {int(places):,} ({int(both):,} walked both ways) | {metres} m | {f.group(1)} / {f.group(2)} uT | {int(n.group(1)):,} (block {n.group(2)}) |")
PY
    done
}

# Dead reckoning and the floor localiser on the host (docs/localisers.md,
# "Where dead reckoning's metres went"): `magloc localise --config C
# --seeds 5`, the motion fitted on the survey and fixed (`--set
# fit_motion=false`). About a minute here; .ci/run checks it.
localise() {
    local o=$out/localise c root
    mkdir -p "$o"
    root=$(cd "$data" && pwd)
    echo "| five start draws (\`magloc localise --config C --seeds 5\`) | dead reckoning alone | floor localiser (motion fitted) | floor localiser, fixed motion (\`--set fit_motion=false\`) |"
    echo "|---|---:|---:|---:|"
    for c in "ipin-floor0:IPIN floor 0 rep 3" "ipin-floor-2:IPIN floor -2 rep 3" \
        "ilc-site2-f4:ILC site2/F4" "sim-new-routes:simulator new routes"; do
        MAGLOC_DATA=$root "$magloc" localise --config "configs/${c%%:*}.toml" --seeds 5 > "$o/${c%%:*}.log" 2>&1
        MAGLOC_DATA=$root "$magloc" localise --config "configs/${c%%:*}.toml" --seeds 5 --set fit_motion=false > "$o/${c%%:*}-fixed.log" 2>&1
        python3 - "$o/${c%%:*}.log" "$o/${c%%:*}-fixed.log" "${c#*:}" <<'PY'
import re, sys
fitted, fixed, label = open(sys.argv[1]).read(), open(sys.argv[2]).read(), sys.argv[3]
def cell(text, what):
    m = re.search(rf"{what} \(noisy start, 5 seeds\): mean ([0-9.]+) m \(per seed [0-9.-]+\), median ([0-9.]+) m, p75 [0-9.]+ m, p90 ([0-9.]+) m", text)
    return f"{m.group(1)} m ({m.group(2)}, {m.group(3)})"
print(f"| {label} | {cell(fitted, 'dead reckoning alone')} | {cell(fitted, 'floor localiser')} | {cell(fixed, 'floor localiser')} |")
PY
    done
}

# float against int8 on IPIN floor 0 (docs/int8.md): the config's CNN+GRU
# trained (about 8 minutes here), exported to int8 alone and with the path
# filter's map, each evaluated in float (burn) and in int8 on the host, and
# run on the QEMU board (its positions compared with the host's `magloc
# predict` byte for byte). The release checklist runs it.
int8() {
    local o=$out/int8 root
    mkdir -p "$o"
    root=$(cd "$data" && pwd)
    local ipin="$data/ipin2023-track3/01 Logfiles/01 IPIN2023_T3_TrainingTrials (training)"
    local rep3=("$ipin"/IPIN2023_T3_TrainingTrial0?_repetition03.txt)
    export MAGLOC_DATA=$root
    "$magloc" train --config configs/ipin-floor0.toml --output "$o/model" > "$o/train.log" 2>&1
    "$magloc" export --model "$o/model" --config configs/ipin-floor0.toml --output "$o/alone.mlw" > "$o/export-alone.log" 2>&1
    "$magloc" export --model "$o/model" --config configs/ipin-floor0.toml --path-filter --output "$o/fused.mlw" > "$o/export-fused.log" 2>&1
    "$magloc" eval --model "$o/model" --format ipin --input "${rep3[@]}" --output "$o/f32-alone" > "$o/f32-alone.log" 2>&1
    "$magloc" eval --model "$o/model" --map configs/ipin-floor0.toml --format ipin --input "${rep3[@]}" --output "$o/f32-fused" > "$o/f32-fused.log" 2>&1
    local w
    for w in alone fused; do
        "$magloc" eval --model "$o/$w.mlw" --format ipin --input "${rep3[@]}" --output "$o/int8-$w" > "$o/int8-$w.log" 2>&1
        "$magloc" predict --model "$o/$w.mlw" --format ipin --input "${rep3[@]}" --output "$o/host-$w.csv" 2> "$o/host-$w.log"
        "$magloc" qemu --weights "$o/$w.mlw" --format ipin --trace "${rep3[@]}" --output "$o/board-$w.csv" > "$o/board-$w.log" 2>&1
        if cmp -s "$o/host-$w.csv" "$o/board-$w.csv"; then echo same > "$o/board-$w.cmp"; else echo differs > "$o/board-$w.cmp"; fi
    done
    python3 - "$o" <<'PY'
import json, re, sys
o = sys.argv[1]
def cells(run):
    r = json.load(open(f"{o}/{run}/report.json"))["overall"]
    return f"{r['mean']:.2f} m | {r['median']:.2f} m | {r['p90']:.2f} m"
def board(w):
    m = re.search(r"board \(QEMU\): mean error ([0-9.]+) m, median ([0-9.]+) m", open(f"{o}/board-{w}.log").read())
    same = open(f"{o}/board-{w}.cmp").read().strip() == "same"
    return f"{float(m.group(1)):.2f} m | {float(m.group(2)):.2f} m | {'= host' if same else 'NOT the host'}"
print("| | CNN+GRU alone: mean | median | p90 | + path filter: mean | median | p90 |")
print("|---|---:|---:|---:|---:|---:|---:|")
print(f"| float (burn) | {cells('f32-alone')} | {cells('f32-fused')} |")
print(f"| int8 (`magloc-shared`, host, readings through the sensors' counts) | {cells('int8-alone')} | {cells('int8-fused')} |")
print(f"| int8 on the board (QEMU, `magloc qemu`) | {board('alone')} | {board('fused')} |")
PY
}

# The paper's network on the board (docs/int8.md): `magloc budget` on the
# committed CNN+GRU file with floor 0's path filter
# (tests/fixtures/ipin-floor0.mlw), trial 2 rep 3, the QEMU board's limits.
# Seconds once the firmware is built; .ci/run checks it.
network() {
    local o=$out/network
    mkdir -p "$o"
    budget_table "$o" tests/fixtures/ipin-floor0.mlw
}

# The magnetometer's calibration on real data (docs/traces.md): `magloc
# calibrate` on two IPIN segments where the phone is turned about every
# axis. Seconds; .ci/run checks it.
calibration() {
    local o=$out/calibration
    mkdir -p "$o"
    local ipin="$data/ipin2023-track3/01 Logfiles/01 IPIN2023_T3_TrainingTrials (training)"
    rm -rf "$o/ipin"
    "$magloc" import --format ipin --input "$ipin"/IPIN2023_T3_TrainingTrial01_repetition03.txt "$ipin"/IPIN2023_T3_TrainingTrial03_repetition02.txt --output "$o/ipin" > "$o/import.log" 2>&1
    echo "| recording, segment | readings | fit | std of \|m\| before | after |"
    echo "|---|---:|---|---:|---:|"
    local seg
    for seg in "01:03:5:20:IPIN trial 01 rep 03, 5-20 s (phone turned about all axes at the start)" \
        "03:02:25:45:IPIN trial 03 rep 02, 25-45 s (idem; Android had already calibrated)"; do
        IFS=: read -r trial rep from to label <<<"$seg"
        "$magloc" calibrate --trace "$o/ipin/IPIN2023_T3_TrainingTrial${trial}_repetition${rep}.mlt" --from "$from" --to "$to" > "$o/$trial-$rep.log" 2>&1
        python3 - "$o/$trial-$rep.log" "$label" <<'PY'
import re, sys
text, label = open(sys.argv[1]).read(), sys.argv[2]
m = re.search(r": (\d+) readings, (\w+) fit,", text)
s = re.search(r"before: mean [0-9.]+, std ([0-9.]+); after: mean [0-9.]+, std ([0-9.]+)", text)
print(f"| {label} | {m.group(1)} | {m.group(2).lower()} | {s.group(1)} uT | {s.group(2)} uT |")
PY
    done
}

# The three localisers on IPIN floor 0's protocols (docs/localisers.md,
# the first table): `tools/protocols.sh` for the path filter, the floor
# localiser and the place filter, each from its weight file, five start
# draws. About 12 minutes here. The release checklist runs it.
localisers() {
    local o=$out/localisers
    mkdir -p "$o"
    LOCALISERS="path floor places" DEFAULT=0 MAGLOC_DATA=$data tools/protocols.sh "$magloc" "$o" > "$o/protocols.log" 2> "$o/protocols.err"
    python3 - "$o/protocols.log" <<'PY'
import re, sys
lines = open(sys.argv[1]).read().splitlines()
def cell(key, loc, spread=True):
    line = next(l for l in lines if l.startswith(f"ipin-floor0 {key}, {loc}:"))
    m = re.search(r"mean ([0-9.]+) m \(median ([0-9.]+), p90 ([0-9.]+)\)", line)
    return f"{m.group(1)} m ({m.group(2)}, {m.group(3)})" if spread else f"{m.group(1)} m"
rows = [("reps 1-2 -> 3", "reps 1-2 -> 3", True),
        ("reps 1-2 -> 3 played backwards (the phone facing the survey's way)", "reps 1-2 -> 3 played backwards", True),
        ("the same facing the way walked (`magloc backwards --turned`)", "reps 1-2 -> 3 played backwards facing the way walked", True),
        ("rep 3 without a start (`eval --no-start`)", "rep 3 without a start", True)]
rows += [(f"leave route {r} out", f"leave route {r} out", False) for r in range(1, 6)]
print("| IPIN floor 0 (`tools/protocols.sh`): mean (median, p90 of draw 1) | path filter | floor localiser | place filter |")
print("|---|---:|---:|---:|")
for label, key, spread in rows:
    print(f"| {label} | {' | '.join(cell(key, l, spread) for l in ('path', 'floor', 'places'))} |")
PY
}

# Two simulated robots, one map (docs/alignment.md): the simulator's robots
# on one route (seed 1), CNN+FC and CNN+GRU trained on robot 0
# (configs/sim-robots.toml), exported to int8, robot 1 aligned on its
# first pass's first 60 s (linear and deep), every file located on robot
# 1's pass 3. About 10 minutes here. The release checklist runs it.
robots() {
    local o=$out/robots k m
    mkdir -p "$o"
    rm -rf "$o/simr"
    "$magloc" simulate --seed 1 --shared-route --output "$o/simr" > "$o/simulate.log" 2>&1
    for k in gru fc; do
        "$magloc" train --config configs/sim-robots.toml --kind "$k" --output "$o/$k" > "$o/train-$k.log" 2>&1
        "$magloc" export --model "$o/$k" --output "$o/$k.mlw" > "$o/export-$k.log" 2>&1
        "$magloc" eval --model "$o/$k.mlw" --input "$o/simr/robot01-rep03.mlt" --output "$o/ev-$k-none" > "$o/ev-$k-none.log" 2>&1
        for m in linear deep; do
            "$magloc" align --reference "$o/simr/robot00-rep01.mlt" "$o/simr/robot00-rep02.mlt" --target "$o/simr/robot01-rep01.mlt" \
                --from 0 --to 60 --method "$m" --weights "$o/$k.mlw" --output "$o/$k-$m.mlw" > "$o/align-$k-$m.log" 2>&1
            "$magloc" eval --model "$o/$k-$m.mlw" --input "$o/simr/robot01-rep03.mlt" --output "$o/ev-$k-$m" > "$o/ev-$k-$m.log" 2>&1
        done
    done
    python3 - "$o" <<'PY'
import json, sys
o = sys.argv[1]
def cell(k, m):
    r = json.load(open(f"{o}/ev-{k}-{m}/report.json"))["overall"]
    return f"{r['mean']:.2f} / {r['median']:.2f} m"
n = json.load(open(f"{o}/ev-gru-none/report.json"))["overall"]["n"]
lin = json.load(open(f"{o}/gru-linear.json"))["residual_held_out"]
deep = json.load(open(f"{o}/gru-deep.json"))["residual_held_out"]
print(f"| robot 1, pass 3 ({n} positions) | no alignment | linear (similarity, device frame) | deep |")
print("|---|---:|---:|---:|")
for k, label in (("fc", "CNN+FC"), ("gru", "CNN+GRU")):
    print(f"| {label}, mean / median | {cell(k, 'none')} | {cell(k, 'linear')} | {cell(k, 'deep')} |")
print(f"| field residual, held-out pairs (RMS) | {lin['before']:.2f} uT | {lin['after']:.2f} uT | {deep['after']:.2f} uT |")
PY
}

# The simulator's building (docs/buildings.md): configs/sim-building.toml's
# file (place maps) and `--localiser floor` (floor maps), five start draws
# and no start; the right floor, the error on it, and draw 1's error before
# and from the walk's ride. About 5 minutes here. The release checklist
# runs it.
simbuilding() {
    local o=$out/simbuilding k
    mkdir -p "$o"
    "$magloc" export --config configs/sim-building.toml --output "$o/places.mlw" > "$o/export-places.log" 2>&1
    "$magloc" export --config configs/sim-building.toml --localiser floor --output "$o/floor.mlw" > "$o/export-floor.log" 2>&1
    for k in 1 2 3 4 5; do
        "$magloc" eval --model "$o/places.mlw" --config configs/sim-building.toml --seed "$k" --output "$o/places-$k" > "$o/places-$k.log" 2>&1
        "$magloc" eval --model "$o/floor.mlw" --config configs/sim-building.toml --seed "$k" --output "$o/floor-$k" > "$o/floor-$k.log" 2>&1
    done
    "$magloc" eval --model "$o/places.mlw" --config configs/sim-building.toml --no-start --output "$o/places-none" > "$o/places-none.log" 2>&1
    python3 - "$o" <<'PY'
import json, sys
o = sys.argv[1]
def floors(run):
    return json.load(open(f"{o}/{run}/report.json"))["floors"]
def row(label, runs):
    fs = [floors(r) for r in runs]
    shares = [f"{100 * f['right'] / f['scored']:.1f}%" for f in fs]
    share = shares[0] + (" (every draw)" if len(fs) > 1 and len(set(shares)) == 1 else "")
    errs = [f["error_on_right_m"] for f in fs]
    err = f"{min(errs):.2f}-{max(errs):.2f} m" if len(errs) > 1 else f"{errs[0]:.2f} m"
    b, a = fs[0]["before_change"], fs[0]["after_change"]
    print(f"| {label} | {share} | {err} | {b[1]:.2f} m | {a[1]:.2f} m |")
print("| | the right floor | error on it | before the walk's ride (draw 1) | from the ride on (draw 1) |")
print("|---|---:|---:|---:|---:|")
row("the building's file (place maps), with a start", [f"places-{k}" for k in range(1, 6)])
row("the same, no start (the belief starts on floor 0)", ["places-none"])
row("`--localiser floor` (floor maps), with a start", [f"floor-{k}" for k in range(1, 6)])
PY
}

# The place recogniser's reliability on held-out survey walks
# (docs/recogniser.md): `magloc recognise --config configs/ipin-floor0.toml
# --seed 2 --every 1`, its calibrated bins. About 4 minutes here. The
# release checklist runs it.
reliability() {
    local o=$out/reliability
    mkdir -p "$o"
    MAGLOC_DATA=$(cd "$data" && pwd) "$magloc" recognise --config configs/ipin-floor0.toml --seed 2 --every 1 > "$o/recognise.log" 2>&1
    python3 - "$o/recognise.log" <<'PY'
import re, sys
text = open(sys.argv[1]).read()
block = text.split("reliability (calibrated):", 1)[1].split("\n", 1)[1]
print("| top probability | windows | mean probability | right |")
print("|---|---:|---:|---:|")
for line in block.splitlines():
    m = re.match(r"\s+([0-9.]+-[0-9.]+)\s+(\d+)\s+([0-9.]+)\s+([0-9.]+)$", line)
    if not m:
        break
    print(f"| {m.group(1)} | {int(m.group(2)):,} | {m.group(3)} | {m.group(4)} |")
PY
}

# IPIN's building on its three-floor walk (docs/buildings.md): the
# building's file (floors 0 and -2 mapped) and the same config without
# its other floors' maps (`maps` left out: floor 0's map alone), five
# start draws each on trial 51 rep 2; the error on the right floor, on the
# floors with a map and on floor -1 by steps. About 4 minutes here. The
# release checklist runs it.
ipinbuilding() {
    local o=$out/ipinbuilding root k w
    mkdir -p "$o"
    root=$(cd "$data" && pwd)
    local t51="$data/ipin2023-track3/multi-floor/IPIN2023_T3_TrainingTrial51_repetition02.txt"
    config_copy configs/ipin-building.toml "$o/both.toml" - "$root"
    config_copy configs/ipin-floor-2.toml "$o/ipin-floor-2.toml" - "$root"
    grep -v '^maps = ' "$o/both.toml" > "$o/alone.toml"
    for w in both alone; do
        "$magloc" export --config "$o/$w.toml" --output "$o/$w.mlw" > "$o/export-$w.log" 2>&1
        for k in 1 2 3 4 5; do
            "$magloc" eval --model "$o/$w.mlw" --format ipin --input "$t51" --seed "$k" --output "$o/$w-$k" > "$o/$w-$k.log" 2>&1
        done
    done
    python3 - "$o" <<'PY'
import json, os, sys
o = sys.argv[1]
def span(v):
    lo, hi = min(v), max(v)
    return f"{lo:.2f} m" if f"{lo:.2f}" == f"{hi:.2f}" else f"{lo:.2f}-{hi:.2f} m"
def row(label, w):
    fs = [json.load(open(f"{o}/{w}-{k}/report.json"))["floors"] for k in range(1, 6)]
    cells = [span([f[key] for f in fs]) for key in ("error_on_right_m", "error_on_mapped_m", "error_on_unmapped_m")]
    print(f"| {label} | {' | '.join(cells)} |")
print("| weight file | on the right floor | on floors with a map | by steps alone |")
print("|---|---:|---:|---:|")
size = os.path.getsize(f"{o}/both.mlw")
row(f"`configs/ipin-building.toml` (floor 0's and floor -2's maps, {size:,} B)", "both")
row("floor 0's map alone (`maps` left out), steps on the other floors", "alone")
PY
}

# One survey's row of the survey-check table: `magloc survey-check --no-fit`
# on config $3, its report parsed.
check_row() {
    local o=$1 label=$2 cfg=$3 name
    name=$(printf '%s' "$label" | tr -c 'a-zA-Z0-9' '-')
    "$magloc" survey-check --config "$cfg" --no-fit --output "$o/$name" > "$o/$name.log" 2>&1
    python3 - "$o/$name/survey-check.txt" "$label" <<'PY'
import re, sys
text, label = open(sys.argv[1]).read(), sys.argv[2]
m = re.search(r"^(\d+) places every .*?; (\d+) \(\d+%\) from one walk alone", text, re.M)
places, one = int(m.group(1)), int(m.group(2))
walks = [float(w) for w in re.findall(r"^  \S+: ([0-9.]+) m \(\d+ points\)", text, re.M)]
off = sum(1 for w in walks if w > 2.0)
plan = re.search(r"^floor plan: ([0-9]+) m\^2 walkable, ([0-9]+) m\^2", text, re.M)
far = f"{int(plan.group(2)):,} of {int(plan.group(1)):,} m^2" if plan else "no plan"
print(f"| {label} | {one:,} of {places:,} | {off} of {len(walks)} ({min(walks):.2f}-{max(walks):.2f} m) | {far} |")
PY
}

survey_check() {
    local o=$out/survey-check root
    mkdir -p "$o"
    root=$(cd "$data" && pwd)
    # IPIN floor 0 and ILC site2/F4, their data root made absolute and the
    # survey's recordings as given.
    config_copy configs/ipin-floor0.toml "$o/ipin-2.toml" - "$root"
    config_copy configs/ipin-floor0.toml "$o/ipin-1.toml" '["IPIN2023_T3_TrainingTrial0?_repetition01.txt"]' "$root"
    config_copy configs/ilc-site2-f4.toml "$o/ilc.toml" - "$root"
    # The guide's survey and its config, from the guide's own text.
    "$magloc" simulate --seed 4 --walkers 3 --robots 0 --repeats 3 --output "$o/sim/recordings" > "$o/simulate.log" 2>&1
    python3 - docs/your-building.md "$o/sim" <<'PY'
import sys
doc, d = sys.argv[1], sys.argv[2]
text = open(doc).read()
a = text.index("```toml\n") + len("```toml\n")
cfg = text[a:text.index("```", a)]
both = 'train = ["walk*-rep01.mlt", "walk*-rep02.mlt"]'
assert both in cfg
cfg = cfg.replace('root = "."', f'root = "{d}"')
open(f"{d}/two.toml", "w").write(cfg)
open(f"{d}/one.toml", "w").write(cfg.replace(both, 'train = ["walk*-rep01.mlt"]'))
open(f"{d}/route.toml", "w").write(cfg.replace(both, 'train = ["walk00-rep01.mlt", "walk00-rep02.mlt"]'))
PY
    echo "| survey | places from one walk | survey walks more than 2 m off | walkable floor out of reach |"
    echo "|---|---:|---:|---:|"
    check_row "$o" "IPIN floor 0, repetitions 1-2 (\`configs/ipin-floor0.toml\`)" "$o/ipin-2.toml"
    check_row "$o" "IPIN floor 0, repetition 1 alone" "$o/ipin-1.toml"
    check_row "$o" "ILC site2/F4 (\`configs/ilc-site2-f4.toml\`)" "$o/ilc.toml"
    check_row "$o" "the guide's simulated survey (two passes of three routes)" "$o/sim/two.toml"
    check_row "$o" "the same, one pass" "$o/sim/one.toml"
    check_row "$o" "the same, two passes of one route" "$o/sim/route.toml"
}

choice() {
    local o=$out/choice c
    mkdir -p "$o"
    echo "| config | place filter | path filter | floor localiser | default file |"
    echo "|---|---:|---:|---:|---|"
    for c in ipin-floor0 ipin-floor-2 aalto-invensense sim sim-robots sim-new-routes ilc-site2-f4 ilc-site2-f5; do
        MAGLOC_DATA=$data "$magloc" export --config "configs/$c.toml" --output "$o/$c.mlw" > "$o/$c.log" 2>&1
        python3 - "$o/$c.log" "$c" <<'PY'
import re, sys
log, name = sys.argv[1], sys.argv[2]
line = next(l for l in open(log) if l.startswith("localiser: "))
chose = line.split()[1]
cells = {}
for k, m, w, b in re.findall(r"(places|path|floor) ([0-9.]+) m \(([0-9.]+) as walked / ([0-9.]+) backwards\)", line):
    cells[k] = f"{float(m):.2f} m ({float(w):.2f} / {float(b):.2f})"
for k in re.findall(r"(places|path|floor): not made", line):
    cells[k] = "not made"
label = {"places": "place filter", "path": "path filter", "floor": "floor localiser"}
row = [cells.get(k, "-") for k in ("places", "path", "floor")]
row = [f"**{c}**" if k == chose else c for k, c in zip(("places", "path", "floor"), row)]
print(f"| `{name}.toml` | {' | '.join(row)} | {label[chose]} |")
PY
    done
}

mkdir -p "$out"
case $table in
    aalto) aalto | tee "$out/aalto.md" ;;
    survey) survey | tee "$out/survey.md" ;;
    protocols) protocols | tee "$out/protocols.md" ;;
    building) building | tee "$out/building.md" ;;
    survey-check) survey_check | tee "$out/survey-check.md" ;;
    choice) choice | tee "$out/choice.md" ;;
    results) results | tee "$out/results.md" ;;
    results-table) results_table "$out/results" | tee "$out/results-table.md" ;;
    board) board | tee "$out/board.md" ;;
    floors) floors | tee "$out/floors.md" ;;
    attitude) attitude | tee "$out/attitude.md" ;;
    baselines) baselines | tee "$out/baselines.md" ;;
    places) places | tee "$out/places.md" ;;
    localise) localise | tee "$out/localise.md" ;;
    int8) int8 | tee "$out/int8.md" ;;
    network) network | tee "$out/network.md" ;;
    calibration) calibration | tee "$out/calibration.md" ;;
    localisers) localisers | tee "$out/localisers.md" ;;
    robots) robots | tee "$out/robots.md" ;;
    simbuilding) simbuilding | tee "$out/simbuilding.md" ;;
    reliability) reliability | tee "$out/reliability.md" ;;
    ipinbuilding) ipinbuilding | tee "$out/ipinbuilding.md" ;;
    *) echo "usage: tools/figures.sh aalto|survey|protocols|building|survey-check|choice|results|board|floors|attitude|baselines|places|localise|int8|network|calibration|localisers|robots|simbuilding|reliability|ipinbuilding [--ci] [--check] [--data DIR] [--out DIR]" >&2; exit 2 ;;
esac

if $check; then
    python3 - "${table%-table}" "$out/$table.md" README.md docs/*.md <<'PY'
import re, sys
name, fresh, pages = sys.argv[1], sys.argv[2], sys.argv[3:]
found = [(p, m) for p in pages
         for m in [re.search(rf"<!-- figures:{name} -->\n(.*?)<!-- /figures:{name} -->", open(p).read(), re.S)]
         if m]
assert len(found) == 1, f"{len(found)} pages of {pages} have a figures:{name} block (one must)"
readme, m = found[0]
want = [l for l in m.group(1).splitlines() if l.startswith("|")]
got = [l for l in open(fresh).read().splitlines() if l.startswith("|")]
num = re.compile(r"-?[0-9]+\.[0-9]+")
bad = []
assert len(want) == len(got), f"{len(got)} table lines, {readme} has {len(want)}"
def same(a, b):
    na, nb = [float(v) for v in num.findall(a)], [float(v) for v in num.findall(b)]
    return num.sub("#", a) == num.sub("#", b) and all(abs(x - y) <= 0.0051 for x, y in zip(na, nb))
for w, g in zip(want, got):
    for a, b in zip(w.split("|"), g.split("|")):
        # A cell of parts ("x / y / z"): a part this run did not fill ("-",
        # a board run --ci leaves out) is not compared.
        for x, y in zip(a.split(" / "), b.split(" / ")):
            if y.strip() != "-" and not same(x.strip(), y.strip()):
                bad.append((w, g))
assert not bad, f"figures differ from {readme}:\n" + "\n".join(f"  page {a!r}\n  now  {b!r}" for a, b in bad)
print(f"figures:{name}: {readme}'s table is reproduced ({len(got)} lines)")
PY
fi
