#!/usr/bin/env python3
"""Acceptance checks of G = G_f + G_r on an ensemble (issue 18, item 5).

Usage: decomposition-check.py [--jamreplay BIN] DIR [DIR ...]

Each DIR holds the recordings of one group (one d, N, alpha). For each, from
`jamreplay ensemble --json` and `jamreplay changes --json` (the replay reads
the recordings only):

- whether <G_f> and <G_r> are finite at every target;
- their standard errors at P = 1e-4 and at the top target for the first
  25, 50 and all trajectories (in seed order), with the ratio to the
  1/sqrt(n) law (1 means the errors fall like n^(-1/2));
- per trajectory, the largest share one change's DeltaG takes of the sum of
  |DeltaG| over its changes below the top target (G_r is a signed sum, so
  the share is taken of the absolute sum): how many trajectories have a
  change above 10 %, and the median of the largest shares;
- <G>, <G_f>, <G_r> and the ratios <G_r>/<G>, |<G_f>|/<G> at the top
  target (claim 12 of CLAIMS.md: at large P both contribute and
  <G> < <G_r>);
- the same for the fitted variant of DeltaG (each side from its family's
  fit at the same P, `g_r_fit`), and the difference of the two <G_r> in
  units of their combined SE at P = 1e-4 and at the top target;
- the changes that carry the largest |DeltaG|, with their cause, so that a
  heavy tail can be traced to its states, and the means at the top target
  without the trajectories that hold a |DeltaG| above LARGE (a sensitivity
  check, not a statistic: those changes are physics, near-singular states
  where G ~ -1/lambda_min);
- the tail of |DeltaG| over the ensemble's jumps: the Hill estimate of the
  index mu of P(|DeltaG| > x) ~ x^(-mu) from the k largest, for several k.
  mu <= 2 means no finite variance (the SE of <G_r> cannot fall like
  n^(-1/2)), mu <= 1 no finite mean (a ratio of two roughly Gaussian
  couplings of the soft mode, to shear and to compression, gives mu = 1).
"""

import json
import math
import os
import re
import subprocess
import sys


LARGE = 1.0  # |DeltaG| counted as a heavy tail (a trajectory's |G| is a few 1e-2)


