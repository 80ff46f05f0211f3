#!/usr/bin/env bash
# The GRUs that carry their state beside the paper's re-run GRU (the last
# max_steps windows from a zero state at every update), on CONFIG's split:
# for each training seed, the re-run GRU, the same training deployed as the
# pair restarted in turn every RESTART windows (`--restart`, two steps an
# update), and the GRU trained carrying one state (`--carry true`, one step
# an update); each alone and fused with the path filter (float, deployable
# mode), the fused error over five start-noise seeds, and first the path
# filter alone over the same seeds. Prints a Markdown table.
# Usage: tools/carry.sh CONFIG OUTDIR CHANNELS "TRAIN_SEEDS" [CARRY_STEPS] [RESTART]
# (CHANNELS as `magloc train --channels`; CARRY_STEPS, the carried GRU's
# back-propagation length, default 32; RESTART default 24; the re-run GRU
# keeps the config's max_steps). REUSE=1 keeps a model OUTDIR already holds
# (its report.json) instead of training it again: the fusions, and the path
# filter alone, are run again (training is deterministic for a seed, so a
# kept model is the one training would make). Build first: cargo build
# --release --bin magloc.
set -euo pipefail
config=$1; out=$2; channels=$3; seeds=$4; steps=${5:-32}; restart=${6:-24}
magloc=${MAGLOC:-target/release/magloc}
mkdir -p "$out"
mean() { python3 -c 'import json,sys; o=json.load(open(sys.argv[1]))[sys.argv[2]]["overall"]; print("%.2f" % o["mean"])' "$@"; }
echo "| GRU | training seed | epochs | alone: mean | + path filter: mean over 5 start seeds | median | p90 | trained in |"
echo "|---|---:|---:|---:|---:|---:|---:|---:|"
pf=()
for s in 1 2 3 4 5; do
    "$magloc" pathfilter --config "$config" --seed "$s" --output "$out/pathfilter-$s" > "$out/pathfilter-$s.log" 2>&1
    pf+=("$out/pathfilter-$s/report.json")
done
python3 - "${pf[@]}" <<'PY'
import json, sys
rs = [json.load(open(p))["overall"] for p in sys.argv[1:]]
m = lambda k: sum(r[k] for r in rs) / len(rs)
print(f"| none: the path filter alone | - | - | - | {m('mean'):.2f} m | {m('median'):.2f} m | {m('p90'):.2f} m | - |")
PY
for seed in $seeds; do
    for variant in rerun pair carried; do
        name="c$channels-s$seed-$variant"
        cfg="$out/$name.toml"
        # The training seed: `seed` in [train] only (a [data] seed is the
        # simulator's building).
        awk -v s="$seed" '/^\[/ { sec = $0 } sec == "[train]" && /^seed = / { $0 = "seed = " s; n++ } { print } END { exit n != 1 }' \
            "$config" > "$cfg" || { echo "$config: no seed in [train] to set" >&2; exit 1; }
        epochs=20; carry=false; every=0
        if [ "$variant" = carried ]; then
            sed -i -e "s/^max_steps = .*/max_steps = $steps/" "$cfg"
            epochs=80; carry=true
        elif [ "$variant" = pair ]; then
            every=$restart
        fi
        if [ "${REUSE:-0}" != 1 ] || [ ! -f "$out/$name/report.json" ]; then
            "$magloc" train --config "$cfg" --channels "$channels" --carry "$carry" --restart "$every" \
                --epochs "$epochs" --output "$out/$name" > "$out/$name.log" 2>&1
        fi
        alone=$(mean "$out/$name/report.json" validation)
        secs=$(python3 -c 'import json,sys; print("%.0f s" % json.load(open(sys.argv[1]))["train_seconds"])' "$out/$name/report.json")
        fused=()
        for s in 1 2 3 4 5; do
            "$magloc" pathfilter --config "$cfg" --model "$out/$name" --seed "$s" \
                --output "$out/$name-pf$s" > "$out/$name-pf$s.log" 2>&1
            fused+=("$out/$name-pf$s/report.json")
        done
        python3 - "$variant" "$seed" "$epochs" "$alone" "$secs" "$restart" "${fused[@]}" <<'PY'
import json, sys
variant, seed, epochs, alone, secs, restart = sys.argv[1:7]
rs = [json.load(open(p))["overall"] for p in sys.argv[7:]]
m = lambda k: sum(r[k] for r in rs) / len(rs)
label = {
    "rerun": "re-run (paper)",
    "pair": f"the same, as a pair restarted every {restart} (2 steps)",
    "carried": "trained carrying one state (1 step)",
}[variant]
print(f"| {label} | {seed} | {epochs} | {alone} m | {m('mean'):.2f} m | {m('median'):.2f} m | {m('p90'):.2f} m | {secs} |")
PY
    done
done
