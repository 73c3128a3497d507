#!/usr/bin/env bash
# The whole test suite, in the one build profile shared with the binary
# (release: the dependency tree is compiled once). Run from anywhere.
#
# 1. cargo tests (unit, integration, CLI at the process boundary);
# 2. the Python side (scripts/python-tests.sh: a venv with mcap,
#    mcap-protobuf-support, rerun-sdk 0.36.3, pyarrow, polars, duckdb);
# 3. the viewer screenshot (tests/viewer/screenshot.sh: rerun --serve-web and
#    headless Chromium, installed with apt-get if missing);
# 4. a study as a Slurm job array on a single-node cluster started here
#    (scripts/slurm-test.sh: slurm-wlm and munge from apt-get if missing);
# 5. the default run, end to end;
# 6. the README's install command into a temporary root, from the same
#    target directory (nothing is built again).
set -euo pipefail
cd "$(dirname "$0")/.."
# The default target directory is cargo's own (./target), the one the README's
# first command (`cargo run --release -- run`) builds into, so the two share
# one build; CI sets CARGO_TARGET_DIR to a directory kept between runs.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
cargo build --release --locked --workspace --all-targets
cargo test --release --locked --workspace -- --test-threads="${JAMREC_TEST_THREADS:-2}"
scripts/python-tests.sh
tests/viewer/screenshot.sh
scripts/slurm-test.sh
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
"$CARGO_TARGET_DIR/release/jamrec" run --out "$out" --quiet
"$CARGO_TARGET_DIR/release/jamrec" inspect "$out/d2-n32-a2000-s1.mcap" | grep -q ", complete"
cargo install --locked --path . --root "$out/install" --quiet
"$out/install/bin/jamrec" --version | grep -q "^jamrec "
"$out/install/bin/jamreplay" --help | grep -q "Usage: jamreplay"
"$out/install/bin/jamrec" inspect "$out/d2-n32-a2000-s1.mcap" | grep -q ", complete"
echo "scripts/test.sh: all tests passed"
