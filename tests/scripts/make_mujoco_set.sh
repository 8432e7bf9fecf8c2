#!/usr/bin/env bash
# The dynamics tier's independent test set: MuJoCo Go1 recordings with one or two hidden
# effects each, and negative controls. Usage: tests/scripts/make_mujoco_set.sh OUT_DIR [SECONDS]
set -euo pipefail
out=${1:?output directory}
secs=${2:-20}
gen="$(cd "$(dirname "$0")" && pwd)/mujoco_go1_dynamics.py"
mkdir -p "$out"
run() { python3 "$gen" --seconds "$secs" --out "$out/$1.jsonl" "${@:2}"; }
run neg --seed 1 &
run latency25 --seed 2 --latency-s 0.025 &
wait
run mass15 --seed 3 --base-mass-kg 1.5 &
run friction04 --seed 4 --foot-friction 0.4 &
wait
run rotor02 --seed 5 --armature 0.02 &
run latency20_mass1 --seed 6 --latency-s 0.02 --base-mass-kg 1.0 &
wait
run damping05 --seed 7 --joint-damping 0.5 &
run neg2 --seed 8 &
wait
# A small second effect beside a large one, and each alone.
run latency15_mass1 --seed 9 --latency-s 0.015 --base-mass-kg 1.0 &
run latency15 --seed 10 --latency-s 0.015 &
wait
run mass1 --seed 11 --base-mass-kg 1.0 &
wait
