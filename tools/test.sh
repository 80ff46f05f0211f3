#!/usr/bin/env bash
# The test command: formatting, lints, the no_std build of magloc-shared for
# the Cortex-M4F, every host test, and the firmware under QEMU.
# Needs: the thumbv7em-none-eabihf target and qemu-system-arm (.ci/run installs both).
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n== %s\n' "$*"; }

step "rustfmt"
cargo fmt --all --check
(cd firmware && cargo fmt --check)

step "clippy (host workspace, firmware), warnings denied"
# With magloc flash's debug probe (probe-rs, off in the default build), so
# that one run lints it too; the default build is compiled by the tests.
cargo clippy --workspace --all-targets --features magloc-train/probe --locked -- -D warnings
(cd firmware && cargo clippy --release --locked -- -D warnings)
(cd firmware && cargo clippy --release --locked --bin nucleo --features nucleo -- -D warnings)

step "rustdoc (broken intra-doc links are errors)"
cargo doc --workspace --no-deps --locked

step "magloc-shared, no_std, for thumbv7em-none-eabihf"
cargo build -p magloc-shared --no-default-features --target thumbv7em-none-eabihf --locked
cargo build -p magloc-shared --no-default-features --features defmt --target thumbv7em-none-eabihf --locked
cargo build -p magloc-shared --no-default-features --features defmt,board --target thumbv7em-none-eabihf --locked

step "firmware release builds: the QEMU board, and the real board (NUCLEO-F401RE + X-NUCLEO-IKS01A2)"
# The checkout's and cargo's home's paths in the binary's panic locations
# remapped, as magloc_train::board::firmware_path_remap does for every
# firmware build: the same code and constants wherever it is built.
remap="target.thumbv7em-none-eabihf.rustflags=[\"--remap-path-prefix=$(pwd -P)=/magloc\", \"--remap-path-prefix=${CARGO_HOME:-$HOME/.cargo}=/cargo\"]"
(cd firmware && cargo build --release --locked --config "$remap")
(cd firmware && cargo build --release --locked --bin nucleo --features nucleo --config "$remap")

step "host tests, golden vectors, CLI, and the firmware under QEMU"
cargo test --workspace --locked --no-fail-fast