def run(binary, args):
    out = subprocess.run([binary, *args], capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def seed_of(path):
    m = re.search(r"-s(\d+)\.mcap$", path)
    return int(m.group(1)) if m else 0


def grid(binary, files):
    data = run(binary, ["ensemble", "--json", *files])
    return data["groups"][0]["grid"]


def hill(values, k):
    """Hill's estimate of the tail index from the k largest of `values`."""
    x = sorted(values, reverse=True)
    if len(x) <= k or x[k] <= 0:
        return float("nan")
    return k / sum(math.log(x[i] / x[k]) for i in range(k))


def at(rows, target):
    return min(rows, key=lambda r: abs(math.log(r["target"] / target)))


def main(argv):
    binary = "jamreplay"
    args = argv[1:]
    if len(args) >= 2 and args[0] == "--jamreplay":
        binary, args = args[1], args[2:]
    if not args:
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        return 2
    for d in args:
        files = sorted(
            (os.path.join(d, f) for f in os.listdir(d) if f.endswith(".mcap")), key=seed_of
        )
        n = len(files)
        rows = grid(binary, files)
        top = rows[-1]["target"]
        finite = all(
            math.isfinite(r["g_f"]) and math.isfinite(r["g_r"]) for r in rows if r["trajectories"]
        )
        print(f"{d}: {n} trajectories, top target {top:.3g}; <G_f>, <G_r> finite at every target: {finite}")
        for target in (1e-4, top):
            line = []
            base = None
            for m in (25, 50, n):
                if m > n:
                    continue
                r = at(grid(binary, files[:m]), target)
                se = (r["g_f_se"], r["g_r_se"])
                if base is None:
                    base = (m, se)
                law = [
                    (s * math.sqrt(m)) / (b * math.sqrt(base[0])) if b > 0 else float("nan")
                    for s, b in zip(se, base[1])
                ]
                line.append(f"n={m}: se(G_f) {se[0]:.2e} se(G_r) {se[1]:.2e} (x sqrt(n) vs n={base[0]}: {law[0]:.2f}, {law[1]:.2f})")
            print(f"  P = {target:.3g}: " + "; ".join(line))
        changes = run(binary, ["changes", "--json", *files])
        shares = []
        for r in changes:
            dg = [
                abs(c["delta_g"])
                for c in r.get("changes", [])
                if c.get("delta_g") is not None and math.isfinite(c["delta_g"]) and c["pressure_lower"] <= top
            ]
            if dg and sum(dg) > 0:
                shares.append(max(dg) / sum(dg))
        shares.sort()
        above = sum(1 for s in shares if s > 0.1)
        median = shares[len(shares) // 2] if shares else float("nan")
        print(
            f"  largest single-change share of sum |DeltaG| up to the top target: median {median:.2f}, "
            f"above 10 % in {above} of {len(shares)} trajectories"
        )
        r = rows[-1]
        g = r["g"]
        for tag, kf, kr in (("states", "g_f", "g_r"), ("fits", "g_f_fit", "g_r_fit")):
            gf, gr = r[kf], r[kr]
            print(
                f"  top target, DeltaG from {tag}: <G> {g:.4e} +- {r['g_se']:.1e}, <G_f> {gf:.4e} +- {r[kf + '_se']:.1e}, "
                f"<G_r> {gr:.4e} +- {r[kr + '_se']:.1e}; <G_r>/<G> {gr / g:.2f}, |<G_f>|/<G> {abs(gf) / g:.2f}"
            )
        print(
            f"  top target, medians over trajectories: G {r['g_median']:.4e}, G_f {r['g_f_median']:.4e}, G_r {r['g_r_median']:.4e}"
        )
        for target in (1e-4, top):
            q = at(rows, target)
            se = math.hypot(q["g_r_se"], q["g_r_fit_se"])
            diff = (q["g_r"] - q["g_r_fit"]) / se if se > 0 else float("nan")
            print(f"  P = {q['target']:.3g}: <G_r> - <G_r^fit> = {q['g_r'] - q['g_r_fit']:.3e} ({diff:.2f} combined SE)")
        big = sorted(
            (
                (abs(c["delta_g"]), os.path.basename(t["path"]), c["change_index"], c["kind"], c["cause"], c["delta_g"], c.get("delta_g_fit"))
                for t in changes
                for c in t.get("changes", [])
                if c.get("delta_g") is not None and math.isfinite(c["delta_g"])
            ),
            reverse=True,
        )[:5]
        for _, path, k, kind, cause, dg, dgf in big:
            fit = f"{dgf:.3g}" if dgf is not None else "nan"
            print(f"  large: {path} change {k} {kind} ({cause}): DeltaG {dg:.3g}, fitted {fit}")
        jumps = [
            abs(c["delta_g"])
            for t in changes
            for c in t.get("changes", [])
            if c.get("delta_g") is not None and math.isfinite(c["delta_g"]) and c["kind"] != "point"
        ]
        ks = [k for k in (20, 40, 80, 160) if 2 * k < len(jumps)]
        if ks:
            print(
                f"  tail of |DeltaG| over {len(jumps)} jumps: Hill index mu at k = "
                + ", ".join(f"{k}: {hill(jumps, k):.2f}" for k in ks)
            )
        # Sensitivity: the same means without the trajectories that hold a
        # change with |DeltaG| above LARGE (40 times a typical |<G>|).
        heavy = {
            os.path.basename(t["path"])
            for t in changes
            for c in t.get("changes", [])
            if c.get("delta_g") is not None and math.isfinite(c["delta_g"]) and abs(c["delta_g"]) > LARGE
        }
        kept = [f for f in files if os.path.basename(f) not in heavy]
        if heavy and kept:
            q = grid(binary, kept)[-1]
            print(
                f"  without the {len(heavy)} trajectories holding a |DeltaG| > {LARGE:g}: <G> {q['g']:.4e} +- {q['g_se']:.1e}, "
                f"<G_f> {q['g_f']:.4e} +- {q['g_f_se']:.1e}, <G_r> {q['g_r']:.4e} +- {q['g_r_se']:.1e}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
