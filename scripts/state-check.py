#!/usr/bin/env python3
"""Independent check of every recorded jammed state: contacts, rattlers, force balance.

For every PackingState in a recording (the /packing/state messages: ladder,
seed and switch states; and both ends, lower and upper, of every
/contacts/change), this recomputes from the positions, diameters, box length,
strain and the run header's alpha alone -- never from the recorded contact
list, rattler list or force ratios -- :

1. every overlapping pair, by brute force over all pairs (no neighbour list),
   with the Lees-Edwards minimum image exactly as
   crates/jamrec-sim/src/space/sim_box.rs does it (round-half-even by the
   1.5 * 2^52 trick, the strain reduced to [-1/2, 1/2)); a contact is
   r^2 < sigma_ij^2 with delta = 1 - r/sigma_ij > 0, as in
   energy/contacts.rs; the potential U = (eps/alpha) delta^alpha, eps = 1,
   |U'| = delta^(alpha-1)/sigma, U'' = (alpha-1) delta^(alpha-2)/sigma^2
   (energy/potential.rs);
2. the rattlers, by iterative removal of particles with fewer than d + 1
   contacts (PHYSICS.md 2), every overlapping pair counted;
3. the comparison with the recorded rattlers, backbone network, N_c, N' and P;
4. the rattler overlap: the largest overlap of any contact of a rattler in
   units of eps_mach L (L the box length: the rounding of a coordinate, below
   which an overlap computed from two coordinates cannot be resolved), and
   also in units of eps_mach sigma_ij = delta / eps_mach. Requirement: <= 4
   eps_mach L ("a rattler carries no force"; the simulation's
   ROUNDING_OVERLAP_ULPS, energy/contacts.rs);
5. force balance on the backbone: the net force on each non-rattler from the
   backbone contacts only (contacts among non-rattlers), max_i |F_i| over the
   mean backbone contact force <|f_ij|>, and that ratio in units of its floor
   eps_mach (L k_max + f_max) / <|f_ij|> (k_max = max U'', f_max = max |U'|
   over backbone contacts). Requirement: <= 4 floors. The same ratio with the
   net forces from ALL contacts (rattler contacts included; this is what the
   simulation records as max_force_ratio, elastic/balance.rs) is reported
   alongside, and compared with the recorded max_force_ratio /
   force_floor_ratio where the recorded rattlers agree with ours.
   States without a backbone (unjammed, P = 0) are skipped for 4 and 5.

    ~/.cache/jamrec-venv/bin/python scripts/state-check.py RUN.mcap... [--json] [--all-states]

Text output: a summary per file and in total, then every violating state and
every mismatch with the recording. --json prints one JSON object instead;
--all-states adds one row per checked state to it.
"""
import argparse
import json
import sys

import numpy as np
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

EPS = float(np.finfo(np.float64).eps)  # f64::EPSILON = 2.220446049250313e-16
SHIFT = 6_755_399_441_055_744.0  # 1.5 * 2^52, as round_fast in sim_box.rs
OVERLAP_LIMIT = 4.0  # rattler overlap, units of eps_mach L (a coordinate's rounding)
BALANCE_LIMIT = 4.0  # backbone force balance, units of its floor

PHASES = {0: "unspecified", 1: "seed", 2: "switch", 3: "ladder", 4: "bracket"}
STATUS = {0: "unspecified", 1: "converged", 2: "unjammed", 3: "iteration_cap", 4: "precision_floor",
          5: "newton", 6: "handoff", 7: "newton_failed"}


def round_fast(x):
    """Round half to even exactly as sim_box.rs round_fast (valid for |x| < 2^51)."""
    return (x + SHIFT) - SHIFT


def min_image(d, box_len, strain):
    """Lees-Edwards minimum image of separations d (..., dim), as SimBox::min_image."""
    d = d.copy()
    l = box_len
    gamma = strain - round_fast(strain)  # reduced_strain
    n = round_fast(d[..., 1] / l)
    d[..., 1] -= n * l
    d[..., 0] -= n * gamma * l
    d[..., 0] -= l * round_fast(d[..., 0] / l)
    if d.shape[-1] == 3:
        d[..., 2] -= l * round_fast(d[..., 2] / l)
    return d


def pow_am1(delta, alpha):
    """delta^(alpha-1) with the fast paths of potential.rs."""
    if alpha == 2.0:
        return delta.copy()
    if alpha == 2.5:
        return delta * np.sqrt(delta)
    if alpha == 3.0:
        return delta * delta
    return delta ** (alpha - 1.0)


