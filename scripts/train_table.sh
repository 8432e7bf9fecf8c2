#!/usr/bin/env bash
# The paper's table from nothing, in one command: locomotion, the transport teacher from it,
# the tactile student (BC + DAgger) from the teacher, and both evaluated; each stage on its
# own wall-clock budget, ending on a checkpoint. Stop it at any time (Ctrl-C) and run the same
# command again: finished stages are skipped, the interrupted one resumes from its last
# checkpoint with what is left of its budget.
#
#   scripts/train_table.sh [--out DIR] [--minutes LOCOMOTION,TEACHER,STUDENT]
#                          [--trajectories N] [--threads N] [--mirror MODE] [--smoke]
#
# Defaults: --out runs/table, --minutes 20,20,30 (57 min on the project's 2-core Zen 5 VM, where
# they reach teacher and student 100 % T-10s; docs/training.md; on a CPU three times
# slower per sample: --minutes 50,33,65), --trajectories 1000 per task (the paper's 8,000:
# --trajectories 8000, about 19 min a policy here), --threads 2, --mirror off (PPO's left-right symmetry for the locomotion
# and teacher stages: off, augment, loss or both; `train --mirror`). --smoke runs every stage
# in about a minute each on tiny batches (the pipeline's check, not a policy).
#
# Writes DIR/locomotion, DIR/teacher (model directories as models/teacher_warm: config.json,
# ppo_last.safetensors, training.csv, training.png), DIR/student (as models/student), their
# evaluations (eval_*.json), DIR/results.md (the table) and DIR/stages.md (each stage's wall
# clock). A stage's elapsed seconds are kept in DIR/<stage>/.stage_seconds, its end in
# DIR/<stage>/.stage_done.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v cargo >/dev/null 2>&1; then
  [ -x "$HOME/.cargo/bin/cargo" ] || curl https://sh.rustup.rs -sSf | sh -s -- -y --profile minimal
  export PATH="$HOME/.cargo/bin:$PATH"
fi

out=runs/table
minutes=20,20,30
trajectories=1000
threads=2
mirror=off
smoke=0
while [ $# -gt 0 ]; do
  case "$1" in
    --out) out=$2; shift 2 ;;
    --minutes) minutes=$2; shift 2 ;;
    --trajectories) trajectories=$2; shift 2 ;;
    --threads) threads=$2; shift 2 ;;
    --mirror) mirror=$2; shift 2 ;;
    --smoke) smoke=1; shift ;;
    -h|--help) sed -n '2,21p' "$0"; exit 0 ;;
    *) echo "unknown argument: $1 (see --help)" >&2; exit 2 ;;
  esac
done
IFS=, read -r min_loco min_teacher min_student <<<"$minutes"
for m in "$min_loco" "$min_teacher" "$min_student"; do
  if ! awk -v m="$m" 'BEGIN { exit !(m + 0 > 0) }'; then
    echo "--minutes takes three positive numbers, LOCOMOTION,TEACHER,STUDENT (got '$minutes')" >&2
    exit 2
  fi
done

# The recipe (docs/training.md), or its tiny form for --smoke.
envs=512
iterations=100000
student_args=()
eval_worlds=1000
if [ "$smoke" = 1 ]; then
  envs=32
  iterations=4
  student_args=(--envs 16 --bc-steps 2000 --dagger-iterations 1 --steps-per-iteration 1000
    --bc-epochs 1 --epochs-per-iteration 1)
  trajectories=16
  eval_worlds=16
fi

cargo build --release --example train --example distill --example evaluate
bin="${CARGO_TARGET_DIR:-target}/release/examples"
mkdir -p "$out"

# The running stage's seconds (those before this run plus this run's) into its directory.
stage_dir='' stage_before=0 stage_start=0
record_stage() {
  [ -n "$stage_dir" ] || return 0
  awk -v s="$stage_start" -v d="$stage_before" -v n="$(date +%s.%N)" \
    'BEGIN { printf "%.1f\n", d + n - s }' >"$stage_dir/.stage_seconds"
}

