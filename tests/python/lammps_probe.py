"""Reads a LAMMPS data file with LAMMPS's own Python module and prints what
LAMMPS made of it, as JSON on stdout: the box (lo, hi, tilts, dimension,
periodicity), every atom (id, type, diameter, mass, unwrapped position
and image flags, from `compute property/atom`), and, with the pair style
given, the energy and the virial pressure (scalar and tensor).

    python lammps_probe.py DATA DIM [PAIR_STYLE [PAIR_COEFF...]]

PAIR_COEFF arguments are whole `pair_coeff` lines ("1 1 0.5 1.0"). Run by
test_lammps.py in a subprocess, with the MPICH library of the venv on
LD_LIBRARY_PATH (the lammps wheel links libmpi.so.12 from the mpich wheel;
the variable must be set before the process starts, so it is set for this
subprocess only).
"""

from __future__ import annotations

import json
import sys

from lammps import LMP_STYLE_ATOM, LMP_STYLE_GLOBAL, LMP_TYPE_ARRAY, LMP_TYPE_SCALAR, LMP_TYPE_VECTOR, lammps


def probe(path: str, dim: int, pair_style: str | None, coeffs: list[str]) -> dict:
    lmp = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    try:
        lmp.commands_list(
            [
                "units lj",
                f"dimension {dim}",
                "boundary p p p",
                "atom_style sphere",
                f"read_data {path}",
            ]
        )
        out: dict = {"version": lmp.version()}
        if pair_style is not None:
            lmp.command(f"pair_style {pair_style}")
            for c in coeffs:
                lmp.command(f"pair_coeff {c}")
            # Velocities are zero (no Velocities section); the `virial`
            # keyword leaves the kinetic part out anyway.
            lmp.commands_list(
                [
                    "compute pvir all pressure NULL virial",
                    "compute epair all pe pair",
                    "thermo_style custom step c_epair c_pvir c_pvir[1] c_pvir[2] c_pvir[3] c_pvir[4] c_pvir[5] c_pvir[6]",
                ]
            )
        else:
            lmp.commands_list(["pair_style zero 1.0", "pair_coeff * *"])
        lmp.commands_list(
            [
                "compute pa all property/atom id type diameter mass xu yu zu ix iy iz",
                "run 0",
            ]
        )
        boxlo, boxhi, xy, yz, xz, periodicity, _ = lmp.extract_box()
        out["box"] = {
            "lo": list(boxlo),
            "hi": list(boxhi),
            "xy": xy,
            "xz": xz,
            "yz": yz,
            "periodicity": list(periodicity),
            "dimension": lmp.extract_setting("dimension"),
            "triclinic": lmp.extract_setting("triclinic"),
        }
        out["natoms"] = lmp.get_natoms()
        a = lmp.numpy.extract_compute("pa", LMP_STYLE_ATOM, LMP_TYPE_ARRAY)
        rows = sorted(a.tolist(), key=lambda r: r[0])
        out["atoms"] = {
            "id": [int(r[0]) for r in rows],
            "type": [int(r[1]) for r in rows],
            "diameter": [r[2] for r in rows],
            "mass": [r[3] for r in rows],
            "x": [r[4:7] for r in rows],
            "image": [[int(v) for v in r[7:10]] for r in rows],
        }
        if pair_style is not None:
            out["pe_pair"] = lmp.extract_compute("epair", LMP_STYLE_GLOBAL, LMP_TYPE_SCALAR)
            out["pressure"] = lmp.extract_compute("pvir", LMP_STYLE_GLOBAL, LMP_TYPE_SCALAR)
            v = lmp.extract_compute("pvir", LMP_STYLE_GLOBAL, LMP_TYPE_VECTOR)
            # pxx pyy pzz pxy pxz pyz
            out["pressure_tensor"] = [v[k] for k in range(6)]
        return out
    finally:
        lmp.close()


if __name__ == "__main__":
    path, dim = sys.argv[1], int(sys.argv[2])
    style = sys.argv[3] if len(sys.argv) > 3 else None
    json.dump(probe(path, dim, style, sys.argv[4:]), sys.stdout)
    sys.stdout.write("\n")