def find_contacts(x, s, box_len, strain, alpha):
    """All overlapping pairs i < j by brute force."""
    n, dim = x.shape
    ii, jj = np.triu_indices(n, 1)
    d = min_image(x[ii] - x[jj], box_len, strain)
    sig = 0.5 * (s[ii] + s[jj])
    r2 = d[:, 0] * d[:, 0]
    for a in range(1, dim):
        r2 = r2 + d[:, a] * d[:, a]
    r = np.sqrt(r2)
    delta = 1.0 - r / sig
    keep = (r2 < sig * sig) & (delta > 0.0)
    ii, jj, d, r, sig, delta = ii[keep], jj[keep], d[keep], r[keep], sig[keep], delta[keep]
    p1 = pow_am1(delta, alpha)
    fmag = p1 / sig  # |U'|
    if alpha == 2.0:
        k = (alpha - 1.0) * np.ones_like(delta) / (sig * sig)
    else:
        k = (alpha - 1.0) * (p1 / delta) / (sig * sig)  # U''
    return dict(i=ii, j=jj, rij=d, r=r, sigma=sig, delta=delta, f=fmag, k=k)


def rattlers(n, dim, ci, cj):
    """Iterative removal of particles with fewer than dim + 1 contacts."""
    rat = np.zeros(n, bool)
    while True:
        alive = ~rat[ci] & ~rat[cj]
        count = np.bincount(ci[alive], minlength=n) + np.bincount(cj[alive], minlength=n)
        new = (~rat) & (count < dim + 1)
        if not new.any():
            return rat
        rat |= new


def net_forces(n, dim, c, mask):
    """Net force on every particle from the contacts selected by mask."""
    fvec = c["rij"][mask] * (c["f"][mask] / c["r"][mask])[:, None]  # force on i from j
    F = np.zeros((n, dim))
    np.add.at(F, c["i"][mask], fvec)
    np.add.at(F, c["j"][mask], -fvec)
    return F


