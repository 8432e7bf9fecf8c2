#!/usr/bin/env bash
# The project's own result in minutes on a fresh machine: the paper's success table for the
# shipped teacher and student (models/table_teacher, models/table_student: what
# scripts/train_table.sh trained from nothing and locotouch-models embeds; 200 trajectories per
# task, --full for the paper's 8,000), and the deployment demo on the simulated Go1 (the paper
# recipe's student, models/student, carries a cylinder drawn from
# the training distribution: stand up, load, 6 m at 0.3 m/s with the heading held, a 90 degree
# turn, stop, lie down), recorded for the discrepancy workflow (`sim_gap --measured out/deploy.jsonl`).
# Writes out/results.md, out/eval_*.json, out/deploy.{jsonl,png,json,txt}.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v cargo >/dev/null 2>&1; then
  [ -x "$HOME/.cargo/bin/cargo" ] || curl https://sh.rustup.rs -sSf | sh -s -- -y --profile minimal
  export PATH="$HOME/.cargo/bin:$PATH"
fi
trajectories=200
worlds=200
if [ "${1:-}" = "--full" ]; then trajectories=8000; worlds=1000; fi
out=out
mkdir -p "$out"
rm -f "$out/results.md"
cargo build --release --example evaluate --example deploy
bin="${CARGO_TARGET_DIR:-target}/release/examples"
for model in table_teacher table_student; do
  "$bin/evaluate" --model "models/$model" --trajectories "$trajectories" --worlds "$worlds" \
    --json "$out/eval_$model.json" --markdown "$out/results.md"
done
"$bin/deploy" --robot sim --checkpoint models/student/student.safetensors \
  --operator script:transport-steered --seconds 0 --seed 1 \
  --record "$out/deploy.jsonl" --figure "$out/deploy.png" --report "$out/deploy.json" \
  | tee "$out/deploy.txt"
echo
cat "$out/results.md"
grep "simulated robot: base height" "$out/deploy.txt" || true
