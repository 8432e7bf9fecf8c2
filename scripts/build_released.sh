#!/usr/bin/env bash
# Builds the workspace's binaries as a crates.io user of locotouch-env gets them: a copy of the
# repository without the [patch.crates-io] table (rapier3d and private-gemm-x86 from crates.io),
# into target/released. Then, for example, the shipped teacher on the released rapier:
#
#   scripts/build_released.sh evaluate bench_scene
#   target/released/release/examples/evaluate --model models/teacher_warm --trajectories 1000
#   RELEASED_BIN=target/released/release/examples/bench_scene locotouch-env/scripts/bench_vs_mujoco.sh
#
# Arguments: the examples to build (default: evaluate bench_scene env_throughput).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
src=$root/target/released-src
rm -rf "$src"
mkdir -p "$src"
tar -C "$root" --exclude=./target --exclude=./.git --exclude=./out --exclude=./runs -cf - . | tar -C "$src" -xmf -
# Drop the [patch.crates-io] table (to the next table or the end of the file).
awk '/^\[patch\.crates-io\]/ {skip = 1; next} /^\[/ {skip = 0} !skip' "$root/Cargo.toml" > "$src/Cargo.toml"
examples=("$@")
[ ${#examples[@]} -eq 0 ] && examples=(evaluate bench_scene env_throughput)
args=()
for e in "${examples[@]}"; do args+=(--example "$e"); done
cd "$src"
CARGO_TARGET_DIR="$root/target/released" cargo build --release "${args[@]}"
ls -la "$root/target/released/release/examples" | grep -E "$(IFS='|'; echo "${examples[*]}")" | grep -v '\.d$' || true