def check_state(ps, header, where):
    dim = ps.dim or header.dim
    x = np.asarray(ps.positions, float).reshape(-1, dim)
    n = x.shape[0]
    s = np.asarray(ps.diameters if len(ps.diameters) else header.diameters, float)
    L, gamma, alpha = ps.box_len, ps.strain, header.alpha
    if ps.phase == 1 and header.seed_alpha > 0:  # PHASE_SEED: the alpha = 2 seed packing
        alpha = header.seed_alpha
    c = find_contacts(x, s, L, gamma, alpha)
    ci, cj = c["i"], c["j"]
    rat = rattlers(n, dim, ci, cj)
    bb = ~rat[ci] & ~rat[cj]
    n_nonr = int((~rat).sum())
    ncont = np.bincount(ci, minlength=n) + np.bincount(cj, minlength=n)
    vol = L**dim
    row = dict(where)
    row.update(
        phase=PHASES.get(ps.phase, str(ps.phase)),
        state_index=int(ps.state_index),
        pressure_recorded=ps.pressure,
        n_contacts_all=int(len(ci)),
        n_contacts_backbone=int(bb.sum()),
        n_nonrattlers=n_nonr,
        rattlers=[int(k) for k in np.flatnonzero(rat)],
        # P from the backbone contacts (as recorded) and from all contacts.
        pressure_backbone=float((c["f"][bb] * c["r"][bb]).sum() / (dim * vol)),
        pressure_all=float((c["f"] * c["r"]).sum() / (dim * vol)),
    )
    row["jammed"] = bool(bb.any())

    # 3. against the recording.
    rec_rat = sorted(int(k) for k in ps.rattlers)
    rec_net = set(zip((int(k) for k in ps.contact_i), (int(k) for k in ps.contact_j)))
    own_net = set(zip(ci[bb].tolist(), cj[bb].tolist()))
    mism = {}
    if rec_rat != row["rattlers"]:
        mism["rattlers_only_recorded"] = sorted(set(rec_rat) - set(row["rattlers"]))
        mism["rattlers_only_ours"] = sorted(set(row["rattlers"]) - set(rec_rat))
    if rec_net != own_net:
        mism["backbone_only_recorded"] = sorted(rec_net - own_net)
        mism["backbone_only_ours"] = sorted(own_net - rec_net)
    if ps.n_contacts != row["n_contacts_backbone"]:
        mism["n_contacts"] = [int(ps.n_contacts), row["n_contacts_backbone"]]
    if ps.n_nonrattlers != n_nonr:
        mism["n_nonrattlers"] = [int(ps.n_nonrattlers), n_nonr]
    if row["jammed"] or ps.pressure != 0:
        prel = abs(ps.pressure - row["pressure_backbone"]) / max(abs(ps.pressure), 1e-300)
        if prel > 1e-10:
            mism["pressure_rel_diff"] = prel
    row["mismatch"] = mism
    row["rattlers_match"] = "rattlers_only_recorded" not in mism and "backbone_only_recorded" not in mism

    # 4. rattler overlaps (over all contacts touching one of our rattlers).
    rc = rat[ci] | rat[cj]
    row["rattler_overlap_units"] = 0.0
    row["rattler_overlap"] = None
    row["rattler_overlap_L_units"] = 0.0
    if rc.any():
        units = c["delta"][rc] / EPS  # (sigma - r)/(eps sigma) = delta/eps
        k = int(np.argmax(units))
        a, b = int(ci[rc][k]), int(cj[rc][k])
        p = a if rat[a] else b
        row["rattler_overlap_units"] = float(units[k])
        row["rattler_overlap_L_units"] = float(c["delta"][rc][k] * c["sigma"][rc][k] / (EPS * L))
        row["rattler_overlap"] = dict(
            particle=p, pair=[a, b], overlap=float(c["delta"][rc][k] * c["sigma"][rc][k]),
            units=float(units[k]), n_contacts=int(ncont[p]),
            contacts=[[int(ci[m]), int(cj[m]), float(c["delta"][m] / EPS)]
                      for m in np.flatnonzero((ci == p) | (cj == p))])
        # Every rattler with a contact above the limit: [particle, its contacts, its largest overlap].
        per = np.zeros(n)
        units_l = c["delta"][rc] * c["sigma"][rc] / (EPS * L)
        np.maximum.at(per, ci[rc], units_l)
        np.maximum.at(per, cj[rc], units_l)
        row["rattler_overlap"]["offenders"] = [[int(q), int(ncont[q]), float(per[q])]
                                               for q in np.flatnonzero(rat & (per > OVERLAP_LIMIT))]
    # The same with the recorded rattler set, when it differs from ours.
    if "rattlers_only_recorded" in mism and rec_rat:
        rr = np.zeros(n, bool)
        rr[rec_rat] = True
        m = rr[ci] | rr[cj]
        row["recorded_rattler_overlap_units"] = float((c["delta"][m] / EPS).max()) if m.any() else 0.0

    # 5. force balance.
    if row["jammed"]:
        fb = c["f"][bb]
        mean = float(fb.mean())
        floor = EPS * (L * float(c["k"][bb].max()) + float(fb.max())) / mean
        nr = ~rat
        Fb = net_forces(n, dim, c, bb)
        Fa = net_forces(n, dim, c, np.ones(len(ci), bool))
        nb = np.linalg.norm(Fb, axis=1)
        na = np.linalg.norm(Fa, axis=1)
        wb = int(np.flatnonzero(nr)[np.argmax(nb[nr])])
        wa = int(np.flatnonzero(nr)[np.argmax(na[nr])])
        row.update(
            mean_contact_force=mean, floor_ratio=floor,
            balance_ratio=float(nb[wb] / mean), balance_units=float(nb[wb] / mean / floor), balance_worst=wb,
            balance_all_ratio=float(na[wa] / mean), balance_all_units=float(na[wa] / mean / floor),
            balance_all_worst=wa,
            rattler_force_units=float(na[rat].max() / mean / floor) if rat.any() else 0.0,
        )
        rec_units = ps.max_force_ratio / ps.force_floor_ratio if ps.force_floor_ratio > 0 else None
        row.update(rec_max_force_ratio=ps.max_force_ratio, rec_force_floor_ratio=ps.force_floor_ratio,
                   rec_mean_contact_force=ps.mean_contact_force, rec_units=rec_units)
    row["alpha_used"] = alpha
    row["minimizer_status"] = STATUS.get(ps.minimizer_status, str(ps.minimizer_status))
    row["converged_recorded"] = bool(ps.converged)
    return row


def read_states(path):
    header, rows = None, []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, ch, _, m in reader.iter_decoded_messages():
            if ch.topic == "/run/header":
                header = m
            elif ch.topic == "/packing/state":
                rows.append((dict(file=path, kind="state", index=int(m.state_index), end=None), m))
            elif ch.topic == "/contacts/change":
                for end in ("lower", "upper"):
                    rows.append((dict(file=path, kind="change", index=int(m.change_index), end=end),
                                 getattr(m, end)))
    if header is None:
        raise SystemExit(f"{path}: no /run/header message")
    return header, rows


