"""`jamrec export --format extxyz` read back by ASE, against the run's JSON
Lines copy: every ladder state a frame, positions and diameters bit for bit,
the cell the Lees-Edwards box, the rattler flags, the frame's info, the
non-affine displacements, and forces whose balance matches the force ratio
the protocol recorded (computed independently: the export recomputes the
forces from the positions, the protocol measured them as it ran).

Run through scripts/python-tests.sh (venv, pinned versions, JAMREC_BIN).
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import ase.io
import numpy as np
import pytest

JAMREC = os.environ.get("JAMREC_BIN") or str(
    Path(os.environ.get("CARGO_TARGET_DIR", Path.home() / ".cache/jamrec-target")) / "release/jamrec"
)
RUN_ARGS = ["--n", "16", "--p-min", "1e-6", "--p-max", "1e-2", "--per-decade", "2", "--quiet", "--no-timings"]
RUN_ID = "d2-n16-a2000-s1"
LADDER = 3


def sh(*args, cwd, check=True):
    p = subprocess.run([str(a) for a in args], capture_output=True, text=True, cwd=cwd, check=False)
    if check:
        assert p.returncode == 0, f"{args} exited {p.returncode}\n{p.stdout}\n{p.stderr}"
    return p


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    d = tmp_path_factory.mktemp("export")
    sh(JAMREC, "run", *RUN_ARGS, "--out", d, "--jsonl", d / "copy.jsonl", cwd=d)
    records = [json.loads(line) for line in (d / "copy.jsonl").read_text().splitlines()]
    states = [r["message"] for r in records if r["topic"] == "/packing/state" and r["message"].get("phase") == LADDER]
    moduli = {r["message"].get("state_index", 0): r["message"] for r in records
              if r["topic"] == "/moduli" and r["message"].get("phase") == LADDER}
    disp = {r["message"].get("state_index", 0): r["message"] for r in records if r["topic"] == "/packing/displacement"}
    return d, states, moduli, disp


def test_every_ladder_state_reads_back_in_ase(run):
    d, states, moduli, disp = run
    sh(JAMREC, "export", d / f"{RUN_ID}.mcap", "--out", d / "all.xyz", cwd=d)
    frames = ase.io.read(d / "all.xyz", index=":")
    assert len(frames) == len(states) >= 5
    for a, s in zip(frames, states):
        n, dim = len(s["diameters"]), s["dim"]
        pos = np.array(s["positions"], dtype=float).reshape(n, dim)
        # Bit for bit: the export writes 17 significant digits.
        assert np.array_equal(a.positions[:, :dim], pos)
        assert np.all(a.positions[:, dim:] == 0.0)
        assert np.array_equal(a.arrays["diameter"], np.array(s["diameters"]))
        assert np.array_equal(a.arrays["radius"], 0.5 * np.array(s["diameters"]))
        small = min(s["diameters"])
        assert list(a.arrays["type"]) == [int(x > small) for x in s["diameters"]]
        assert a.get_chemical_symbols() == ["He" if x > small else "H" for x in s["diameters"]]
        # The cell is the (unsheared) box in the x-y plane.
        L = s["box_len"]
        assert np.array_equal(a.cell.array, np.array([[L, 0, 0], [s.get("strain", 0.0) * L, L, 0], [0, 0, L]]))
        assert list(a.pbc) == [True, True, dim == 3]
        rattlers = set(s.get("rattlers", []))
        assert [bool(x) for x in a.arrays["rattler"]] == [i in rattlers for i in range(n)]
        k = s.get("state_index", 0)
        assert a.info["state_index"] == k
        assert a.info["pressure"] == s["pressure"] and a.info["phi"] == s["phi"]
        assert a.info["excess_contacts"] == s.get("excess_contacts", 0)
        assert a.info["G"] == moduli[k]["g"] and a.info["B"] == moduli[k]["bulk"]
        assert a.info["run_id"] == RUN_ID
        if k in disp:
            u = np.array(disp[k]["nonaffine_displacement"], dtype=float).reshape(n, dim)
            assert np.array_equal(a.arrays["nonaffine"][:, :dim], u)
        # Forces: Newton's third law to rounding, and the largest net force on
        # a non-rattler over the mean contact force equals the ratio the
        # protocol recorded (it measured the same state as it ran).
        f = a.arrays["force"][:, :dim]
        scale = s["mean_contact_force"]
        assert np.abs(f.sum(axis=0)).max() <= 1e-10 * scale * n
        backbone = [i for i in range(n) if i not in rattlers]
        ratio = np.linalg.norm(f[backbone], axis=1).max() / scale
        assert ratio == pytest.approx(s["max_force_ratio"], rel=1e-6, abs=1e-3 * s["force_floor_ratio"])


def test_one_state_and_bad_input(run):
    d, states, _, _ = run
    k = states[2].get("state_index", 0)
    sh(JAMREC, "export", d / f"{RUN_ID}.mcap", "--state", k, "--out", d / "one.xyz", cwd=d)
    frames = ase.io.read(d / "one.xyz", index=":")
    assert len(frames) == 1 and frames[0].info["state_index"] == k
    # An unknown state: exit 2, one line naming it, nothing written.
    p = sh(JAMREC, "export", d / f"{RUN_ID}.mcap", "--state", 999, "--out", d / "none.xyz", cwd=d, check=False)
    assert p.returncode == 2 and "no ladder state 999" in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert not (d / "none.xyz").exists()
    # An existing output without --force: exit 2, the file untouched.
    before = (d / "one.xyz").read_bytes()
    p = sh(JAMREC, "export", d / f"{RUN_ID}.mcap", "--out", d / "one.xyz", cwd=d, check=False)
    assert p.returncode == 2 and "--force" in p.stderr
    assert (d / "one.xyz").read_bytes() == before
    # Not a recording: exit 2.
    (d / "junk.mcap").write_bytes(b"not an mcap file")
    p = sh(JAMREC, "export", d / "junk.mcap", "--out", d / "junk.xyz", cwd=d, check=False)
    assert p.returncode in (2, 3) and len(p.stderr.strip().splitlines()) == 1
    assert not (d / "junk.xyz").exists()
