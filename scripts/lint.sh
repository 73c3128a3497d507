#!/usr/bin/env bash
# The style checks that are not part of the test suite: rustfmt and clippy
# with every warning an error, on the whole workspace (libraries, binaries,
# tests, benches, examples). Run before each commit that touches Rust code.
#
# Clippy needs the dependency tree compiled in check mode, a build separate
# from the release build the tests share (about 34 min cold on the 2-core
# machine of 2026-12-19, with two other builds running; after that a few
# seconds to a minute). It is kept out of scripts/test.sh and CI for that
# reason, in its own target directory so it never invalidates the release
# build: JAMREC_CLIPPY_TARGET (default ~/.cache/jamrec-clippy).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo fmt --all --check
CARGO_TARGET_DIR="${JAMREC_CLIPPY_TARGET:-$HOME/.cache/jamrec-clippy}" \
    cargo clippy --release --locked --workspace --all-targets -- -D warnings
echo "scripts/lint.sh: fmt and clippy clean"