def pct(v, q):
    return float(np.percentile(v, q)) if len(v) else None


def summarize(rows):
    j = [r for r in rows if r["jammed"]]
    ov = [r["rattler_overlap_units"] for r in j]
    bu = [r["balance_units"] for r in j]
    au = [r["balance_all_units"] for r in j]
    cmp_rows = [r for r in j if r["rattlers_match"] and r["rec_units"] is not None]
    # Agreement with the recorded values where the recorded rattlers agree.
    floor_rel = [abs(r["floor_ratio"] / r["rec_force_floor_ratio"] - 1) for r in cmp_rows]
    mean_rel = [abs(r["mean_contact_force"] / r["rec_mean_contact_force"] - 1) for r in cmp_rows]
    units_diff = [abs(r["balance_all_units"] - r["rec_units"]) for r in cmp_rows]
    return dict(
        states=len(rows),
        jammed_checked=len(j),
        skipped_no_backbone=len(rows) - len(j),
        rattler_overlap_violations=sum(r["rattler_overlap_L_units"] > OVERLAP_LIMIT for r in j),
        # Above 4 ulps of a coordinate of size L (eps_mach L): beyond what rounding of the positions explains.
        rattler_overlap_above_4_eps_L=sum(r["rattler_overlap_L_units"] > OVERLAP_LIMIT for r in j),
        balance_violations=sum(b > BALANCE_LIMIT for b in bu),
        balance_all_contacts_violations=sum(b > BALANCE_LIMIT for b in au),
        recorded_balance_violations=sum(r["rec_units"] is not None and r["rec_units"] > BALANCE_LIMIT for r in j),
        mismatching_states=sum(bool(r["mismatch"]) for r in rows),
        rattler_mismatch_states=sum(not r["rattlers_match"] for r in rows),
        rattler_overlap_units=dict(max=max(ov, default=None), p99=pct(ov, 99)),
        balance_units=dict(max=max(bu, default=None), p99=pct(bu, 99)),
        balance_all_contacts_units=dict(max=max(au, default=None), p99=pct(au, 99)),
        vs_recorded=dict(
            states_compared=len(cmp_rows),
            floor_ratio_max_rel_diff=max(floor_rel, default=None),
            mean_contact_force_max_rel_diff=max(mean_rel, default=None),
            all_contacts_units_minus_recorded_units_max_abs=max(units_diff, default=None),
            recorded_units=dict(max=max((r["rec_units"] for r in cmp_rows), default=None),
                                p99=pct([r["rec_units"] for r in cmp_rows], 99)),
        ),
    )


def label(r):
    if r["kind"] == "state":
        return f"state {r['index']} ({r['phase']})"
    return f"change {r['index']} {r['end']}"


