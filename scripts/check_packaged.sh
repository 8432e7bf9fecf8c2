#!/usr/bin/env bash
# The crates as crates.io would serve them. Packages every publishable crate (`cargo package
# --workspace`), lists what each .crate holds and its size, unpacks them into a scratch
# workspace that has no [patch] for rapier3d or private-gemm-x86 (only for the locotouch crates
# themselves, which a registry would serve), and there builds every packaged crate with all its
# features and runs its unit tests against the crates.io dependencies alone.
#
#   scripts/check_packaged.sh            # what .ci/run runs
#   LIST_ONLY=1 scripts/check_packaged.sh  # package and list only
#
# Writes target/packaged/contents.txt (every file of every .crate with its size). The scratch
# workspace shares the repository's target directory, so the dependencies the consumer program
# (tests/consumer) built are reused.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
target=${CARGO_TARGET_DIR:-$root/target}
scratch=$target/packaged
version=$(sed -n 's/^version = "\(.*\)"$/\1/p' Cargo.toml | head -1)

rm -rf "$target/package"/*.crate
cargo package --workspace --no-verify --allow-dirty --quiet
rm -rf "$scratch"
mkdir -p "$scratch"
crates=()
: > "$scratch/contents.txt"
for file in "$target"/package/*-"$version".crate; do
  name=$(basename "$file" "-$version.crate")
  crates+=("$name")
  tar xzf "$file" -C "$scratch"
  {
    printf '== %s: %s bytes compressed, %s files, %s bytes unpacked\n' "$name" \
      "$(stat -c %s "$file")" "$(tar tzf "$file" | wc -l)" \
      "$(tar tzvf "$file" | awk '{s += $3} END {print s}')"
    tar tzvf "$file" | awk '{printf "  %10d  %s\n", $3, $6}'
  } >> "$scratch/contents.txt"
done
grep '^==' "$scratch/contents.txt"
[ -n "${LIST_ONLY:-}" ] && exit 0

# The scratch workspace: the unpacked crates as members; only the locotouch crates patched
# (they are not on crates.io yet; a registry would serve exactly these files).
{
  echo '[workspace]'
  echo 'resolver = "3"'
  printf 'members = ['
  for c in "${crates[@]}"; do printf '"%s-%s", ' "$c" "$version"; done
  echo ']'
  echo
  echo '[patch.crates-io]'
  for c in "${crates[@]}"; do printf '%s = { path = "%s-%s" }\n' "$c" "$c" "$version"; done
  echo
  echo '[profile.dev]'
  echo 'opt-level = 1'
  echo '[profile.dev.package."*"]'
  echo 'opt-level = 3'
} > "$scratch/Cargo.toml"
cp Cargo.lock "$scratch/Cargo.lock"

cd "$scratch"
export CARGO_TARGET_DIR="$target"
if grep -q 'path = "third_party' Cargo.toml; then
  echo "the scratch workspace patches a third-party crate" >&2
  exit 1
fi
cargo build --workspace --all-features
# Which rapier3d the packaged world got: the release, from crates.io.
cargo tree -p locotouch-env --all-features -e normal -i rapier3d --depth 0
cargo test --workspace --all-features --lib
