"""`jamrec export --format lammps` read by LAMMPS itself (the `lammps`
wheel, its Python module driving the library; issue 22, "What must be
shown"):

- atoms and box: the atom count, ids, types, diameters and masses (1), the
  positions LAMMPS unwraps with the image flags (`xu yu zu`), and the box
  with its tilt (2D through `dimension 2`) equal the recording's;
- the pair style of the file's comment (`pair_style harmonic/cut`,
  `K = eps / (2 sigma_ij^2)`, `r_c = sigma_ij`) gives LAMMPS's virial
  pressure (`compute pressure NULL virial`: the velocities are zero and left
  out anyway) equal to the P jamrec recorded, to 1e-10 relative at
  P >= 1e-3 and to `10 eps / delta_min` on every state (the lowest jammed
  one included: `delta_min` is the smallest backbone overlap relative to
  sigma_ij, whose rounding bounds the error of the smallest pair force), on
  states whose rattlers carry no force (LAMMPS sums every pair, jamrec's P
  the backbone's). The definitions agree: LAMMPS's
  `P = (N k T + sum_i r_i . f_i) / (d V)` with T = 0 and V the area in 2D is
  PHYSICS.md's `P = tr(S) / d`, `S = L^-d sum f_ij r_ij`; its pressure
  tensor is `S` (positive in compression), its pair energy jamrec's `U`;
- a sheared state (the P = 1e-2 state sheared affinely by 5e-3 and recorded
  with Lees-Edwards strain 1 + 5e-3, the same lattice: a recording the test
  writes from the run's, as no run records strain; not re-balanced), read
  with its tilt reduced to 5e-3 L; its stress tensor, the shear stress the
  strain built included, equals the one `jamrec moduli` measures on the
  same positions (no rattler: every pair LAMMPS sums is in jamrec's
  backbone), and `jamrec moduli` reads the LAMMPS file back to it.

LAMMPS runs in a subprocess (`lammps_probe.py`) with the venv's MPICH
library on LD_LIBRARY_PATH, set for that subprocess only.

Run through scripts/python-tests.sh (venv, pinned versions, JAMREC_BIN).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer
from mcap_protobuf.decoder import DecoderFactory

JAMREC = os.environ.get("JAMREC_BIN") or str(
    Path(os.environ.get("CARGO_TARGET_DIR", Path.home() / ".cache/jamrec-target")) / "release/jamrec"
)
PROBE = Path(__file__).with_name("lammps_probe.py")
EPS = np.finfo(float).eps
LADDER = 3

# 2D: N = 16 from the default lowest target 1e-7 (jamming onset) to 1e-2;
# 3D: N = 32, 1e-6 to 1e-2. About 0.1 s and 1.2 s.
RUNS = {
    2: (["--n", "16", "--p-min", "1e-7", "--p-max", "1e-2", "--per-decade", "2"], "d2-n16-a2000-s1"),
    3: (["--dim", "3", "--n", "32", "--p-min", "1e-6", "--p-max", "1e-2", "--per-decade", "1"], "d3-n32-a2000-s1"),
}


def measured(line: str) -> str:
    """Prints a measured difference (pytest -s shows it) and returns it."""
    print(line)
    return line


def sh(*args, cwd, check=True):
    p = subprocess.run([str(a) for a in args], capture_output=True, text=True, cwd=cwd, check=False)
    if check:
        assert p.returncode == 0, f"{args} exited {p.returncode}\n{p.stdout}\n{p.stderr}"
    return p


def lammps(data: Path, dim: int, pair: tuple[str, list[str]] | None) -> dict:
    """What LAMMPS reads from `data` (lammps_probe.py), with `pair` (style,
    coefficient lines) set when given."""
    env = dict(os.environ)
    lib = str(Path(sys.prefix) / "lib")
    env["LD_LIBRARY_PATH"] = lib + (":" + env["LD_LIBRARY_PATH"] if env.get("LD_LIBRARY_PATH") else "")
    args = [sys.executable, str(PROBE), str(data), str(dim)]
    if pair is not None:
        args += [pair[0], *pair[1]]
    p = subprocess.run(args, capture_output=True, text=True, env=env, check=False, timeout=120)
    assert p.returncode == 0, f"LAMMPS failed on {data}\n{p.stdout}\n{p.stderr}"
    return json.loads(p.stdout)


def commented_pair_style(text: str) -> tuple[str, list[str]]:
    """The pair style and coefficients the file's comment gives."""
    style, coeffs = None, []
    for line in text.splitlines():
        t = line.strip()
        if t.startswith("#   pair_style "):
            style = t.split(None, 2)[2]
        elif t.startswith("#   pair_coeff "):
            coeffs.append(t.split(None, 2)[2])
    assert style == "harmonic/cut" and len(coeffs) == 3, text[:2000]
    return style, coeffs


