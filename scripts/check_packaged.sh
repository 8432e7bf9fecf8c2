#!/usr/bin/env bash
# The crates as crates.io would serve them. Packages every publishable crate (`cargo package
# --workspace`), lists what each .crate holds and its size, unpacks them side by side, and
# builds and runs the consumer program (tests/consumer: a BatchEnv stepped, the shipped teacher
# evaluated, the simulated Go1 driven over UDP, a recording diagnosed) against the unpacked
# packages, with no [patch] anywhere: the packages' normalized manifests name each other by
# version, and this script adds the path of the unpacked sibling beside each such version (what
# a registry serving these files would resolve to); every other dependency, rapier3d and
# private-gemm-x86 included, comes from crates.io.
#
#   scripts/check_packaged.sh             # what .ci/run runs
#   LIST_ONLY=1 scripts/check_packaged.sh # package and list only
#   FULL=1 scripts/check_packaged.sh      # also every packaged crate's unit tests and
#                                         # locotouch-env's physics tests, on the release
#
# Writes target/packaged/contents.txt (every file of every .crate with its size). Builds into
# the repository's target directory (CARGO_TARGET_DIR to change it).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
target=${CARGO_TARGET_DIR:-$root/target}
scratch=$target/packaged
version=$(sed -n 's/^version = "\(.*\)"$/\1/p' Cargo.toml | head -1)

# The publishable members (`publish` not false): cargo package would pack the others too.
mapfile -t publishable < <(cargo metadata --no-deps --format-version 1 | python3 -c '
import json, sys
for p in json.load(sys.stdin)["packages"]:
    if p.get("publish") is None:
        print(p["name"])')
rm -f "$target/package"/*.crate
cargo package --no-verify --allow-dirty --quiet $(printf -- '-p %s ' "${publishable[@]}")
rm -rf "$scratch"
mkdir -p "$scratch"
crates=()
: > "$scratch/contents.txt"
for file in "$target"/package/*-"$version".crate; do
  name=$(basename "$file" "-$version.crate")
  crates+=("$name")
  # Current times, not the .crate's fixed ones: a rebuild must see a changed source.
  tar xzmf "$file" -C "$scratch"
  {
    printf '== %s: %s bytes compressed, %s files, %s bytes unpacked\n' "$name" \
      "$(stat -c %s "$file")" "$(tar tzf "$file" | wc -l)" \
      "$(tar tzvf "$file" | awk '{s += $3} END {print s}')"
    tar tzvf "$file" | awk '{printf "  %10d  %s\n", $3, $6}'
  } >> "$scratch/contents.txt"
done
grep '^==' "$scratch/contents.txt"
# crates.io refuses a .crate over 10 MB.
for file in "$target"/package/*-"$version".crate; do
  if [ "$(stat -c %s "$file")" -gt 10000000 ]; then
    echo "$(basename "$file") is over crates.io's 10 MB limit" >&2
    exit 1
  fi
done
[ -n "${LIST_ONLY:-}" ] && exit 0

# Each unpacked package finds its locotouch siblings by path (they are not on crates.io yet).
for c in "${crates[@]}"; do
  sed -i -E "s#^\[((dev-|build-)?dependencies)\.(locotouch-[a-z0-9-]+)\]\$#&\npath = \"../\3-$version\"#" \
    "$scratch/$c-$version/Cargo.toml"
done
if grep -rl 'third_party' "$scratch"/*/Cargo.toml; then
  echo "a packaged manifest points into the repository" >&2
  exit 1
fi

# The consumer, pointed at the unpacked packages.
cp -r tests/consumer "$scratch/consumer"
# The workspace's lock: every dependency the two share at the version the workspace tested
# (cargo drops what the consumer does not use and resolves rapier3d and private-gemm-x86 from
# crates.io).
cp Cargo.lock "$scratch/consumer/Cargo.lock"
sed -i -E "s#path = \"\.\./\.\./(locotouch-[a-z0-9-]+)\"#path = \"../\1-$version\"#" \
  "$scratch/consumer/Cargo.toml"
if grep -q '^\[patch' "$scratch/consumer/Cargo.toml"; then
  echo "the consumer must not patch anything" >&2
  exit 1
fi
cd "$scratch/consumer"
export CARGO_TARGET_DIR="$target"
cargo run
# Which rapier3d the packaged world got: the release, from crates.io.
cargo tree -e normal -i rapier3d --depth 0

if [ -n "${FULL:-}" ]; then
  # Each package its own workspace, built as this repository builds its tests.
  for c in "${crates[@]}"; do
    printf '\n[workspace]\n\n[profile.dev]\nopt-level = 1\n\n[profile.dev.package."*"]\nopt-level = 3\n' \
      >> "$scratch/$c-$version/Cargo.toml"
  done
  for c in "${crates[@]}"; do
    (cd "$scratch/$c-$version" && cargo test --all-features --lib)
  done
  # The physics contract on the released rapier (the robot stands 10 s, contact forces sum to
  # the weight, joint and torque limits hold over 10^5 random steps, the skin reads the object,
  # the rotor inertia acts as MuJoCo's armature...): the tests the fork passes in the workspace.
  (cd "$scratch/locotouch-env-$version" && cargo test --all-features --test physics)
fi
