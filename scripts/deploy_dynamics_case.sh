#!/usr/bin/env bash
# The dynamics tier on the deployment stack's own recordings (issue 16): the shipped student
# carries a cylinder on the simulated Go1 through `deploy` (the 500 Hz loop, the 50 Hz policy,
# UDP on loopback, the paper's transport script) three times, recorded as a real run is (no
# base velocity: the tier estimates it by leg odometry). Seed 1 is the healthy reference, seed
# 3 a second healthy run, seed 2 hides a trunk 1.5 kg heavier. Real time: about 2 minutes.
# Usage: scripts/deploy_dynamics_case.sh [OUT_DIR]
set -euo pipefail
out=${1:-runs/deploy_dynamics}
mkdir -p "$out"
cargo build --release --example deploy --example sim_gap
run() {
  target/release/examples/deploy --robot sim --checkpoint models/student/student.safetensors \
    --operator script:transport-steered --seconds 0 --seed "$1" \
    --sim-config "examples/configs/$2.json" --record "$out/$3.jsonl" | tail -1
}
run 1 sim_go1_healthy healthy_s1
run 3 sim_go1_healthy healthy_s3
run 2 sim_go1_heavier heavier_s2
for case in healthy_s3 heavier_s2; do
  target/release/examples/sim_gap --measured "$out/$case.jsonl" \
    --dynamics-reference "$out/healthy_s1.jsonl" --report "$out/$case.report.json" |
    grep -E "dynamics (tier|reference)"
done
