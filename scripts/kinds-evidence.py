#!/usr/bin/env python3
"""Evidence for the replay's point / jump / degenerate kinds on an ensemble.

Reads `jamreplay changes --json RUNS...` on stdin (standard library only) and
prints, per (d, N, alpha) group:
  - the histogram of the continuity statistic max(c_P, c_x) (rounding rule)
    or c_P (pressure rule), in decades, and the empty gap around
    its thresholds;
  - how many kinds change when the threshold is multiplied or divided by 100;
  - the confusion matrix of the replay's kind against the kind the
    protocol's event label implies (formed / opened -> point,
    instability -> jump, rearrangement -> degenerate), with every
    disagreement listed;
  - point / (point + jump) over whole trajectories and over first changes, with
    bootstrap standard errors over trajectories (2000 resamples, seed 1).

    jamreplay changes --json runs/ | scripts/kinds-evidence.py
"""
import json
import math
import random
import sys
from collections import Counter, defaultdict

# crates/jamrec-analysis/src/changes.rs
PRESSURE_MAX = 1e5
POSITION_MAX = 3e7
VELOCITY_MAX = 1e3


def stat(c):
    """The rule's statistic over its threshold (continuous iff <= 1)."""
    cp, cx, cv = c["continuity_pressure"], c["continuity_positions"], c["continuity_velocity"]
    if c["rule"] == "rounding":
        return max(cp / PRESSURE_MAX, cx / POSITION_MAX)
    if c["rule"] == "width":
        return max(cp / PRESSURE_MAX, cv / VELOCITY_MAX)
    return None


def kind_at(c, factor):
    s = stat(c)
    if s is None:
        return c["kind"]
    if s > factor:
        return "jump"
    if c["kind"] in ("point", "degenerate"):
        return c["kind"]
    # A jump that the scaled threshold would call continuous: point if one
    # event by the counts (the replay also checks the pairs' indices).
    one = (c["added"] + c["removed"] == 1 and c["rattlers_left"] + c["rattlers_entered"] == 0) or (
        c["rattlers_left"] + c["rattlers_entered"] == 1 and min(c["added"], c["removed"]) == 0)
    return "point" if one and abs(c["excess_after"] - c["excess_before"]) == 1 else "degenerate"


IMPLIED = {"formed": "point", "opened": "point", "instability": "jump",
           "rearrangement": "degenerate", "contact_formed": "point",
           "contact_opened": "point"}


def boot_se(values_per_run, rng, n_boot=2000):
    """SE of sum(points)/sum(changes) over trajectories, by resampling them."""
    runs = [v for v in values_per_run if v[1] > 0]
    if not runs:
        return float("nan"), float("nan")
    frac = sum(p for p, _ in runs) / sum(n for _, n in runs)
    stats = []
    for _ in range(n_boot):
        s = [runs[rng.randrange(len(runs))] for _ in runs]
        stats.append(sum(p for p, _ in s) / sum(n for _, n in s))
    m = sum(stats) / len(stats)
    return frac, math.sqrt(sum((x - m) ** 2 for x in stats) / (len(stats) - 1))


def main():
    data = json.load(sys.stdin)
    runs = data if isinstance(data, list) else data.get("runs", [data])
    groups = defaultdict(list)
    for r in runs:
        if "changes" not in r:
            continue
        # run ids read d<dim>-n<N>-a<1000 alpha>-s<seed>
        parts = dict((p[0], p[1:]) for p in r["run_id"].split("-") if p)
        key = (int(parts["d"]), int(parts["n"]), int(parts["a"]) / 1000)
        groups[key].append(r)
    rng = random.Random(1)
    for key in sorted(groups, key=lambda k: tuple(x or 0 for x in k)):
        members = groups[key]
        changes = [c for r in members for c in r["changes"]]
        print(f"== d={key[0]} N={key[1]} alpha={key[2]}: {len(members)} runs, {len(changes)} changes")
        print("   rules:", dict(Counter(c["rule"] for c in changes)))
        print("   kinds:", dict(Counter(c["kind"] for c in changes)))
        hist = Counter()
        below, above = 0.0, math.inf
        for c in changes:
            s = stat(c)
            if s is None:
                continue
            b = -99 if s <= 0 else math.floor(math.log10(s))
            hist[b] += 1
            if s <= 1:
                below = max(below, s)
            else:
                above = min(above, s)
        print("   statistic / threshold, decades:",
              " ".join(f"[1e{b}]:{hist[b]}" if b > -99 else f"[0]:{hist[b]}" for b in sorted(hist)))
        cont = [c for c in changes if c["rule"] == "rounding" and c["kind"] in ("point", "degenerate")]
        if cont:
            print(f"   rounding rule, continuous changes: largest c_P {max(c['continuity_pressure'] for c in cont):.3g},"
                  f" largest c_x {max(c['continuity_positions'] for c in cont):.3g}")
        for rule in ("rounding", "width"):
            sub = [stat(c) for c in changes if c["rule"] == rule]
            lo = max([x for x in sub if x <= 1], default=0.0)
            hi = min([x for x in sub if x > 1], default=math.inf)
            print(f"   {rule} rule: {len(sub)} changes, largest continuous {lo:.3g}, smallest discontinuous {hi:.3g} (x threshold)")
        print(f"   largest continuous {below:.3g}, smallest discontinuous {above:.3g}"
              f" (gap {math.log10(above / below) if below > 0 and above < math.inf else float('nan'):.1f} decades)")
        for f in (1e-2, 1 / 30, 30, 1e2):
            moved = sum(kind_at(c, f) != c["kind"] for c in changes)
            print(f"   threshold x{f:g}: {moved} kinds change")
        conf = Counter()
        odd = []
        for r in members:
            for c in r["changes"]:
                implied = IMPLIED.get(c["protocol_label"], "-")
                conf[(c["kind"], implied)] += 1
                if implied != c["kind"]:
                    odd.append((r.get("run_id"), c["change_index"], c["kind"], c["protocol_label"],
                                c["excess_before"], c["excess_after"], c["rule"]))
        kinds = ["point", "jump", "degenerate", "unresolved"]
        labels = ["point", "jump", "degenerate", "-"]
        print("   replay kind \\ protocol label:", "  ".join(f"{l:>10}" for l in labels))
        for k in kinds:
            print(f"   {k:>29}:", "  ".join(f"{conf[(k, l)]:>10}" for l in labels))
        for o in odd:
            print("     disagrees:", o)
        per_run_all = []
        per_run_first = []
        for r in members:
            ch = r["changes"]
            judged = [c for c in ch if c["kind"] in ("point", "jump")]
            per_run_all.append((sum(c["kind"] == "point" for c in judged), len(judged)))
            if ch and ch[0]["kind"] in ("point", "jump"):
                per_run_first.append((int(ch[0]["kind"] == "point"), 1))
        fa, sa = boot_se(per_run_all, rng)
        ff, sf = boot_se(per_run_first, rng)
        print(f"   point / (point + jump): all changes {fa:.3f} +- {sa:.3f}; first changes {ff:.3f} +- {sf:.3f}")


if __name__ == "__main__":
    main()
