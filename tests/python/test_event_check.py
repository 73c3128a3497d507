"""scripts/event-check.py on a real `jamrec run`: the independent location of
the contact changes (force balance on the lower end's network, continued
energy, in extended precision) against the recorded brackets.

The default run (2D, N = 32, alpha = 2, seed 1, about 1 s) brackets some 18
changes, most of them one contact formed or opened. An opened contact whose
overlap falls slowly with phi is located by no f64 state better than
eps_mach L / (sigma |dg/dt|) (tens of ulps), so the strict k = 8 ulps verdict
can miss there by a few ulps; --accept-explained counts a disagreement that
the recorded lower end's own precision explains (the script's docstring) as
passing.

Run through scripts/python-tests.sh (venv, pinned versions, JAMREC_BIN).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

JAMREC = (
    os.environ.get("JAMREC_BIN")
    or (os.environ.get("JAMREC_BIN_DIR") and str(Path(os.environ["JAMREC_BIN_DIR"]) / "jamrec"))
    or str(Path(os.environ.get("CARGO_TARGET_DIR", Path.home() / ".cache/jamrec-target")) / "release/jamrec")
)
SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "event-check.py"
RUN_ID = "d2-n32-a2000-s1"


def sh(*args: str | Path, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=timeout, check=False)


def test_event_check_default_run(tmp_path: Path) -> None:
    p = sh(JAMREC, "run", "--out", tmp_path, "--quiet", "--no-timings")
    assert p.returncode == 0, f"jamrec run exited {p.returncode}\n{p.stdout}\n{p.stderr}"
    mcap = tmp_path / f"{RUN_ID}.mcap"
    assert mcap.is_file(), sorted(q.name for q in tmp_path.iterdir())

    p = sh(sys.executable, SCRIPT, mcap, "--json", "--accept-explained")
    assert p.returncode == 0, f"event-check exited {p.returncode}\n{p.stdout[-4000:]}\n{p.stderr}"
    out = json.loads(p.stdout)
    total = out["total"]
    print(f"note: event-check: {json.dumps({k: total[k] for k in ('checked', 'agree', 'disagree', 'skipped')})}, "
          f"largest outside {total['max_outside_ulps']} ulps")
    assert total["checked"] >= 5, total
    assert total["disagree_unexplained"] == 0, out["disagreements"]
    assert total["agree"] >= 5, total
    # Every checked change was located by the simulator and found by the check.
    for r in out["changes"]:
        if "skip" not in r:
            assert r["outcome"].startswith("root") or r["outcome"].startswith("family ends"), r
            assert r["earlier_events"] == [], r


def test_event_check_unreadable(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file\n")
    p = sh(sys.executable, SCRIPT, junk)
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    assert "junk.mcap" in p.stderr
