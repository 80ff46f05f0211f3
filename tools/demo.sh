#!/usr/bin/env bash
# The README's first command: build magloc (release) and run its demo.
#
#   tools/demo.sh                          # the simulator (no data needed)
#   tools/demo.sh --data ../shared/data    # IPIN floor 0
#
# Any arguments go to `magloc demo`. The first build compiles about 320
# crates (about 6 min on two cores). cargo names each crate as it starts and
# is silent while it compiles; burn-ndarray alone takes about 5 min on two
# cores, with nothing else left to build for the last two. So while cargo is
# quiet, this says every 10 s which crates are still compiling and for how
# long.
set -euo pipefail
cd "$(dirname "$0")/.."

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
started="$work/started" # "name@version" of each crate cargo said it is compiling
finished="$work/json"   # cargo's JSON messages: an artifact each unit finished
: >"$started"
: >"$finished"
stamp="$work/stamp" # touched on every line cargo prints
touch "$stamp"

t0=$SECONDS
{
    cargo build --release --locked --bin magloc --message-format=json-render-diagnostics \
        >"$finished" 2> >(while IFS= read -r line; do
            printf '%s\n' "$line" >&2
            touch "$stamp"
            if [[ $line =~ ^[[:space:]]*Compiling[[:space:]]([^[:space:]]+)[[:space:]]v([^[:space:]]+) ]]; then
                printf '%s@%s\n' "${BASH_REMATCH[1]}" "${BASH_REMATCH[2]}" >>"$started"
            fi
        done)
} &
build=$!

# A crate is done when cargo reported an artifact of its that is not a
# build script (a build script's run is a message of its own, not an artifact).
still_compiling() {
    local crate
    while IFS= read -r crate; do
        if ! grep -F "#$crate\"" "$finished" | grep -F '"reason":"compiler-artifact"' |
            grep -vq '"custom-build"'; then
            printf '%s ' "${crate%@*}"
        fi
    done <"$started"
}

noted=0 # when this last said something, in seconds since the epoch
while kill -0 "$build" 2>/dev/null; do
    sleep 2
    now=$(date +%s)
    heard=$(date +%s -r "$stamp")
    if ((now - heard >= 10 && now - noted >= 10)) && kill -0 "$build" 2>/dev/null; then
        t=$((SECONDS - t0))
        printf '  ... %dm%02ds in: still compiling %s(cargo quiet for %d s)\n' \
            $((t / 60)) $((t % 60)) "$(still_compiling)" $((now - heard)) >&2
        noted=$now
    fi
done
if ! wait "$build"; then
    echo "tools/demo.sh: building magloc failed (cargo's messages above)" >&2
    exit 1
fi
printf 'built magloc in %d s\n' $((SECONDS - t0)) >&2

exec cargo run --release --locked --quiet --bin magloc -- demo "$@"
