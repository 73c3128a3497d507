"""`jamrec export --format extxyz` read back by ASE, against the run's JSON
Lines copy: every ladder state a frame, positions and diameters bit for bit,
the cell the Lees-Edwards box, the rattler flags, the frame's info, the
non-affine displacements, and forces whose balance matches the force ratio
the protocol recorded (computed independently: the export recomputes the
forces from the positions, the protocol measured them as it ran). Then
`jamrec moduli` on the exports and on extended XYZ files ASE writes with
non-diagonal cells (test_lammps.py reads the LAMMPS export with LAMMPS).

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
        # The export and the protocol sum the same pair forces in different
        # orders: they differ by rounding, a small fraction of the floor
        # (up to 2e-3 floors measured on this run; 1e-3 floors failed on
        # an ulp change of a rattler's position).
        assert ratio == pytest.approx(s["max_force_ratio"], rel=1e-6, abs=0.1 * s["force_floor_ratio"])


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


def read_lammps_data(path):
    """A LAMMPS data file (atom_style sphere) parsed here, independently of
    the exporter: header counts, box and tilt, the harmonic/cut pair
    coefficients from its comments, and the Atoms section."""
    lines = path.read_text().splitlines()
    out = {"coeff": {}}
    atoms = []
    section = None
    for line in lines[1:]:
        text = line.strip()
        if text.startswith("#   pair_coeff"):
            _, _, i, j, k, rc = text.split()
            out["coeff"][(int(i), int(j))] = (float(k), float(rc))
            continue
        if not text or text.startswith("#"):
            continue
        if text.startswith("Atoms"):
            section = "atoms"
            continue
        f = text.split()
        if section == "atoms":
            atoms.append(f)
        elif f[-1] == "atoms":
            out["n"] = int(f[0])
        elif f[-2:] == ["atom", "types"]:
            out["types"] = int(f[0])
        elif f[-2:] == ["xlo", "xhi"]:
            out["x"] = (float(f[0]), float(f[1]))
        elif f[-2:] == ["ylo", "yhi"]:
            out["y"] = (float(f[0]), float(f[1]))
        elif f[-2:] == ["zlo", "zhi"]:
            out["z"] = (float(f[0]), float(f[1]))
        elif f[-3:] == ["xy", "xz", "yz"]:
            out["tilt"] = tuple(float(x) for x in f[:3])
    a = np.array(atoms, dtype=float)
    out["id"], out["type"] = a[:, 0].astype(int), a[:, 1].astype(int)
    out["diameter"], out["density"] = a[:, 2], a[:, 3]
    out["box"] = out.pop("x")
    out["x"], out["image"] = a[:, 4:7], a[:, 7:10].astype(int)
    return out


def test_lammps_data_reproduces_the_state_and_its_energy(run):
    """`jamrec export --format lammps`: one state; unwrapped with its image
    flags it gives the recorded positions; the masses are 1; and the pair
    style in its comment (harmonic/cut, K = 1 / (2 sigma^2), r_c = sigma)
    evaluated here over all pairs of the file's atoms gives the energy the
    protocol recorded for that state."""
    d, states, _, _ = run
    s = states[3]
    k = s.get("state_index", 0)
    out = d / "state.data"
    sh(JAMREC, "export", d / f"{RUN_ID}.mcap", "--format", "lammps", "--state", k, "--out", out, cwd=d)
    text = out.read_text()
    assert f"state {k} " in text.splitlines()[0]
    lmp = read_lammps_data(out)
    n, dim, L = len(s["diameters"]), s["dim"], s["box_len"]
    gamma = s.get("strain", 0.0)
    assert lmp["n"] == n and lmp["types"] == 2 and list(lmp["id"]) == list(range(1, n + 1))
    assert lmp["tilt"][0] == pytest.approx((gamma - round(gamma)) * L, abs=1e-15)
    diam = np.array(s["diameters"])
    assert np.array_equal(lmp["diameter"], diam)
    small = diam.min()
    assert list(lmp["type"]) == [2 if x > small else 1 for x in diam]
    # LAMMPS's read_data multiplies the density by the sphere's volume, in
    # 2D too (test_lammps.py reads the masses back with LAMMPS).
    assert np.allclose(lmp["density"] * np.pi * diam**3 / 6, 1.0, rtol=1e-15)
    # Unwrap: x = x_w + ix a + iy b + iz c, a = (L,0,0), b = (gamma_r L, L, 0).
    g = lmp["tilt"][0] / L
    ix, iy, iz = lmp["image"].T
    x = lmp["x"].copy()
    x[:, 0] += ix * L + iy * g * L
    x[:, 1] += iy * L
    x[:, 2] += iz * L
    pos = np.array(s["positions"], dtype=float).reshape(n, dim)
    assert np.allclose(x[:, :dim], pos, rtol=0, atol=4 * np.finfo(float).eps * L)
    # Wrapped into the cell.
    w = lmp["x"]
    assert np.all(w[:, 1] >= 0) and np.all(w[:, 1] < L)
    # The energy of the pair style in the comment, over all pairs.
    energy = 0.0
    for i in range(n):
        for j in range(i + 1, n):
            dx = w[i, :dim] - w[j, :dim]
            ny = np.round(dx[1] / L)
            dx[1] -= ny * L
            dx[0] -= ny * g * L
            dx[0] -= np.round(dx[0] / L) * L
            if dim == 3:
                dx[2] -= np.round(dx[2] / L) * L
            r = np.linalg.norm(dx)
            K, rc = lmp["coeff"][tuple(sorted((int(lmp["type"][i]), int(lmp["type"][j]))))]
            if r < rc:
                energy += K * (rc - r) ** 2
    assert energy == pytest.approx(s["energy"], rel=1e-9)
    # A data file holds one state: --all is refused with one line, exit 2.
    p = sh(JAMREC, "export", d / f"{RUN_ID}.mcap", "--format", "lammps", "--all", "--out", d / "all.data",
           cwd=d, check=False)
    assert p.returncode == 2 and "one state" in p.stderr and not (d / "all.data").exists()
    # By default the last ladder state.
    sh(JAMREC, "export", d / f"{RUN_ID}.mcap", "--format", "lammps", "--out", d / "last.data", cwd=d)
    last = states[-1].get("state_index", 0)
    assert f"state {last} " in (d / "last.data").read_text().splitlines()[0]


def test_jamrec_moduli_reads_its_exports_back(run):
    """`jamrec moduli` on an exported extxyz frame and LAMMPS data file gives
    the moduli the protocol recorded for that state: bit for bit from extxyz
    (positions written with 17 digits), to 1e-9 from LAMMPS (positions
    wrapped into the cell and unwrapped by the image flags); a file that
    gives no alpha is refused with one line unless --alpha is passed."""
    d, states, moduli, _ = run
    for s in states[1::2]:
        k = s.get("state_index", 0)
        want = moduli[k]
        for fmt, name in [("extxyz", f"m{k}.xyz"), ("lammps", f"m{k}.data")]:
            sh(JAMREC, "export", d / f"{RUN_ID}.mcap", "--format", fmt, "--state", k, "--out", d / name,
               "--force", cwd=d)
            got = json.loads(sh(JAMREC, "moduli", d / name, "--no-numeric", "--json", cwd=d).stdout)
            if fmt == "extxyz":
                assert (got["g"], got["bulk"], got["pressure"]) == (want["g"], want["bulk"], s["pressure"])
            else:
                assert got["g"] == pytest.approx(want["g"], rel=1e-9, abs=1e-12)
                assert got["bulk"] == pytest.approx(want["bulk"], rel=1e-9)
                assert got["pressure"] == pytest.approx(s["pressure"], rel=1e-9)
            assert got["n_contacts"] == s["n_contacts"]
    # No alpha in the file: exit 2 naming --alpha; with it, it reads.
    text = (d / name).read_text().splitlines()
    text[0] = "LAMMPS data file written elsewhere"
    (d / "noalpha.data").write_text("\n".join(text) + "\n")
    p = sh(JAMREC, "moduli", d / "noalpha.data", "--no-numeric", cwd=d, check=False)
    assert p.returncode == 2 and "--alpha" in p.stderr and len(p.stderr.strip().splitlines()) == 1
    sh(JAMREC, "moduli", d / "noalpha.data", "--no-numeric", "--alpha", "2", cwd=d)


def test_cells_written_by_ase(run):
    """Extended XYZ files written by ASE with a non-diagonal cell that is
    jamrec's box (issue 22 item 3): a tilt of 1 L (the same lattice as no
    tilt: the recorded packing itself), the same cell from ASE's lengths and
    angles (entries a few ulps off), and an ASE round trip of `jamrec
    export`'s file: `jamrec moduli` reads each as the packing it is. ASE
    writes positions to 8 decimals, so the state is out of balance by that
    rounding; `--relax` brings it back to the recorded P and G (within the
    bound of the CLI test `moduli_force_balance_in_floors_and_relax`: the
    residual displacement of two states balanced to their floor). Cells that
    are not such a box (rectangular, rotated, tilted in xz, a 2D packing with
    a 3D pbc) are refused with one line naming the cell, exit 2."""
    d, states, moduli, _ = run
    s = states[-1]
    k = s.get("state_index", 0)
    n, L = len(s["diameters"]), s["box_len"]
    pos = np.array(s["positions"], dtype=float).reshape(n, 2)
    diam = np.array(s["diameters"])

    def write(name, cell, positions=None, pbc=(True, True, False)):
        xyz = np.zeros((n, 3))
        xyz[:, :2] = pos if positions is None else positions
        a = ase.Atoms(symbols=["He" if x > diam.min() else "H" for x in diam], positions=xyz, cell=cell, pbc=pbc)
        a.new_array("diameter", diam)
        a.info["alpha"] = 2.0
        ase.io.write(d / name, a, format="extxyz")
        return d / name

    def measure(path, *extra, check=True):
        p = sh(JAMREC, "moduli", path, "--json", "--no-numeric", *extra, cwd=d, check=check)
        return json.loads(p.stdout) if check else p

    def as_json(name, path, strain):
        """The positions ASE wrote, as read back, in a JSON packing file."""
        a = ase.io.read(path)
        (d / name).write_text(json.dumps({"dim": 2, "alpha": 2.0, "box_length": L, "strain": strain,
                                          "diameters": diam.tolist(), "positions": a.positions[:, :2].tolist()}))
        return d / name

    keys = ("pressure", "g", "bulk")
    tilted = write("tilted.xyz", [[L, 0, 0], [L, L, 0], [0, 0, 0]])
    got = measure(tilted)
    ref = measure(as_json("tilted.json", tilted, 0.0))
    for key in keys:
        assert got[key] == pytest.approx(ref[key], rel=1e-12), key
    assert got["n_contacts"] == ref["n_contacts"] == s["n_contacts"]
    # From lengths and angles, a tilt of -2 L: b = L sqrt(5) (cos g, sin g, 0),
    # cos g = -2 / sqrt(5), a few ulps off.
    cell = ase.cell.Cell.fromcellpar([L, L * np.sqrt(5), L, 90, 90, np.degrees(np.arccos(-2 / np.sqrt(5)))])
    off = np.abs(cell.array - np.array([[L, 0, 0], [-2 * L, L, 0], [0, 0, L]])).max()
    assert 0 < off < 1e-14 * L, off
    got = measure(write("cellpar.xyz", cell))
    for key in keys:
        assert got[key] == pytest.approx(ref[key], rel=1e-12), key
    # ASE's round trip of the export, then relaxed to the recorded state.
    sh(JAMREC, "export", d / f"{RUN_ID}.mcap", "--state", k, "--out", d / "jam.xyz", "--force", cwd=d)
    ase.io.write(d / "ase.xyz", ase.io.read(d / "jam.xyz"), format="extxyz")
    rounded = measure(d / "ase.xyz")
    assert rounded["force_balance_floors"] > 1e3
    relaxed = measure(d / "ase.xyz", "--relax")
    assert relaxed["force_balance_floors"] <= 4.0
    kappa = s["lambda_max"] / s["lambda_min"]
    tol = 8 * s["force_floor_ratio"] * kappa
    assert relaxed["pressure"] == pytest.approx(s["pressure"], rel=tol)
    assert relaxed["g"] == pytest.approx(moduli[k]["g"], rel=tol * kappa)
    assert relaxed["bulk"] == pytest.approx(moduli[k]["bulk"], rel=tol * kappa)

    rotated = ase.Atoms("H", cell=[[L, 0, 0], [0, L, 0], [0, 0, L]])
    rotated.rotate(30, "z", rotate_cell=True)
    for name, cell, pbc, why in [
        ("rect.xyz", [[L, 0, 0], [0, 1.1 * L, 0], [0, 0, 0]], (True, True, False), "rectangular"),
        ("rotated.xyz", rotated.cell.array, (True, True, False), "a is not along x"),
        ("xz.xyz", [[L, 0, 0], [0, L, 0], [0.3 * L, 0, L]], (True, True, True), "c is tilted"),
        ("slab.xyz", [[L, 0, 0], [0, L, 0], [0, 0, 10]], (True, True, True), 'pbc="T T F"'),
    ]:
        p = measure(write(name, cell, pbc=pbc), check=False)
        assert p.returncode == 2 and p.stdout == "", (name, p.stderr)
        assert len(p.stderr.strip().splitlines()) == 1 and "the cell a = (" in p.stderr and why in p.stderr, p.stderr
