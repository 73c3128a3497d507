#!/usr/bin/env python3
"""How far from its fold a family follows A P^e - B P (issue 20 item 3).

Usage: fold-deviation.py ALPHA MEMBERS.csv [MEMBERS.csv ...]

Each MEMBERS.csv is the output of `cargo run --release --example fold_probe
-- RUNS...` (one line per member of every family: P, phi, G, B, lambda_min,
the closing change's cause). Standard library only.

For every family with at least 5 members whose states up to its lambda_min
peak cover a decade of P, the law is fitted (weights 1/P^e, as the replay)
over the members up to the peak (lambda_min >= 0.995 of the peak), the
reference; families reaching above 3 P_0 are left out (there the law itself
bends away, fold or not). Each member's deviation from the reference is
taken in units of the law's scale A P^e + B P (G crosses zero at P_0, so a
deviation relative to G would be no measure there), against

- r = lambda_min / its peak, for members past the peak (1 up to it);
- 1 - P/P_max, P_max the family's highest fitted P;
- ln(phi*/phi), phi* the family's last phi (the closing change's lower end).

Printed per bin: members, families, the median and 90 % quantile of
|deviation|, and the share above 1 %. Then, per class of closing change
(fold, unstable successor or collapse, against the rest), lambda_min / its
peak at the family's last fitted member, and for the fold-closed families
the bulk modulus there against the member before (a fold need not show in
B).
"""

import collections
import csv
import math
import sys

FOLD = ("fold", "unstable_successor", "collapse")


def load(path):
    fams = collections.OrderedDict()
    for r in csv.DictReader(open(path)):
        for c in ("p", "phi", "g", "bulk", "lambda_min"):
            r[c] = float(r[c])
        fams.setdefault((path, r["run"], int(r["family"])), []).append(r)
    return fams


def fit(ps, gs, e):
    """Weighted least squares of G = A P^e - B P, weights 1/P^e."""
    xs = [p ** (1 - e) for p in ps]
    ys = [g / p**e for p, g in zip(ps, gs)]
    n = len(xs)
    mx, my = sum(xs) / n, sum(ys) / n
    sxx = sum((x - mx) ** 2 for x in xs)
    if sxx == 0:
        return None
    slope = sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx
    return my - slope * mx, -slope


def ratios(fm):
    lam = [m["lambda_min"] for m in fm]
    top = max(lam)
    at = lam.index(top)
    return [(x / top if k > at else 1.0) for k, x in enumerate(lam)]


def quantile(v, q):
    return v[min(len(v) - 1, int(q * len(v)))]


def table(rows, key, bins, title):
    print(f"\n{title}\n")
    print("| bin | members | families | median | 90 % | > 1 % |")
    print("|---|---|---|---|---|---|")
    for lo, hi in bins:
        sel = [x for x in rows if lo <= x[key] < hi]
        if not sel:
            continue
        v = sorted(abs(x["dev"]) for x in sel)
        fams = len({x["family"] for x in sel})
        share = sum(1 for x in v if x > 0.01) / len(v)
        print(
            f"| [{lo:.3g}, {hi:.3g}) | {len(v)} | {fams} | {quantile(v, 0.5):.2g} "
            f"| {quantile(v, 0.9):.2g} | {share:.0%} |"
        )


def main():
    alpha = float(sys.argv[1])
    e = (alpha - 2) / (alpha - 1)
    fams = collections.OrderedDict()
    for path in sys.argv[2:]:
        fams.update(load(path))
    for onset_only in (True, False):
        rows = []
        for key, ms in fams.items():
            if onset_only and ms[0]["onset"] != "1":
                continue
            fm = sorted((m for m in ms if m["fitted"] == "1"), key=lambda m: m["phi"])
            if len(fm) < 5 or not all(m["lambda_min"] > 0 for m in fm):
                continue
            rr = ratios(fm)
            ref = [m for m, r in zip(fm, rr) if r >= 0.995]
            ps = [m["p"] for m in ref]
            if len(ref) < 3 or math.log10(max(ps) / min(ps)) < 1:
                continue
            f = fit(ps, [m["g"] for m in ref], e)
            if f is None or f[0] <= 0 or f[1] <= 0:
                continue
            a, b = f
            p0 = (a / b) ** (alpha - 1)
            if max(m["p"] for m in fm) > 3 * p0:
                continue
            pmax = max(m["p"] for m in fm)
            phistar = fm[-1]["phi"]
            for m, r in zip(fm, rr):
                p = m["p"]
                rows.append(
                    {
                        "family": key,
                        "r": r,
                        "q": 1 - p / pmax,
                        "d": math.log(phistar / m["phi"]),
                        "dev": (m["g"] - (a * p**e - b * p)) / (a * p**e + b * p),
                    }
                )
        which = "onset families" if onset_only else "all families"
        nf = len({x["family"] for x in rows})
        print(f"\n## {which}: {nf} families ending below 3 P_0, {len(rows)} members")
        table(
            rows,
            "r",
            [(1.0, 2.0), (0.99, 1.0), (0.95, 0.99), (0.8, 0.95), (0.5, 0.8),
             (0.2, 0.5), (0.0, 0.2)],
            "|deviation| against lambda_min / its peak (past the peak; 1 up to it)",
        )
        table(
            rows,
            "q",
            [(0.3, 1.01), (0.1, 0.3), (0.03, 0.1), (0.01, 0.03), (1e-6, 0.01),
             (0.0, 1e-6)],
            "|deviation| against 1 - P/P_max",
        )
        table(
            rows,
            "d",
            [(3e-4, 1.0), (1e-4, 3e-4), (3e-5, 1e-4), (1e-5, 3e-5), (1e-6, 1e-5),
             (1e-9, 1e-6), (0.0, 1e-9)],
            "|deviation| against ln(phi*/phi)",
        )
    # lambda_min / peak at the last fitted member, by closing change.
    bins = [0, 1e-3, 1e-2, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9, 0.99, 1.0001]
    hist = collections.defaultdict(lambda: [0] * (len(bins) - 1))
    b_kept = b_total = 0
    for ms in fams.values():
        fm = sorted((m for m in ms if m["fitted"] == "1"), key=lambda m: m["phi"])
        fm = [m for m in fm if m["lambda_min"] > 0]
        if len(fm) < 3:
            continue
        fold = ms[0]["closing_cause"] in FOLD
        r = ratios(fm)[-1]
        for k in range(len(bins) - 1):
            if bins[k] <= r < bins[k + 1]:
                hist["fold, unstable successor, collapse" if fold else "other"][k] += 1
        last, before = fm[-1], fm[-2]
        if fold and last["lambda_min"] < 0.1 * before["lambda_min"] and before["bulk"] > 0:
            b_total += 1
            b_kept += last["bulk"] > 0.9 * before["bulk"]
    print("\nlambda_min / its peak at the last fitted member\n")
    print("| closed by | " + " | ".join(f"< {b:g}" for b in bins[1:]) + " |")
    print("|---|" + "---|" * (len(bins) - 1))
    for k, v in hist.items():
        print(f"| {k} | " + " | ".join(str(x) for x in v) + " |")
    print(
        f"\nfold-closed families whose last fitted member has lambda_min below a tenth "
        f"of the member before: {b_total}; of them with B still above 0.9 of that "
        f"member's: {b_kept}"
    )


if __name__ == "__main__":
    main()
