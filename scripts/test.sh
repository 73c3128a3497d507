#!/usr/bin/env bash
# The whole test suite, in the one build profile shared with the binary
# (release: the dependency tree is compiled once). Run from anywhere.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/jamrec-target}"
cargo build --release --locked --all-targets
cargo test --release --locked -- --test-threads="${JAMREC_TEST_THREADS:-2}"
# The default run must work from a fresh clone, end to end.
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
"$CARGO_TARGET_DIR/release/jamrec" run --out "$out" --quiet
test -s "$out/d2-n32-a2000-s1.jsonl"
echo "scripts/test.sh: all tests passed"
