#!/usr/bin/env bash
# A screenshot of a jamrec recording in the Rerun web viewer, as a person
# would see it, checked by check_png.py: the packing's particles, the
# picture periodic inside the cell's frame (strips along opposite edges
# match), every series panel drawn (log10 lambda_min included) and the
# contact changes marked.
#
#   tests/viewer/screenshot.sh [RUN.rrd]
#
# Without an argument it records a small run first (jamrec run --rerun-save:
# N = 32, P from 1e-6 to 1e-2, 13 states and 18 changes, both kinds).
# jamrec is $JAMREC_BIN, by default $CARGO_TARGET_DIR/release/jamrec.
# Serves the .rrd with `rerun --serve-web` on 127.0.0.1 (free ports), opens the
# viewer in headless Chromium (Debian's, installed with apt-get if missing)
# driven by playwright-core (npm, installed into a cache dir), writes
# tests/viewer/out/viewer.png and checks it with check_png.py (Pillow, from the
# venv of scripts/python-tests.sh). Installs aside, the viewer part is bounded
# by 180 s (JAMREC_SHOT_SECS for the browser's share). Everything it started
# is stopped on exit.
set -euo pipefail
cd "$(dirname "$0")/../.."
here=tests/viewer

export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$(cd "$(dirname "$0")/../.." && pwd)/target}"
jamrec="${JAMREC_BIN:-$CARGO_TARGET_DIR/release/jamrec}"
venv="${JAMREC_VENV:-$HOME/.cache/jamrec-venv}"
node_dir="${JAMREC_NODE_DIR:-$HOME/.cache/jamrec-node}"
playwright_version=1.66.0
out="$here/out/viewer.png"

# ---- tools (not counted in the time bound)
JAMREC_VENV="$venv" scripts/python-tests.sh --setup
if ! command -v chromium >/dev/null; then
    echo "screenshot.sh: installing Debian's chromium" >&2
    apt-get update -qq
    apt-get install -y -qq chromium >/dev/null
fi
if [ "$(node -p "try { require('$node_dir/node_modules/playwright-core/package.json').version } catch (e) { '' }")" != "$playwright_version" ]; then
    npm install --prefix "$node_dir" --no-audit --no-fund --no-save --loglevel=error "playwright-core@$playwright_version"
fi

work=$(mktemp -d)
server_pid=""
cleanup() {
    if [ -n "$server_pid" ]; then
        kill "$server_pid" 2>/dev/null || true
        wait "$server_pid" 2>/dev/null || true
    fi
    rm -rf "$work"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM
deadline=$((SECONDS + 180))

# ---- the recording
if [ $# -ge 1 ]; then
    rrd="$1"
else
    rrd="$work/run.rrd"
    "$jamrec" run --n 32 --p-min 1e-6 --p-max 1e-2 --per-decade 3 --quiet --no-timings \
        --out "$work/out" --rerun-save "$rrd" >/dev/null
fi
test -s "$rrd"

# ---- the servers: web viewer (HTTP) and gRPC, on free loopback ports
read -r web_port grpc_port < <("$venv/bin/python" - <<'PY'
import socket
socks = [socket.socket() for _ in range(2)]
for s in socks:
    s.bind(("127.0.0.1", 0))
print(*(s.getsockname()[1] for s in socks))
PY
)
# The venv's `rerun` is a Python wrapper that runs the real binary as a child:
# start the binary itself, so that the pid killed on exit is the server's.
rerun_bin=$("$venv/bin/python" -c 'import os, rerun_cli; print(os.path.join(os.path.dirname(rerun_cli.__file__), "rerun"))')
"$rerun_bin" --serve-web "$rrd" --bind 127.0.0.1 --web-viewer-port "$web_port" --port "$grpc_port" \
    >"$work/rerun.log" 2>&1 &
server_pid=$!
until curl -fsS -o /dev/null "http://127.0.0.1:$web_port/"; do
    if ! kill -0 "$server_pid" 2>/dev/null || [ $SECONDS -ge $((deadline - 60)) ]; then
        echo "screenshot.sh: the rerun web server did not come up" >&2
        cat "$work/rerun.log" >&2
        exit 1
    fi
    sleep 0.5
done
url="http://127.0.0.1:$web_port/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A$grpc_port%2Fproxy"
echo "screenshot.sh: serving $rrd at $url"

# ---- the browser
mkdir -p "$(dirname "$out")"
rm -f "$out"
left=$((deadline - SECONDS))
status=0
NODE_PATH="$node_dir/node_modules" JAMREC_SHOT_SECS="${JAMREC_SHOT_SECS:-$((left - 15))}" \
    timeout --kill-after=5 "$left" node "$here/shot.js" "$url" "$out" "$venv/bin/python" "$here/check_png.py" || status=$?
if [ "$status" -ne 0 ]; then
    echo "screenshot.sh: the viewer's picture failed the check (exit $status); last screenshot: $out" >&2
    tail -20 "$work/rerun.log" >&2
    exit 1
fi
"$venv/bin/python" "$here/check_png.py" "$out"
echo "screenshot.sh: ok, $out"
