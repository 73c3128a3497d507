#!/usr/bin/env python3
"""The replay's kinds of the same trajectories under the two protocols,
change by change up to each trajectory's first jump (standard library only).

    jamreplay changes --json newton-runs/    > newton.json
    jamreplay changes --json reference-runs/ > reference.json
    scripts/kinds-protocols.py newton.json reference.json

Runs are paired by run id. Along each pair the changes are walked in order
until the first change that either protocol's replay calls other than a
point change (inclusive). Two changes are the same event when they add and
remove as many contacts, move as many rattlers, leave the same N_c - N_c^0,
and the Newton protocol's P* (its lower end, a few ulps below the event)
lies inside the reference protocol's bracket [P_lower, P_upper] widened by
its relative width (the reference's ends are FIRE states at its floor).
When the two differ but both are non-point changes with P* within 1e-3 of
each other, they are taken as the same first instability (a rearrangement
ends where the minimizer falls, so its pairs need not match) and counted as
a pair; first jumps at different P* are listed. The Newton kinds come from the rounding rule, the reference kinds from the
continuity slope: two rules on two protocols' recordings. Prints, per
(d, N, alpha), how many changes matched, the confusion matrix of kinds over
the matched ones, and every mismatch.
"""
import json
import sys
from collections import Counter, defaultdict


def load(path):
    with open(path) as f:
        data = json.load(f)
    runs = data if isinstance(data, list) else data.get("runs", [data])
    return {r["run_id"]: r for r in runs if "changes" in r}


def signature(c):
    return (c["added"], c["removed"], c["rattlers_left"], c["rattlers_entered"], c["excess_after"])


def same_event(n, r):
    if signature(n) != signature(r):
        return False
    lo, hi = sorted((r["pressure_lower"], r["pressure_upper"]))
    slack = abs(r["relative_width"] or 0.0) * max(abs(lo), abs(hi)) + 1e-300
    p = n["pressure_lower"]
    return lo - slack <= p <= hi + slack


def group(run_id):
    parts = dict((p[0], p[1:]) for p in run_id.split("-") if p)
    return (int(parts["d"]), int(parts["n"]), int(parts["a"]) / 1000)


def main():
    newton, reference = load(sys.argv[1]), load(sys.argv[2])
    per = defaultdict(lambda: {"runs": 0, "matched": 0, "first_jumps": 0, "conf": Counter(), "odd": []})
    for run_id in sorted(set(newton) & set(reference)):
        g = per[group(run_id)]
        g["runs"] += 1
        for k, (n, r) in enumerate(zip(newton[run_id]["changes"], reference[run_id]["changes"])):
            if not same_event(n, r):
                close = abs(n["pressure_lower"] / r["pressure_lower"] - 1) < 1e-3 if r["pressure_lower"] else False
                if n["kind"] != "point" and r["kind"] != "point" and close:
                    # Both protocols' first jump at the same P*: the same
                    # instability, but a rearrangement ends where the
                    # minimizer falls, so its pairs need not match.
                    g["first_jumps"] += 1
                    g["conf"][(n["kind"], r["kind"])] += 1
                elif n["kind"] != "point" and r["kind"] != "point":
                    g["odd"].append((run_id, k, "first jumps at different P*", n["kind"], r["kind"],
                                     signature(n), signature(r), n["pressure_lower"], r["pressure_lower"]))
                else:
                    g["odd"].append((run_id, k, "different events", n["kind"], r["kind"], signature(n),
                                     signature(r), n["pressure_lower"], r["pressure_lower"], r["pressure_upper"]))
                break
            g["matched"] += 1
            g["conf"][(n["kind"], r["kind"])] += 1
            if n["kind"] != r["kind"]:
                g["odd"].append((run_id, k, "kinds differ", n["kind"], r["kind"], n["rule"], r["rule"],
                                 r["slope"], r["max_displacement"]))
            if n["kind"] != "point" or r["kind"] != "point":
                break
    kinds = ["point", "jump", "degenerate", "unresolved"]
    for key in sorted(per):
        g = per[key]
        print(f"== d={key[0]} N={key[1]} alpha={key[2]}: {g['runs']} run pairs, {g['matched']} changes the same event"
              f" up to the first jump, {g['first_jumps']} first jumps at the same P* with other pairs (counted as a pair)")
        print("   newton \\ reference:", "  ".join(f"{k:>10}" for k in kinds))
        for a in kinds:
            print(f"   {a:>18}:", "  ".join(f"{g['conf'][(a, b)]:>10}" for b in kinds))
        for o in g["odd"]:
            print("     ", o)


if __name__ == "__main__":
    main()