def separations(s: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs (i, j), their minimum-image distance and sigma_ij (PHYSICS.md
    1: the y image first, shifted by gamma L in x)."""
    n, d, L = len(s["diameters"]), s["dim"], s["box_len"]
    g = s.get("strain", 0.0)
    g -= round(g)
    x = np.array(s["positions"], dtype=float).reshape(n, d)
    sig = np.array(s["diameters"])
    i, j = np.triu_indices(n, 1)
    dx = x[i] - x[j]
    ny = np.round(dx[:, 1] / L)
    dx[:, 1] -= ny * L
    dx[:, 0] -= ny * g * L
    dx[:, 0] -= np.round(dx[:, 0] / L) * L
    if d == 3:
        dx[:, 2] -= np.round(dx[:, 2] / L) * L
    return np.stack([i, j], 1), np.linalg.norm(dx, axis=1), 0.5 * (sig[i] + sig[j])


def overlaps(s: dict) -> tuple[float, float]:
    """The smallest backbone overlap `1 - r / sigma_ij` and the largest
    overlap of a pair with a rattler (0 when none overlaps)."""
    pairs, r, sig = separations(s)
    delta = 1.0 - r / sig
    rattler = np.zeros(len(s["diameters"]), bool)
    rattler[s.get("rattlers", [])] = True
    touch = delta > 0
    of_rattler = rattler[pairs[:, 0]] | rattler[pairs[:, 1]]
    backbone = delta[touch & ~of_rattler]
    rattled = delta[touch & of_rattler]
    return float(backbone.min()), float(rattled.max()) if rattled.size else 0.0


@pytest.fixture(scope="module", params=[2, 3], ids=["2d", "3d"])
def run(request, tmp_path_factory):
    dim = request.param
    args, run_id = RUNS[dim]
    d = tmp_path_factory.mktemp(f"lammps{dim}")
    sh(JAMREC, "run", *args, "--quiet", "--no-timings", "--out", d, "--jsonl", d / "copy.jsonl", cwd=d)
    records = [json.loads(line) for line in (d / "copy.jsonl").read_text().splitlines()]
    states = [r["message"] for r in records if r["topic"] == "/packing/state" and r["message"].get("phase") == LADDER]
    return dim, d, d / f"{run_id}.mcap", states


def check_atoms_and_box(got: dict, s: dict, data_text: str) -> None:
    """LAMMPS's atoms and box against the recorded state `s`."""
    n, dim, L = len(s["diameters"]), s["dim"], s["box_len"]
    g = s.get("strain", 0.0)
    box = got["box"]
    assert got["natoms"] == n
    assert box["dimension"] == dim and box["periodicity"] == [1, 1, 1]
    assert box["lo"][:dim] == [0.0] * dim and box["hi"][:dim] == [L] * dim
    if dim == 2:
        assert box["lo"][2] < 0.0 < box["hi"][2]
    # The tilt: the strain reduced to [-1/2, 1/2], times L (the same
    # lattice: b + m a for an integer m).
    assert box["xy"] == (g - round(g)) * L and abs(box["xy"]) <= 0.5 * L
    assert box["xz"] == 0.0 and box["yz"] == 0.0
    a = got["atoms"]
    assert a["id"] == list(range(1, n + 1))
    diam = np.array(s["diameters"])
    assert np.array_equal(np.array(a["diameter"]), diam)
    assert a["type"] == [2 if x > diam.min() else 1 for x in diam]
    assert np.allclose(a["mass"], 1.0, rtol=4 * EPS, atol=0)
    # Unwrapped by LAMMPS with the image flags: the recorded positions, to
    # the rounding of wrapping and unwrapping (a few ulps of L).
    pos = np.array(s["positions"], dtype=float).reshape(n, dim)
    xu = np.array(a["x"])
    assert np.abs(xu[:, :dim] - pos).max() <= 4 * EPS * L, np.abs(xu[:, :dim] - pos).max()
    if dim == 2:
        assert np.all(xu[:, 2] == 0.0)
    # The image flags LAMMPS keeps are the file's.
    atoms = data_text.split("Atoms # sphere", 1)[1].split()
    flags = np.array(atoms, dtype=float).reshape(n, 10)[:, 7:10].astype(int)
    assert a["image"] == flags.tolist()


def test_lammps_reads_every_exported_state(run):
    dim, d, mcap, states = run
    assert len(states) >= 5
    checked_high = 0
    for s in states:
        k = s.get("state_index", 0)
        out = d / f"s{k}.data"
        sh(JAMREC, "export", mcap, "--format", "lammps", "--state", k, "--out", out, "--force", cwd=d)
        text = out.read_text()
        got = lammps(out, dim, commented_pair_style(text))
        check_atoms_and_box(got, s, text)
        delta_min, rattler_overlap = overlaps(s)
        P = s["pressure"]
        rel = abs(got["pressure"] - P) / P
        rel_u = abs(got["pe_pair"] - s["energy"]) / s["energy"]
        bound = 10 * EPS / delta_min
        line = measured(
            f"{dim}D state {k}: P = {P:.3e}, delta_min = {delta_min:.2e}, rattler overlap {rattler_overlap:.1e}: "
            f"|P_lammps - P| / P = {rel:.2e} (10 eps / delta_min = {bound:.1e}), energy {rel_u:.1e}"
        )
        if rattler_overlap > 0:
            continue  # a rattler presses: LAMMPS counts its force, jamrec's P does not
        assert rel <= bound, line
        if P >= 1e-3:
            assert rel <= 1e-10, line
            checked_high += 1
        # The tensor is the recorded stress (positive in compression; LAMMPS:
        # pxx pyy pzz pxy pxz pyz).
        S = np.array(s["stress"]).reshape(dim, dim)
        t = got["pressure_tensor"]
        lmp = np.array([[t[0], t[3], t[4]], [t[3], t[1], t[5]], [t[4], t[5], t[2]]])[:dim, :dim]
        assert np.abs(lmp - S).max() <= 2 * bound * P, (lmp, S)
        assert rel_u <= 2 * bound, line
    assert checked_high >= 2
    # The lowest jammed state is the first one, jamming onset in 2D.
    assert states[0]["pressure"] < (1.01e-7 if dim == 2 else 1.01e-6)


def sheared_copy(src: Path, dst: Path, k: int, shear: float, strain: float) -> None:
    """A copy of the recording `src` in which ladder state `k` is sheared
    affinely by `shear` (`x += shear * y`) and recorded with Lees-Edwards
    strain `strain` (`strain - shear` an integer: the same lattice, so the
    copy holds the affinely sheared packing). Every other message is copied
    byte for byte, with its channel, schema, sequence number and times."""
    decode = DecoderFactory()
    with open(src, "rb") as f, open(dst, "wb") as o:
        reader = make_reader(f)
        summary = reader.get_summary()
        header = reader.get_header()
        w = Writer(o)
        w.start(profile=header.profile, library=header.library)
        schema = {s.id: w.register_schema(s.name, s.encoding, s.data) for s in summary.schemas.values()}
        channel = {
            c.id: w.register_channel(c.topic, c.message_encoding, schema[c.schema_id], dict(c.metadata))
            for c in summary.channels.values()
        }
        for m in reader.iter_metadata():
            w.add_metadata(m.name, dict(m.metadata))
        for sch, ch, msg in reader.iter_messages(log_time_order=False):
            data = msg.data
            if ch.topic == "/packing/state":
                s = decode.decoder_for(ch.message_encoding, sch)(data)
                if s.phase == LADDER and s.state_index == k:
                    x = np.array(s.positions).reshape(-1, s.dim)
                    x[:, 0] += shear * x[:, 1]
                    del s.positions[:]
                    s.positions.extend(x.ravel().tolist())
                    s.strain = strain
                    data = s.SerializeToString()
            w.add_message(
                channel_id=channel[ch.id],
                log_time=msg.log_time,
                data=data,
                publish_time=msg.publish_time,
                sequence=msg.sequence,
            )
        w.finish()


def test_lammps_reads_a_sheared_state(run):
    dim, d, mcap, states = run
    s = states[-1]  # P = 1e-2: no rattler
    assert not s.get("rattlers")
    k = s.get("state_index", 0)
    shear, strain = 5e-3, 1.0 + 5e-3
    sheared = d / "sheared.mcap"
    sheared_copy(mcap, sheared, k, shear, strain)
    out = d / "sheared.data"
    sh(JAMREC, "export", sheared, "--format", "lammps", "--state", k, "--out", out, "--force", cwd=d)
    text = out.read_text()
    got = lammps(out, dim, commented_pair_style(text))
    # The state as the sheared recording holds it.
    sh(JAMREC, "export", sheared, "--state", k, "--out", d / "sheared.xyz", "--force", cwd=d)
    jam = json.loads(sh(JAMREC, "moduli", d / "sheared.xyz", "--json", "--no-numeric", cwd=d).stdout)
    assert jam["n_rattlers"] == 0, "every pair LAMMPS sums is in jamrec's backbone"
    t = dict(s)
    n = len(s["diameters"])
    x = np.array(s["positions"], dtype=float).reshape(n, dim)
    x[:, 0] += shear * x[:, 1]
    t.update(positions=x.ravel().tolist(), strain=strain, stress=jam["stress"])
    check_atoms_and_box(got, t, text)
    assert got["box"]["xy"] == pytest.approx(shear * s["box_len"], rel=1e-13)
    delta_min, _ = overlaps(t)
    P = jam["pressure"]
    S = np.array(jam["stress"]).reshape(dim, dim)
    tt = got["pressure_tensor"]
    lmp = np.array([[tt[0], tt[3], tt[4]], [tt[3], tt[1], tt[5]], [tt[4], tt[5], tt[2]]])[:dim, :dim]
    rel = abs(got["pressure"] - P) / P
    rel_s = np.abs(lmp - S).max() / P
    line = measured(
        f"{dim}D state {k} sheared by {shear} (strain {strain}): P = {P:.3e}, Sigma = {jam['shear_stress']:.3e}, "
        f"delta_min = {delta_min:.2e}: |P_lammps - P| / P = {rel:.2e}, stress tensor {rel_s:.2e}"
    )
    # The shear stress the strain built up is there, and the same.
    assert abs(S[0, 1]) > 1e-3 * P
    assert rel <= 1e-10 and rel <= 10 * EPS / delta_min, line
    assert rel_s <= 1e-10, line
    # jamrec reads the LAMMPS file back with the same tilt: the same stress.
    back = json.loads(sh(JAMREC, "moduli", out, "--json", "--no-numeric", cwd=d).stdout)
    assert back["n_contacts"] == jam["n_contacts"]
    assert np.allclose(back["stress"], jam["stress"], rtol=1e-10, atol=1e-10 * P)

