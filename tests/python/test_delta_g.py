"""DeltaG of every change, recomputed from the MCAP alone with the official
Python reader, against `jamreplay changes --json` (issue 18 item 5).

The rule, written here independently of crates/jamrec-analysis/src/changes.rs:

- G(P*-) is the lower end's G, or, when the lower end's B < 0 (past its
  family's pressure maximum), G of the recorded `lower_pressure_max`
  (unknown when that is absent);
- G(P*+) is the upper end's G, or, when the upper end's B < 0 (just above a
  fold of the new family), G of the recorded `upper_landing` (the family's
  state at P* on its rising side); with `landing_trials > 0` and no landing
  the family is never visited under pressure control, and the next change,
  if its lower end is past its maximum with none found, carries the jump
  from this change's G(P*-);
- the fitted variant takes each side from its family's fit (`jamreplay fit
  --json`: `A P^e - B P`) at the pressure of G(P*-), or the state where the
  family has no fit.

Moduli from sparse LU or the dense pseudo-inverse (a saddle or a marginal
state) are not used; an unjammed end (solver NONE) has G = 0 (the replay's
`usable_moduli`).

The runs: 2D N = 32 alpha 2 seeds 17 and 90 (about 1 s each): seed 90 has a
landing (change 17, an opening onto a network just above its fold, G = -16.5
at the upper end) and two unvisited families, seed 17 a point change past its
family's pressure maximum.

Run through scripts/python-tests.sh (venv, pinned versions, JAMREC_BIN).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
from pathlib import Path

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

JAMREC = (
    os.environ.get("JAMREC_BIN")
    or (os.environ.get("JAMREC_BIN_DIR") and str(Path(os.environ["JAMREC_BIN_DIR"]) / "jamrec"))
    or str(Path(os.environ.get("CARGO_TARGET_DIR", Path.home() / ".cache/jamrec-target")) / "release/jamrec")
)
JAMREPLAY = str(Path(JAMREC).with_name("jamreplay"))
SPARSE_LU, DENSE_EIGEN = 2, 3


def usable(m) -> bool:
    return m is not None and m.ByteSize() > 0 and m.solver not in (SPARSE_LU, DENSE_EIGEN)


def g_of(m) -> float:
    return m.g if usable(m) else math.nan


def bulk_of(m) -> float:
    return m.bulk if usable(m) else math.nan


def expected(changes):
    """(delta_g, pressure of G(P*-), g_before, g_after, from) per change."""
    rows = []
    for c in changes:
        lower_b = bulk_of(c.lower_moduli)
        has_max = c.lower_pressure_max_moduli.ByteSize() > 0
        if lower_b < 0:
            before = g_of(c.lower_pressure_max_moduli) if has_max else math.nan
            p_before = c.lower_pressure_max.pressure if has_max else math.nan
        else:
            before, p_before = g_of(c.lower_moduli), c.lower.pressure
        upper_b = bulk_of(c.upper_moduli)
        has_landing = c.upper_landing_moduli.ByteSize() > 0
        unvisited = upper_b < 0 and not has_landing and c.landing_trials > 0
        if upper_b < 0 and has_landing:
            after = g_of(c.upper_landing_moduli)
        elif unvisited:
            after = math.nan
        else:
            after = g_of(c.upper_moduli)
        rows.append(
            dict(
                before=before,
                after=after,
                p_before=p_before,
                unvisited=unvisited,
                unvisited_below=lower_b < 0 and not has_max and c.pressure_max_trials > 0,
                start=c.change_index,
                carried=False,
            )
        )
    for prev, nxt in zip(rows, rows[1:]):
        if prev["unvisited"] and nxt["unvisited_below"]:
            prev["carried"] = True
            nxt["before"], nxt["p_before"], nxt["start"] = prev["before"], prev["p_before"], prev["start"]
    for r in rows:
        r["delta_g"] = math.nan if r["carried"] else r["after"] - r["before"]
    return rows


def close(a, b) -> bool:
    if a is None:
        a = math.nan
    if b is None:
        b = math.nan
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= 1e-12 * max(1.0, abs(a), abs(b))


def test_delta_g_follows_pressure_control_and_its_fitted_variant(tmp_path: Path) -> None:
    landed = carried = 0
    for seed in (17, 90):
        out = subprocess.run(
            [JAMREC, "run", "--seed", str(seed), "--out", str(tmp_path), "--quiet", "--no-timings"],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert out.returncode == 0, out.stderr
        mcap = tmp_path / f"d2-n32-a2000-s{seed}.mcap"
        with open(mcap, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            changes = [m for _, _, _, m in reader.iter_decoded_messages(topics=["/contacts/change"])]
        want = expected(changes)
        got = json.loads(
            subprocess.run([JAMREPLAY, "changes", "--json", str(mcap)], capture_output=True, text=True, check=True).stdout
        )[0]["changes"]
        fits = json.loads(
            subprocess.run([JAMREPLAY, "fit", "--json", str(mcap)], capture_output=True, text=True, check=True).stdout
        )[0]["families"]
        assert len(got) == len(want)
        for w, g, c in zip(want, got, changes):
            k = c.change_index
            assert close(g["delta_g"], w["delta_g"]), (seed, k, g["delta_g"], w["delta_g"])
            assert g["delta_g_carried"] == w["carried"] and g["delta_g_from"] == w["start"], (seed, k)
            landed += int(g["delta_g_at_landing"])
            carried += int(w["carried"])
            # The fitted variant, from the fits' own A and B.
            if not math.isfinite(w["delta_g"]):
                assert g["delta_g_fit"] is None or math.isnan(g["delta_g_fit"]), (seed, k)
                continue
            p = w["p_before"]

            def fitted(key, index, fallback):
                for fam in fits:
                    if fam[key] == index and fam["g"] is not None:
                        e = fam["g"]["exponent"]
                        return fam["g"]["a"] * p**e - fam["g"]["b"] * p, 1
                return fallback, 0

            below, nb = fitted("closed_by", w["start"], w["before"])
            above, na = fitted("opened_by", k, w["after"])
            assert close(g["delta_g_fit"], above - below), (seed, k, g["delta_g_fit"], above - below)
            assert g["delta_g_fit_sides"] == nb + na, (seed, k)
    assert landed >= 1 and carried >= 1, (landed, carried)
