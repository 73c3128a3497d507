#!/usr/bin/env bash
# Peak memory of `jamreplay report` and `jamreplay archive` on 100 and 1,000
# recordings (hard links to one N = 128 default recording), measured with
# /usr/bin/time -v (maximum resident set size). Usage:
#
#   scripts/replay-memory.sh [COUNTS...]      # default: 100 1000
#
# The binaries are taken from $CARGO_TARGET_DIR/release (default ./target);
# JAMREPLAY=path measures another jamreplay on the same recordings.
set -euo pipefail
cd "$(dirname "$0")/.."
bin="${CARGO_TARGET_DIR:-$PWD/target}/release"
replay="${JAMREPLAY:-$bin/jamreplay}"
counts=("$@")
[ ${#counts[@]} -gt 0 ] || counts=(100 1000)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$bin/jamrec" run --n 128 --out "$work/one" --quiet --no-timings
src="$work/one/d2-n128-a2000-s1.mcap"
printf 'one recording: %s bytes\n' "$(stat -c %s "$src")"
printf '%-8s %-8s %14s %10s\n' command runs max_rss_MiB wall_s
for count in "${counts[@]}"; do
    dir="$work/runs-$count"
    mkdir -p "$dir"
    for i in $(seq -w 1 "$count"); do
        ln "$src" "$dir/r$i.mcap"
    done
    for cmd in report archive; do
        out="$work/out-$cmd-$count"
        /usr/bin/time -v -o "$work/time" "$replay" "$cmd" "$dir" --out "$out" >/dev/null
        rss=$(awk -F': ' '/Maximum resident set size/ {print $2}' "$work/time")
        wall=$(awk -F': ' '/Elapsed \(wall clock\)/ {print $2}' "$work/time")
        printf '%-8s %-8s %14.1f %10s\n' "$cmd" "$count" "$(echo "$rss / 1024" | bc -l)" "$wall"
        rm -rf "$out"
    done
done
