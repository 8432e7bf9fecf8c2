#!/usr/bin/env bash
# Side-by-side speed of the transport scene: the MuJoCo peer (../shared/peers/mujoco/bench.py,
# pip install mujoco numpy) and locotouch-env's bench_scene, alternated three times on this machine.
# Prints each figure and the ratio of the medians (ours / MuJoCo).
#
# RELEASED_BIN=<path>: a second bench_scene binary (for example one built against the released
# rapier3d, as `cargo add locotouch-env` gives it: scripts/build_released.sh) timed in the same
# rounds, with its own ratio. BEFORE=<path>: another bench_scene binary (for example one built
# before a change) timed in the same rounds, with its own ratio. ROUNDS=<n> (default 3).
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
peer="${PEER_DIR:-$here/../../shared/peers/mujoco}"
rounds="${ROUNDS:-3}"
cargo build --release -q -p locotouch-env --example bench_scene
bin="${CARGO_TARGET_DIR:-$here/../target}/release/examples/bench_scene"
ours=(); theirs=(); released=(); before=()
steps_per_s() { "$1" | awk '/^physics_steps_per_s/ {print $2}'; }
# The peer's version goes with its figure: MuJoCo 4.2.0 steps this scene 12-14 % faster than 4.1.0.
echo "peer: mujoco $(python3 -c 'import mujoco; print(mujoco.__version__)')"
for _ in $(seq "$rounds"); do
  m=$(cd "$peer" && python3 bench.py | sed -E 's/.*: ([0-9,]+) physics steps.*/\1/' | tr -d ,)
  r=$(steps_per_s "$bin")
  line="mujoco $m  locotouch $r"
  if [ -n "${RELEASED_BIN:-}" ]; then
    x=$(steps_per_s "$RELEASED_BIN")
    released+=("$x")
    line="$line  locotouch(released rapier) $x"
  fi
  if [ -n "${BEFORE:-}" ]; then
    x=$(steps_per_s "$BEFORE")
    before+=("$x")
    line="$line  locotouch(before) $x"
  fi
  echo "$line"
  theirs+=("$m"); ours+=("$r")
done
med() { printf '%s\n' "$@" | sort -n | awk '{a[NR] = $1} END {print (NR % 2) ? a[(NR + 1) / 2] : (a[NR / 2] + a[NR / 2 + 1]) / 2}'; }
python3 -c "print(f'median ratio (locotouch / mujoco): {$(med "${ours[@]}") / $(med "${theirs[@]}"):.2f}')"
if [ -n "${RELEASED_BIN:-}" ]; then
  python3 -c "print(f'median ratio (locotouch on the released rapier / mujoco): {$(med "${released[@]}") / $(med "${theirs[@]}"):.2f}')"
  python3 -c "print(f'median ratio (fork / released rapier): {$(med "${ours[@]}") / $(med "${released[@]}"):.2f}')"
fi
if [ -n "${BEFORE:-}" ]; then
  python3 -c "print(f'median ratio (locotouch before / mujoco): {$(med "${before[@]}") / $(med "${theirs[@]}"):.2f}')"
  python3 -c "print(f'median ratio (locotouch / before): {$(med "${ours[@]}") / $(med "${before[@]}"):.2f}')"
fi
