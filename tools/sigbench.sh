#!/usr/bin/env bash
# The Ed25519 verifiers on the QEMU board: code size each adds to a bare
# Cortex-M4F binary, and instructions to verify the IPIN fixture signed by
# pyca/cryptography (tests/fixtures/signature-golden.json), under
# qemu-system-arm -icount shift=0. Prints a Markdown table.
# Needs: the thumbv7em-none-eabihf target, qemu-system-arm, llvm-size (or
# rust-size / arm-none-eabi-size).
set -euo pipefail
cd "$(dirname "$0")/sigbench"
size_of() {
    for s in llvm-size rust-size arm-none-eabi-size; do
        if command -v "$s" >/dev/null; then "$s" -A "$1" | awk '$1==".text"||$1==".vector_table"{t+=$2} END{print t}'; return; fi
    done
    echo "no size tool" >&2; exit 1
}
target=${CARGO_TARGET_DIR:-target}/thumbv7em-none-eabihf/release/magloc-sigbench
cargo build -q --release --locked
base=$(size_of "$target")
echo "| crate (features) | code added, bytes | instructions to verify $(stat -c %s ../../tests/fixtures/ipin-floor0.mlw) + 24 bytes | a 1000-byte message |"
echo "|---|---:|---:|---:|"
for f in dalek compact compact-small salty; do
    cargo build -q --release --locked --features "$f"
    code=$(( $(size_of "$target") - base ))
    line=$(timeout 300 qemu-system-arm -M netduinoplus2 -nographic -monitor none -serial none \
        -semihosting-config enable=on,target=native -icount shift=0 -kernel "$target") ||
        { echo "$f: the golden signature did not verify (or a wrong one did): $line" >&2; exit 1; }
    n=$(sed -E 's/.*bytes: ([0-9]+) instructions.*/\1/' <<<"$line")
    s=$(sed -E 's/.*1000 bytes: ([0-9]+) .*/\1/' <<<"$line")
    case $f in
        dalek) name="ed25519-dalek 3 (no default features)";;
        compact) name="ed25519-compact 2.6 (precomputed tables)";;
        compact-small) name="ed25519-compact 2.6, opt_size (magloc's)";;
        salty) name="salty 0.3";;
    esac
    echo "| $name | $code | $n | $s |"
done
