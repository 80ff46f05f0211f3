#!/usr/bin/env bash
# Regenerates a table of the README or of docs/ from its own commands and
# prints it; with --check, compares it with the page's copy of the table
# (between `<!-- figures:NAME -->` and `<!-- /figures:NAME -->`, on exactly
# one page of README.md and docs/*.md) and fails on any difference beyond
# the printed precision.
#
#   tools/figures.sh aalto [--ci] [--check] [--data DIR] [--out DIR]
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

mkdir -p "$out"
case $table in
    aalto) aalto | tee "$out/aalto.md" ;;
    *) echo "usage: tools/figures.sh aalto [--ci] [--check] [--data DIR] [--out DIR]" >&2; exit 2 ;;
esac

if $check; then
    python3 - "$table" "$out/$table.md" README.md docs/*.md <<'PY'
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
