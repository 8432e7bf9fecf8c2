#!/usr/bin/env bash
# Runs examples/bench_nets.rs and scripts/peer_bench.py side by side on the same cores, for 1
# and 2 threads, and prints each row with both times and the ratio (peer / ours: > 1 means we
# are faster). Needs: pip install numpy onnx onnxruntime jax.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q -p locotouch-policy --example bench_nets
bin="$(cargo metadata --format-version 1 --no-deps | python3 -c 'import json,sys; print(json.load(sys.stdin)["target_directory"])')/release/examples/bench_nets"
for threads in 1 2; do
  cores=$([ "$threads" = 1 ] && echo 0 || echo 0,1)
  ours=$(taskset -c "$cores" "$bin" --threads "$threads")
  peer=$(taskset -c "$cores" python3 scripts/peer_bench.py --threads "$threads" 2>/dev/null)
  echo "threads $threads"
  printf '  %-24s %12s %12s %8s\n' row ours_us peer_us ratio
  while read -r name us; do
    p=$(echo "$peer" | awk -v n="$name" '$1 == n {print $2}')
    if [ -n "$p" ]; then
      printf '  %-24s %12.1f %12.1f %8.2f\n' "$name" "$us" "$p" "$(echo "$p / $us" | bc -l)"
    fi
  done <<< "$ours"
done
