#!/usr/bin/env bash
# The Python-side tests of the recordings (tests/python): MCAP files decoded
# with the official `mcap` + `mcap-protobuf-support` readers, JSON Lines
# copies compared bit for bit, Rerun files checked with the `rerun` CLI, the
# exports read by ASE and by LAMMPS's own Python module (the `lammps` wheel
# with the `mpich` wheel's libmpi.so.12 in $venv/lib, which test_lammps.py
# puts on LD_LIBRARY_PATH for its LAMMPS subprocess only; nothing here sets
# it).
#
# Needs a built binary (cargo build --release); the venv is created and
# filled on first use and reused afterwards (pip runs again only when
# tests/python/requirements.txt or the interpreter changes).
#
#   scripts/python-tests.sh [PYTEST ARGS...]   run the tests
#   scripts/python-tests.sh --setup            only make sure the venv is ready
#
# Environment: JAMREC_VENV (default ~/.cache/jamrec-venv), JAMREC_BIN
# (default $CARGO_TARGET_DIR/release/jamrec), CARGO_TARGET_DIR (default
# <repo>/target), PYTHON (default python3).
set -euo pipefail
cd "$(dirname "$0")/.."

export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$(cd "$(dirname "$0")/.." && pwd)/target}"
venv="${JAMREC_VENV:-$HOME/.cache/jamrec-venv}"
req=tests/python/requirements.txt

if [ ! -x "$venv/bin/python" ]; then
    "${PYTHON:-python3}" -m venv "$venv"
fi
stamp="$venv/.jamrec-requirements"
want="$("$venv/bin/python" -c 'import sys; print(sys.version)')
$(cat "$req")"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    rm -f "$stamp"
    "$venv/bin/python" -m pip install --disable-pip-version-check --no-input -q -r "$req"
    printf '%s' "$want" >"$stamp"
    # The viewer's usage statistics could not be sent from here anyway.
    "$venv/bin/rerun" analytics disable >/dev/null 2>&1 || true
fi

if [ "${1:-}" = "--setup" ]; then
    exit 0
fi

export JAMREC_BIN="${JAMREC_BIN:-$CARGO_TARGET_DIR/release/jamrec}"
if [ ! -x "$JAMREC_BIN" ]; then
    echo "python-tests.sh: no jamrec binary at $JAMREC_BIN (cargo build --release first)" >&2
    exit 1
fi
export PATH="$venv/bin:$PATH"
exec "$venv/bin/python" -m pytest -p no:cacheprovider -q tests/python "$@"
