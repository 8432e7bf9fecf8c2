#!/usr/bin/env bash
# The shipped teacher and student in the paper's protocol on the rapier fork (this workspace)
# and on the released rapier3d (scripts/build_released.sh, as `cargo add locotouch-env` gives
# it), the same trajectories (seed 12345) on both; then the physics speed of both against
# MuJoCo in the same rounds. Writes out/rapier_builds/{eval_<model>_<build>.json, results.md}.
#
#   scripts/compare_rapier_builds.sh [trajectories per task, default 1000]
set -euo pipefail
cd "$(dirname "$0")/.."
n="${1:-1000}"
out=out/rapier_builds
mkdir -p "$out"
rm -f "$out/results.md"
cargo build --release --example evaluate --example bench_scene
[ -x target/released/release/examples/evaluate ] || scripts/build_released.sh evaluate bench_scene
for model in teacher_warm student; do
  for build in fork released; do
    if [ "$build" = fork ]; then bin=target/release/examples/evaluate; else bin=target/released/release/examples/evaluate; fi
    echo "== $model on the $build rapier"
    "$bin" --model "models/$model" --trajectories "$n" --worlds "$n" \
      --json "$out/eval_${model}_${build}.json" --markdown "$out/results.md"
  done
done
cat "$out/results.md"
RELEASED_BIN=target/released/release/examples/bench_scene ROUNDS=5 locotouch-env/scripts/bench_vs_mujoco.sh
