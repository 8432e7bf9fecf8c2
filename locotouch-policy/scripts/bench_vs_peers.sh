#!/usr/bin/env bash
# Runs examples/bench_nets.rs and scripts/peer_bench.py side by side on the same cores, for 1
# and 2 threads, ROUNDS times interleaved (default 3: this machine is shared and noisy), and
# prints each row with the median of both times and the median of the per-round ratios
# (peer / ours: > 1 means we are faster). The JAX rows run twice, with XLA's Eigen pool pinned
# off at one thread (as this script always did) and plain (no flags; the PPO update also
# written with optax, as a new user would): each row is compared with the fastest variant, and
# every variant's median is listed. BEFORE=path/to/an/older/bench_nets adds its median as a
# column (before and after a change, in the same rounds). Needs: pip install numpy onnx
# onnxruntime jax optax.
set -euo pipefail
cd "$(dirname "$0")/.."
rounds="${ROUNDS:-3}"
cargo build --release -q -p locotouch-policy --example bench_nets
bin="$(cargo metadata --format-version 1 --no-deps | python3 -c 'import json,sys; print(json.load(sys.stdin)["target_directory"])')/release/examples/bench_nets"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
for round in $(seq "$rounds"); do
  for threads in 1 2; do
    cores=$([ "$threads" = 1 ] && echo 0 || echo 0,1)
    taskset -c "$cores" "$bin" --threads "$threads" > "$tmp/ours_${threads}_$round"
    if [ -n "${BEFORE:-}" ]; then
      taskset -c "$cores" "$BEFORE" --threads "$threads" > "$tmp/before_${threads}_$round"
    fi
    taskset -c "$cores" python3 scripts/peer_bench.py --threads "$threads" 2>/dev/null > "$tmp/peer_${threads}_$round"
    # JAX as a new user runs it (no XLA flags; the PPO update also with optax), its rows
    # suffixed @plain: each of our rows is compared with the fastest of the peer's variants.
    taskset -c "$cores" python3 scripts/peer_bench.py --threads "$threads" --jax plain --only jax 2>/dev/null \
      | awk '{ if (index($1, "@")) sub(/@/, "@plain+", $1); else $1 = $1 "@plain"; print }' >> "$tmp/peer_${threads}_$round"
  done
done
python3 - "$tmp" "$rounds" <<'EOF'
import statistics, sys
tmp, rounds = sys.argv[1], int(sys.argv[2])
def rows(path):
    out = {}
    for line in open(path):
        parts = line.split()
        if len(parts) >= 2:
            try:
                out[parts[0]] = float(parts[1])
            except ValueError:
                pass
    return out
for threads in (1, 2):
    ours = [rows(f"{tmp}/ours_{threads}_{r}") for r in range(1, rounds + 1)]
    try:
        before = [rows(f"{tmp}/before_{threads}_{r}") for r in range(1, rounds + 1)]
    except FileNotFoundError:
        before = None
    peer = [rows(f"{tmp}/peer_{threads}_{r}") for r in range(1, rounds + 1)]
    print(f"threads {threads} ({rounds} rounds; ratio against the fastest peer variant)")
    print(f"  {'row':<32} {'before':>12} {'ours':>12} {'peer':>12} {'ratio':>8}  peer variants (median us)")
    for name in ours[0]:
        o = [r[name] for r in ours if name in r]
        b = [r[name] for r in before if name in r] if before else []
        bs = f"{statistics.median(b):>12.1f}" if b else f"{'':>12}"
        # The peer's variants of this row: `name` (pinned XLA flags), `name@plain`, ...
        variants = sorted({k for p in peer for k in p if k == name or k.startswith(name + "@")})
        if variants:
            med = {v: statistics.median(p[v] for p in peer if v in p) for v in variants}
            fastest = min(variants, key=lambda v: med[v])
            ratio = statistics.median(pr[fastest] / orow[name] for orow, pr in zip(ours, peer)
                                      if fastest in pr and name in orow)
            listed = ", ".join(f"{v.partition('@')[2] or 'pinned'} {med[v]:.1f}" for v in variants)
            print(f"  {name:<32} {bs} {statistics.median(o):>12.1f} {med[fastest]:>12.1f} {ratio:>8.2f}  {listed}")
        else:
            print(f"  {name:<32} {bs} {statistics.median(o):>12.1f}")
EOF
