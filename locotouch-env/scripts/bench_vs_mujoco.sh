#!/usr/bin/env bash
# Side-by-side speed of the transport scene: the MuJoCo peer (../shared/peers/mujoco/bench.py,
# pip install mujoco numpy) and locotouch-env's bench_scene, alternated three times on this machine.
# Prints each figure and the ratio of the medians (ours / MuJoCo).
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
peer="${PEER_DIR:-$here/../../shared/peers/mujoco}"
cargo build --release -q -p locotouch-env --example bench_scene
ours=(); theirs=()
# The peer's version goes with its figure: MuJoCo 4.2.0 steps this scene 12-14 % faster than 4.1.0.
echo "peer: mujoco $(python3 -c 'import mujoco; print(mujoco.__version__)')"
for _ in 1 2 3; do
  m=$(cd "$peer" && python3 bench.py | sed -E 's/.*: ([0-9,]+) physics steps.*/\1/' | tr -d ,)
  r=$("$here/../target/release/examples/bench_scene" | awk '/^physics_steps_per_s/ {print $2}')
  echo "mujoco $m  locotouch $r"
  theirs+=("$m"); ours+=("$r")
done
med() { printf '%s\n' "$@" | sort -n | sed -n 2p; }
python3 -c "print(f'median ratio (locotouch / mujoco): {$(med "${ours[@]}") / $(med "${theirs[@]}"):.2f}')"
