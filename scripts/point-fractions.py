#!/usr/bin/env python3
"""Point fractions per group of trajectories, with bootstrap standard errors.

Usage: point-fractions.py LABEL=CHANGES.json [LABEL=CHANGES.json ...]

Each CHANGES.json is the output of `jamreplay changes --json DIR` for one
group (say one N). For every trajectory the replay's kinds (computed from
the recorded states alone) are read, and three point fractions are given
per group:

- first: the kind of each trajectory's first change;
- decade: every change with P* in [P_1, 10 P_1], P_1 the trajectory's
  first change's P* (the decade above the onset of changes, which moves
  with N like the first family's P_0);
- all: every change.

A fraction is points / (points + jumps); degenerate and unresolved changes
are counted apart and left out. The standard error is the bootstrap over
trajectories (2000 resamples, fixed seed), so that changes of one
trajectory are not taken as independent. Causes of the jumps are tallied
for the decade, so a difference between groups can be tied to a mechanism.
"""

import collections
import json
import random
import sys


def kinds(changes):
    return [c["kind"] for c in changes]


def fraction(trajectories):
    p = sum(t[0] for t in trajectories)
    j = sum(t[1] for t in trajectories)
    return p / (p + j) if p + j else float("nan")


def bootstrap(trajectories, rng, n=2000):
    if len(trajectories) < 2:
        return float("nan")
    values = []
    for _ in range(n):
        sample = [rng.choice(trajectories) for _ in trajectories]
        f = fraction(sample)
        if f == f:
            values.append(f)
    m = sum(values) / len(values)
    return (sum((v - m) ** 2 for v in values) / (len(values) - 1)) ** 0.5


def counts(changes):
    c = collections.Counter(kinds(changes))
    return (c["point"], c["jump"], c["degenerate"], c["unresolved"])


def main(argv):
    if len(argv) < 2:
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        return 2
    rng = random.Random(1)
    print(f"{'group':>8} {'n':>3} | {'first':>14} | {'decade':>18} {'deg/unres':>9} | {'all':>18} | decade jump causes")
    for arg in argv[1:]:
        label, _, path = arg.partition("=")
        runs = json.load(open(path))
        first, decade, every = [], [], []
        causes = collections.Counter()
        other = [0, 0]
        for r in runs:
            ch = r.get("changes", [])
            if not ch:
                continue
            p1 = ch[0]["pressure_lower"]
            k = ch[0]["kind"]
            first.append((int(k == "point"), int(k == "jump")))
            dec = [c for c in ch if p1 <= c["pressure_lower"] <= 10.0 * p1 or c is ch[0]]
            pd, jd, dd, ud = counts(dec)
            decade.append((pd, jd))
            other[0] += dd
            other[1] += ud
            for c in dec:
                if c["kind"] == "jump":
                    causes[c.get("cause")] += 1
            pa, ja, _, _ = counts(ch)
            every.append((pa, ja))
        fmt = lambda t: f"{fraction(t):.3f} +- {bootstrap(t, rng):.3f}"
        nd = sum(a + b for a, b in decade)
        na = sum(a + b for a, b in every)
        print(
            f"{label:>8} {len(first):>3} | {fmt(first):>14} | {fmt(decade):>13} ({nd:>3}) {other[0]:>4}/{other[1]:<4} | "
            f"{fmt(every):>13} ({na:>4}) | {dict(causes)}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
