#!/usr/bin/env bash
# What each crate costs the user who adds it. For each crate and feature set, a fresh project
# outside this workspace (no [patch]: the crates.io releases of every dependency) depends on it;
# the table gives the packages its build compiles (`cargo tree`, normal dependencies, the crate
# itself included) and what compiling them costs:
#
# The projects use the profile the READMEs recommend (dependencies at opt-level 3).
# - "compile, CPU": the sum of the compile times of those packages (every unit: library,
#   build script and its run), from one clean `cargo build --timings` of a project that depends
#   on every crate with every feature (the union); a package compiles in about the same time
#   whichever crate pulled it in. This is the time on one core.
# - "clean build, wall": a clean `cargo build` of the case's own project on this machine (all
#   its cores), measured only with WALL=1 (each heavy case takes minutes); the union's is
#   always measured (it is the first build of a project that uses everything).
#
#   scripts/crate_costs.sh            # union build (~15 min on 2 cores) + the table
#   WALL=1 scripts/crate_costs.sh     # also every case's own clean build
#   UNION_TIMINGS=report.html UNION_WALL=s scripts/crate_costs.sh  # reuse a union build
#
# Prints a markdown table; writes the union's timing report to target/crate-costs/.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
work=$(mktemp -d /tmp/locotouch-costs.XXXXXX)
trap 'rm -rf "$work"' EXIT
report_dir=$root/target/crate-costs
mkdir -p "$report_dir"

# crate | features ("" = defaults; "-" = --no-default-features)
cases=(
  "locotouch-models|"
  "locotouch-gait|"
  "locotouch-tactile|"
  "locotouch-tactile|serial"
  "locotouch-policy|-"
  "locotouch-policy|"
  "locotouch-env|-"
  "locotouch-env|"
  "locotouch-env|policy"
  "locotouch-discrepancy|"
  "locotouch-discrepancy|dynamics"
  "locotouch-go1|"
  "locotouch-go1|sim"
)

probe() { # dir, dependency lines
  mkdir -p "$1/src"
  cat > "$1/Cargo.toml" <<EOF
[package]
name = "cost-probe"
version = "0.0.0"
edition = "2024"
publish = false

[workspace]

[dependencies]
$2
EOF
  # The profile the crates' READMEs recommend: dependencies optimized (physics and networks
  # at speed), the project's own code quick to build.
  printf '\n[profile.dev.package."*"]\nopt-level = 3\n' >> "$1/Cargo.toml"
  echo 'fn main() {}' > "$1/src/main.rs"
  (cd "$1" && cargo generate-lockfile -q)
}

# The union: every crate, every feature.
union_deps=""
for crate in $(printf '%s\n' "${cases[@]}" | cut -d'|' -f1 | sort -u); do
  union_deps+="$crate = { path = \"$root/$crate\", features = [$(cargo metadata --no-deps \
    --format-version 1 --manifest-path "$root/$crate/Cargo.toml" | python3 -c '
import json, sys
p = [p for p in json.load(sys.stdin)["packages"] if p["name"] == sys.argv[1]][0]
print(", ".join(f"\"{f}\"" for f in p["features"] if f != "default"))' "$crate")] }
"
done
probe "$work/union" "$union_deps"
if [ -n "${UNION_TIMINGS:-}" ]; then
  # A timing report of an earlier clean build of the union (or of tests/consumer, which is the
  # union less serialport), and its wall-clock seconds.
  cp "$UNION_TIMINGS" "$report_dir/union.html"
  union_wall=${UNION_WALL:-?}
else
  start=$(date +%s.%N)
  (cd "$work/union" && CARGO_TARGET_DIR="$work/union/target" cargo build -q --timings)
  union_wall=$(python3 -c "print(f'{$(date +%s.%N) - $start:.0f}')")
  cp "$work"/union/target/cargo-timings/cargo-timing.html "$report_dir/union.html"
fi
# name version -> seconds of every unit of that package.
python3 - "$report_dir/union.html" > "$work/units.tsv" <<'EOF'
import json, re, sys
html = open(sys.argv[1]).read()
data = json.loads(re.search(r"const UNIT_DATA = (\[.*?\]);", html, re.S).group(1))
total = {}
for u in data:
    key = (u["name"].replace("_", "-"), u["version"])
    total[key] = total.get(key, 0.0) + u["duration"]
for (n, v), d in sorted(total.items()):
    print(f"{n}\t{v}\t{d:.2f}")
EOF

echo "| crate | features | packages compiled | compile, CPU (sum of units) | clean build, wall |"
echo "| --- | --- | --- | --- | --- |"
for case in "${cases[@]}"; do
  crate=${case%%|*}
  features=${case#*|}
  dir="$work/${crate}-${features//[^a-z]/_}"
  dep="path = \"$root/$crate\""
  label="default"
  if [ "$features" = "-" ]; then
    dep="$dep, default-features = false"
    label="none (\`--no-default-features\`)"
  elif [ -n "$features" ]; then
    dep="$dep, features = [\"$features\"]"
    label="\`$features\`"
  fi
  probe "$dir" "$crate = { $dep }"
  # The packages of the build (build dependencies and proc macros included; not the probe).
  (cd "$dir" && cargo tree -e normal,build --prefix none --no-dedupe --format '{p}' 2>/dev/null) \
    | sed -E 's/ \(.*$//; s/ v/\t/' | sort -u | grep -v '^cost-probe' > "$dir/packages.tsv"
  packages=$(wc -l < "$dir/packages.tsv")
  cpu=$(python3 - "$work/units.tsv" "$dir/packages.tsv" <<'EOF'
import sys
units = {}
for line in open(sys.argv[1]):
    n, v, d = line.split("\t")
    units[(n, v)] = float(d)
print(f"{sum(units.get(tuple(l.strip().split(chr(9))), 0.0) for l in open(sys.argv[2])):.0f}")
EOF
)
  wall="-"
  if [ -n "${WALL:-}" ]; then
    start=$(date +%s.%N)
    (cd "$dir" && CARGO_TARGET_DIR="$dir/target" cargo build -q)
    wall="$(python3 -c "print(f'{$(date +%s.%N) - $start:.0f}')") s"
    rm -rf "$dir/target"
  fi
  echo "| \`$crate\` | $label | $packages | ${cpu} s | $wall |"
done
union_packages=$(cd "$work/union" && cargo tree -e normal,build --prefix none --no-dedupe \
  --format '{p}' | sed -E 's/ \(.*$//' | sort -u | grep -vc '^cost-probe')
echo
echo "The union (every crate, every feature): $union_packages packages; its clean \`cargo build\`:" \
  "${union_wall} s wall on $(nproc) cores${UNION_TIMINGS:+ (the timing report given)}."