# stage NAME BUDGET_MINUTES CHECKPOINT -- FRESH_ARGS... -- RESUME_ARGS...
# Runs the stage's command with what is left of its budget (fresh, or resumed when its
# checkpoint exists), and adds the seconds it took to DIR/NAME/.stage_seconds, also when it
# is interrupted.
stage() {
  local name=$1 budget=$2 checkpoint=$3
  shift 4
  local fresh=() resume=()
  while [ "$1" != -- ]; do fresh+=("$1"); shift; done
  shift
  resume=("$@")
  local dir="$out/$name"
  if [ -e "$dir/.stage_done" ]; then
    echo "== $name: done before ($(cat "$dir/.stage_seconds") s)"
    return
  fi
  mkdir -p "$dir"
  local before
  before=$(cat "$dir/.stage_seconds" 2>/dev/null || echo 0)
  local left
  left=$(awk -v b="$budget" -v d="$before" 'BEGIN { printf "%.3f", b - d / 60 }')
  if awk -v l="$left" 'BEGIN { exit !(l <= 0.05) }'; then
    touch "$dir/.stage_done"
    echo "== $name: its budget is spent ($before s)"
    return
  fi
  stage_dir=$dir stage_before=$before stage_start=$(date +%s.%N)
  # An interruption (Ctrl-C, a kill) or a failure still counts the time spent (bash runs no
  # EXIT trap when a signal ends it, hence the INT and TERM traps).
  trap 'record_stage' EXIT
  trap 'record_stage; trap - EXIT INT TERM; exit 130' INT TERM
  if [ -e "$dir/$checkpoint" ]; then
    echo "== $name: resuming, $left of $budget min left"
    "${resume[@]}" --budget-minutes "$left"
  else
    echo "== $name: $left of $budget min (from the start: no checkpoint yet)"
    "${fresh[@]}" --budget-minutes "$left"
  fi
  record_stage
  trap - EXIT INT TERM
  stage_dir=''
  touch "$dir/.stage_done"
}

stage locomotion "$min_loco" ppo_last.safetensors -- \
  "$bin/train" --task locomotion --privileged-critic --envs "$envs" --seed 1 \
  --iterations "$iterations" --threads "$threads" --mirror "$mirror" --out "$out/locomotion" -- \
  "$bin/train" --out "$out/locomotion" --resume --iterations "$iterations" --threads "$threads"
stage teacher "$min_teacher" ppo_last.safetensors -- \
  "$bin/train" --task teacher --privileged-critic --init-from "$out/locomotion" --envs "$envs" \
  --seed 2 --iterations "$iterations" --threads "$threads" --mirror "$mirror" \
  --out "$out/teacher" -- \
  "$bin/train" --out "$out/teacher" --resume --iterations "$iterations" --threads "$threads"
stage student "$min_student" dagger_last.safetensors -- \
  "$bin/distill" --teacher "$out/teacher" --out "$out/student" --threads "$threads" \
  "${student_args[@]}" -- \
  "$bin/distill" --teacher "$out/teacher" --out "$out/student" --resume --threads "$threads"

rm -f "$out/results.md"
for model in teacher student; do
  "$bin/evaluate" --model "$out/$model" --trajectories "$trajectories" --worlds "$eval_worlds" \
    --threads "$threads" --json "$out/$model/eval_$model.json" --markdown "$out/results.md"
done
{
  echo "| stage | budget, min | wall clock, min |"
  echo "| --- | --- | --- |"
  for s in locomotion:"$min_loco" teacher:"$min_teacher" student:"$min_student"; do
    name=${s%%:*}
    awk -v n="$name" -v b="${s#*:}" -v d="$(cat "$out/$name/.stage_seconds")" \
      'BEGIN { printf "| %s | %s | %.1f |\n", n, b, d / 60 }'
  done
} >"$out/stages.md"
echo
cat "$out/stages.md"
echo
cat "$out/results.md"