def fmt(v, spec=".3g"):
    return "-" if v is None else format(v, spec)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("files", nargs="+", metavar="RUN.mcap")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--all-states", action="store_true", help="with --json: one row per state")
    args = ap.parse_args()

    per_file, all_rows = {}, []
    for path in args.files:
        header, states = read_states(path)
        rows = [check_state(m, header, w) for w, m in states]
        for r in rows:
            r["run_id"] = header.run_id
        per_file[path] = dict(run_id=header.run_id, dim=header.dim, n=header.n, alpha=header.alpha,
                              seed=header.seed, **summarize(rows))
        all_rows += rows

    total = summarize(all_rows)
    j = [r for r in all_rows if r["jammed"]]
    ov_viol = [dict(file=r["file"], kind=r["kind"], index=r["index"], end=r["end"], phase=r["phase"],
                    pressure=r["pressure_recorded"], pressure_all_contacts=r["pressure_all"],
                    units_eps_L=r["rattler_overlap_L_units"], status=r["minimizer_status"],
                    converged_recorded=r["converged_recorded"], rattler_force_units=r["rattler_force_units"],
                    **r["rattler_overlap"])
               for r in j if r["rattler_overlap_L_units"] > OVERLAP_LIMIT]
    bal_viol = [dict(file=r["file"], kind=r["kind"], index=r["index"], end=r["end"], phase=r["phase"],
                     balance_units=r["balance_units"], balance_ratio=r["balance_ratio"],
                     particle=r["balance_worst"], balance_all_units=r["balance_all_units"],
                     recorded_units=r["rec_units"], status=r["minimizer_status"],
                     converged_recorded=r["converged_recorded"])
                for r in j if r["balance_units"] > BALANCE_LIMIT]
    mism = [dict(file=r["file"], kind=r["kind"], index=r["index"], end=r["end"], **r["mismatch"])
            for r in all_rows if r["mismatch"]]

    if args.json:
        out = dict(limits=dict(rattler_overlap_units=OVERLAP_LIMIT, balance_floor_units=BALANCE_LIMIT),
                   files=per_file, total=total, rattler_overlap_violations=ov_viol,
                   balance_violations=bal_viol, mismatches=mism)
        if args.all_states:
            out["states"] = all_rows
        json.dump(out, sys.stdout, indent=1, default=float)
        print()
        return

    def block(name, s):
        print(f"{name}")
        print(f"  states {s['states']}  jammed checked {s['jammed_checked']}  skipped (no backbone) "
              f"{s['skipped_no_backbone']}  states differing from the recording {s['mismatching_states']} "
              f"(rattlers/backbone differ: {s['rattler_mismatch_states']})")
        print(f"  rattler overlap > {OVERLAP_LIMIT:g} eps L: {s['rattler_overlap_violations']} states; "
              f"in eps sigma: max {fmt(s['rattler_overlap_units']['max'])}, p99 {fmt(s['rattler_overlap_units']['p99'])}")
        print(f"  backbone balance > {BALANCE_LIMIT:g} floors: {s['balance_violations']} states; "
              f"max {fmt(s['balance_units']['max'])}, p99 {fmt(s['balance_units']['p99'])} floors")
        print(f"  same with all contacts: {s['balance_all_contacts_violations']} states; "
              f"max {fmt(s['balance_all_contacts_units']['max'])}, "
              f"p99 {fmt(s['balance_all_contacts_units']['p99'])} floors "
              f"(recorded ratio/floor > 4: {s['recorded_balance_violations']} states)")
        v = s["vs_recorded"]
        print(f"  vs recorded (states with matching rattlers: {v['states_compared']}): floor ratio rel. diff "
              f"<= {fmt(v['floor_ratio_max_rel_diff'])}, <|f|> rel. diff <= "
              f"{fmt(v['mean_contact_force_max_rel_diff'])}, |all-contacts units - recorded units| <= "
              f"{fmt(v['all_contacts_units_minus_recorded_units_max_abs'])} (recorded: max "
              f"{fmt(v['recorded_units']['max'])}, p99 {fmt(v['recorded_units']['p99'])} floors)")

    for path, s in per_file.items():
        block(f"{path}  [{s['run_id']}: d={s['dim']} N={s['n']} alpha={s['alpha']:g} seed={s['seed']}]", s)
    if len(per_file) > 1:
        block("TOTAL", total)
    print(f"\nrattler-overlap violations ({len(ov_viol)}):")
    for v in ov_viol:
        cs = ", ".join(f"({a},{b}) {u:.3g}" for a, b, u in v["contacts"])
        print(f"  {v['file']}: {label(dict(v, phase=v['phase']))}: particle {v['particle']} "
              f"({v['n_contacts']} contacts: {cs}), overlap {v['overlap']:.3g} = {v['units']:.3g} eps sigma; "
              f"({v['units_eps_L']:.3g} eps L); P recorded {v['pressure']:.6g}, with all contacts "
              f"{v['pressure_all_contacts']:.6g}; status {v['status']}, converged {v['converged_recorded']}; "
              f"net force on rattlers {v['rattler_force_units']:.3g} floors")
        print("      rattlers above the limit [particle, contacts, largest overlap / eps sigma]: "
              + ", ".join(f"[{q}, {k}, {u:.3g}]" for q, k, u in v["offenders"]))
    print(f"\nbackbone-balance violations ({len(bal_viol)}):")
    for v in bal_viol:
        print(f"  {v['file']}: {label(v)}: particle {v['particle']}, max|F|/<|f|> {v['balance_ratio']:.3g} = "
              f"{v['balance_units']:.3g} floors (all contacts {v['balance_all_units']:.3g}, recorded "
              f"{fmt(v['recorded_units'])}); status {v['status']}, converged {v['converged_recorded']}")
    print(f"\nstates differing from the recording ({len(mism)}):")
    for v in mism:
        extra = {k: x for k, x in v.items() if k not in ("file", "kind", "index", "end")}
        print(f"  {v['file']}: {label(dict(v, phase=''))}: {extra}")


if __name__ == "__main__":
    main()
