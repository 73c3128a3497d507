#!/usr/bin/env python3
"""Independent check of where the simulator located its contact changes.

For every /contacts/change of a recording whose lower end is jammed and whose
lower and upper backbone networks differ by exactly one pair (one contact
formed or one opened), this recomputes the location of the change from the
recorded lower end state alone -- positions, diameters, box length, strain
and the run header's alpha; never from the recorded contact lists, the
recorded moduli or the simulator's event prediction -- and compares it with
the recorded bracket [phi_lower, phi_upper]:

1. the network N: the lower end's backbone, recomputed from the positions
   (every overlapping pair, by brute force with the Lees-Edwards minimum
   image of crates/jamrec-sim/src/space/sim_box.rs; rattlers removed by the
   rule of d + 1 contacts) with the functions of scripts/state-check.py; the
   upper end's backbone likewise, and the changed pair is their difference;
2. the energy on N only, continued through zero overlap,
   U_c(delta) = |delta|^alpha / alpha, delta = 1 - r/sigma_ij (even in delta:
   a stretched network pair pulls; pairs outside N and rattlers are ignored),
   with each pair's periodic image fixed at the lower end's minimum image;
3. affine compression: ln(phi/phi_lower) = t, the box length L = L_lower
   exp(-t/d), positions scaled with L, strain unchanged; at each t force
   balance on N by a dense Newton solve (gradient and Hessian of U_c written
   out below, one non-rattler pinned), started from the previous solution.
   The solve is mixed precision: positions, separations and the gradient in
   numpy.longdouble (x86 80-bit: eps 1.1e-19), the Hessian and the linear
   solve in f64 (iterative refinement), so the balanced states, and the event
   function on them, are resolved some 2000 times below an f64 ulp of a
   coordinate;
4. the event function g of the change along this family: for an opened pair
   its overlap delta_ij, for a formed pair (not in N) its gap r/sigma_ij - 1.
   A state is good when balanced (largest net force below 1e-2 f64 floors
   eps_mach (L k_max + f_max): the longdouble solve got there) and stable
   (pinned Hessian positive definite) with g > 0. From a good state at
   phi_lower (or, when the polished lower end has g <= 0 or none is found
   there, the first good one 2^k ulps below), continuation downwards over a
   local scan (41 points over |t| <= 1e-9: the slope dg/dt), then upwards
   over the local and a wide scan (41 points over |t| <= 1e-6, then doubling
   up to 1e-2) to the first state that is not good, and bisection (every
   trial from the good state below it) to 0.01 eps in t. The change is a
   root of g when g -> 0 from both sides (phi*_indep by linear interpolation
   between the two last states), else the end of the lower family: no
   balanced state above (a fold; Newton, with a backtracking line search on
   the largest net force, stalls) or g jumps to another branch;
5. the comparison: t* = (phi*_indep - phi_lower)/phi_lower in units of
   eps_mach, and whether phi*_indep lies within [phi_lower - k ulps,
   phi_upper + k ulps] (k = 8, ulps of phi: numpy.spacing), with its
   distance outside in ulps; the independent pressure on N at phi*_indep
   against the recorded P* (pressure_star); and whether another pair's event
   came first (another overlap of N or gap among non-rattlers <= 0 at the
   last good state).

Alongside, the precision of the recorded location itself: the resolution
eps_mach L / (sigma_ij |dg/dt|) in ulps of phi (a rounding of one coordinate
moves the root by this much), and the polish shift, -(g(polished) -
g(recorded))/(dg/dt) in ulps: how far the root moves when the recorded lower
end, balanced only to its f64 floor, is balanced exactly (a soft mode
amplifies the floor). A disagreement is "explained" when the distance outside
is within k + resolution + |polish shift| (the root of g on the recorded
state lies in the bracket), or, for the end of the family, when no exact
balanced state exists at phi_lower but the best one there is within 4 f64
floors (what the simulator accepts as balanced).

    ~/.cache/jamrec-venv/bin/python scripts/event-check.py RUN.mcap... [--json] [--k 8] [--accept-explained]

Text output: per file and in total the counts (checked, agree, disagree,
skipped by reason) and the largest discrepancies, one row per checked change,
then the disagreements; --json prints one JSON object instead. Exit code 0 if
every checked change agrees (with --accept-explained: or its disagreement is
explained), 1 if one disagrees, 2 if an input cannot be read.
"""
import argparse
import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

# The minimum image, contact search and rattler rule of the state check.
_spec = importlib.util.spec_from_file_location("state_check", Path(__file__).with_name("state-check.py"))
sc = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(sc)

EPS = float(np.finfo(np.float64).eps)
LD = np.longdouble
EPS_LD = float(np.finfo(LD).eps)
K_ULPS = 8.0
LOCATED_ULPS = 64.0  # a bracket at most this wide locates its change (wider: a jump left unlocated)
WIDE, LOCAL, NPTS = 1e-6, 1e-9, 41  # scans: |t| <= WIDE, |t| <= LOCAL, NPTS points each
ROOT_TOL = 1e-2 * EPS  # final bracket of the bisection in t (L is resolved to ~1e-3 eps in longdouble)
GAP_CUTOFF = 0.05  # non-network pairs with r/sigma - 1 below this are watched
MAX_STEP = 0.05  # longest Newton step (sigma_s); longer ones are shortened
PRECISE = 1e-2  # a balanced state: largest net force below this many f64 floors eps (L k_max + f_max)



def enum_name(msg, field, prefix):
    """An enum field by the name the file's own schema gives it (CHANGE_CAUSE_FOLD: "fold")."""
    v = getattr(msg, field)
    fd = msg.DESCRIPTOR.fields_by_name[field]
    ev = fd.enum_type.values_by_number.get(v) if fd.enum_type is not None else None
    return ev.name.removeprefix(prefix).lower() if ev is not None else str(v)


class Unreadable(Exception):
    pass


def backbone(ps, header):
    """Positions, diameters and the recomputed backbone (set of pairs), rattlers."""
    dim = ps.dim or header.dim
    x = np.asarray(ps.positions, float).reshape(-1, dim)
    s = np.asarray(ps.diameters if len(ps.diameters) else header.diameters, float)
    c = sc.find_contacts(x, s, ps.box_len, ps.strain, header.alpha)
    rat = sc.rattlers(x.shape[0], dim, c["i"], c["j"])
    bb = ~rat[c["i"]] & ~rat[c["j"]]
    net = set(zip(c["i"][bb].tolist(), c["j"][bb].tolist()))
    return x, s, net, rat


def images(x, L, gamma, ii, jj):
    """Lattice shifts (units of L) of the lower end's minimum image of pairs (ii, jj):
    sep = x_i - x_j - shift * L, shift = (n_x + n_y gamma_red, n_y[, n_z])."""
    dim = x.shape[1]
    raw = x[ii] - x[jj]
    d = sc.min_image(raw, L, gamma)
    g = gamma - sc.round_fast(gamma)
    ny = np.rint((raw[:, 1] - d[:, 1]) / L)
    nx = np.rint((raw[:, 0] - d[:, 0] - ny * g * L) / L)
    sh = np.zeros((len(ii), dim), LD)
    sh[:, 0] = LD(nx) + LD(ny) * LD(g)
    sh[:, 1] = LD(ny)
    if dim == 3:
        sh[:, 2] = LD(np.rint((raw[:, 2] - d[:, 2]) / L))
    check = raw - np.asarray(sh, float) * L
    assert np.abs(check - d).max() <= 1e-9 * L, "image shifts do not reproduce the minimum image"
    return sh


class Family:
    """Force balance on a fixed network N with the continued energy, under affine compression."""

    def __init__(self, x, s, L0, gamma, alpha, net, rat, watch):
        self.n, self.dim = x.shape
        self.L0 = LD(L0)
        self.alpha = LD(alpha)
        self.alpha2 = alpha == 2.0
        pairs = sorted(net)
        self.ii = np.array([p[0] for p in pairs], int)
        self.jj = np.array([p[1] for p in pairs], int)
        self.pairs = pairs
        self.sig = LD(0.5) * (LD(s[self.ii]) + LD(s[self.jj]))
        self.shift = images(x, L0, gamma, self.ii, self.jj)
        # Watched pairs outside N (gaps), among non-rattlers.
        self.wi = np.array([p[0] for p in watch], int)
        self.wj = np.array([p[1] for p in watch], int)
        self.wpairs = list(watch)
        self.wsig = LD(0.5) * (LD(s[self.wi]) + LD(s[self.wj])) if len(watch) else np.zeros(0, LD)
        self.wshift = images(x, L0, gamma, self.wi, self.wj) if len(watch) else np.zeros((0, self.dim), LD)
        nonr = np.flatnonzero(~rat)
        self.pin = int(nonr[0])
        free = np.zeros((self.n, self.dim), bool)
        free[nonr] = True
        free[self.pin] = False
        self.free = free.reshape(-1)
        self.nonr = nonr
        self.X0 = np.asarray(x, LD)

    def L(self, t):
        return self.L0 * np.exp(-LD(t) / LD(self.dim))

    def sep(self, X, L, ii, jj, sh):
        return X[ii] - X[jj] - sh * L

    def terms(self, X, L):
        d = self.sep(X, L, self.ii, self.jj, self.shift)
        r = np.sqrt((d * d).sum(axis=1))
        delta = LD(1) - r / self.sig
        a = np.abs(delta)
        p1 = a if self.alpha2 else a ** (self.alpha - LD(1))
        du = -np.sign(delta) * p1 / self.sig  # dU_c/dr
        if self.alpha2:
            d2u = np.ones_like(a) / (self.sig * self.sig)
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                p2 = np.where(a > 0, p1 / a, LD(0))
            d2u = (self.alpha - LD(1)) * p2 / (self.sig * self.sig)
        return d, r, delta, du, d2u

    def gradient(self, X, L, tm=None):
        d, r, delta, du, d2u = tm if tm is not None else self.terms(X, L)
        fv = d * (du / r)[:, None]  # dU/dx_i of the pair
        G = np.zeros((self.n, self.dim), LD)
        np.add.at(G, self.ii, fv)
        np.add.at(G, self.jj, -fv)
        return G

    def hessian(self, tm):
        d, r, delta, du, d2u = (np.asarray(v, float) for v in tm)
        dim, n = self.dim, self.n
        u = d / r[:, None]
        nn = u[:, :, None] * u[:, None, :]
        eye = np.eye(dim)[None]
        K = d2u[:, None, None] * nn + (du / r)[:, None, None] * (eye - nn)
        H = np.zeros((n * dim, n * dim))
        a = np.arange(dim)
        ri = (self.ii[:, None] * dim + a)[:, :, None]
        ci = (self.ii[:, None] * dim + a)[:, None, :]
        rj = (self.jj[:, None] * dim + a)[:, :, None]
        cj = (self.jj[:, None] * dim + a)[:, None, :]
        np.add.at(H, (ri, ci), K)
        np.add.at(H, (rj, cj), K)
        np.add.at(H, (ri, cj), -K)
        np.add.at(H, (rj, ci), -K)
        f = self.free
        return H[np.ix_(f, f)]

    def residual(self, X, L):
        tm = self.terms(X, L)
        g = self.gradient(X, L, tm).reshape(-1)[self.free]
        return tm, g, (float(np.abs(g).max()) if len(g) else 0.0)

    def solve(self, X, L, maxit=60):
        """Newton at fixed L from X, each step backtracked until the largest net force
        decreases; stops when no step decreases it (the longdouble floor, or no
        balanced state nearby). Returns (X, info)."""
        X = X.copy()
        tm, g, gn = self.residual(X, L)
        hist = [gn]
        info = dict(iterations=0, halvings=0, creeping=False)
        creep = 0
        for it in range(maxit):
            if gn == 0.0:
                break
            H = self.hessian(tm)
            try:
                dx = np.linalg.solve(H, -np.asarray(g, float))
            except np.linalg.LinAlgError:
                dx = np.linalg.lstsq(H, -np.asarray(g, float), rcond=None)[0]
            if not np.all(np.isfinite(dx)):
                break
            step = min(1.0, MAX_STEP / max(float(np.abs(dx).max()), 1e-300))
            dxl = np.asarray(dx, LD)
            for _ in range(12):
                Xn = X.reshape(-1).copy()
                Xn[self.free] += LD(step) * dxl
                Xn = Xn.reshape(self.n, self.dim)
                tmn, gnew, gnn = self.residual(Xn, L)
                if gnn < gn:
                    break
                step *= 0.5
                info["halvings"] += 1
            else:
                break
            X, tm, g, gn = Xn, tmn, gnew, gnn
            hist.append(gn)
            info["iterations"] = it + 1
            # Creeping (short steps that hardly reduce the force): no balanced state nearby.
            creep = creep + 1 if step < 1.0 / 64 else 0
            if creep >= 6:
                info["creeping"] = True
                break
        d, r, delta, du, d2u = tm
        fmean = float(np.abs(du).mean())
        floor64 = EPS * (float(L) * float(d2u.max()) + float(np.abs(du).max()))
        H = self.hessian(tm)
        lam = float(np.linalg.eigvalsh(H)[0]) if H.size else 0.0
        info.update(residual=gn, residual_f64_floors=gn / floor64 if floor64 > 0 else None,
                    residual_ratio=gn / fmean if fmean > 0 else None, lambda_min=lam, history=hist,
                    floor64=floor64)
        # Balanced: well below the f64 floor (what the longdouble solve is for), and stable.
        info["ok"] = bool(gn <= PRECISE * floor64 and lam > 0)
        return X, info

    def observe(self, X, L):
        d, r, delta, du, d2u = self.terms(X, L)
        out = dict(delta=delta)
        if len(self.wi):
            w = self.sep(X, L, self.wi, self.wj, self.wshift)
            out["gap"] = np.sqrt((w * w).sum(axis=1)) / self.wsig - LD(1)
        else:
            out["gap"] = np.zeros(0, LD)
        vol = L ** self.dim
        out["pressure"] = float((-du * r).sum() / (LD(self.dim) * vol))
        return out


def read_changes(path):
    header, changes = None, []
    try:
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _, ch, _, m in reader.iter_decoded_messages():
                if ch.topic == "/run/header":
                    header = m
                elif ch.topic == "/contacts/change":
                    changes.append(m)
    except Exception as e:  # noqa: BLE001 (any reader or decoder failure)
        raise Unreadable(f"{path}: {type(e).__name__}: {e}") from e
    if header is None:
        raise Unreadable(f"{path}: no /run/header message")
    return header, changes


class Tracker:
    """Solved states of one family, by t, and the event function g of the change on them."""

    def __init__(self, fam, kind, pair):
        self.fam, self.kind, self.pair = fam, kind, pair
        self.formed = kind == "formed"
        self.k = fam.wpairs.index(pair) if self.formed else fam.pairs.index(pair)
        self.states = {}  # t -> dict(X, info, obs, g)

    def g(self, obs):
        return obs["gap"][self.k] if self.formed else obs["delta"][self.k]

    def solve(self, t, start_t=None):
        """The balanced state at t, from the state at start_t scaled affinely (None: the
        recorded lower end). Not cached: the start decides the branch."""
        fam = self.fam
        t = float(t)
        if start_t is None:
            X, L_from = fam.X0, fam.L0
        else:
            X, L_from = self.states[start_t]["X"], fam.L(start_t)
        L = fam.L(t)
        X, info = fam.solve(X * (L / L_from), L)
        obs = fam.observe(X, L)
        e = dict(t=t, X=X, info=info, obs=obs, g=float(self.g(obs)))
        e["good"] = bool(info["ok"] and e["g"] > 0)
        self.states[t] = e
        return e


def ulps(phi):
    return float(np.spacing(phi))


def other_events(fam, tr, e):
    """Pairs other than the change's whose event function is <= 0 in state e."""
    out = []
    dl, gp = e["obs"]["delta"], e["obs"]["gap"]
    for q in np.flatnonzero(dl <= 0):
        if tr.formed or q != tr.k:
            out.append(dict(pair=list(fam.pairs[q]), kind="opened", value=float(dl[q])))
    for q in np.flatnonzero(gp <= 0):
        if not tr.formed or q != tr.k:
            out.append(dict(pair=list(fam.wpairs[q]), kind="formed", value=float(gp[q])))
    return out


def locate(tr, row, ulp_t):
    """The first t at which the family leaves the good states (balanced, g > 0): a root of
    g (continuous) or the family's end (no balanced state, or a jump of g). Fills row;
    returns (outcome, t_end, state below, state above) or (outcome, None, None, None)."""
    # A good state at or below phi_lower, from the recorded positions.
    e0 = tr.solve(0.0)
    t_lo, e_lo = 0.0, e0
    k = 0
    while not e_lo["good"]:
        t_lo = -ulp_t * 2.0**k
        if t_lo < -WIDE:
            return "no good state within 1e-6 below phi_lower", None, None, None
        e_lo = tr.solve(t_lo)
        k += 1
    row["t_lo_eps"] = t_lo / EPS
    # Continuation downwards over the local scan (the family below, and the slope of g).
    prev = t_lo
    below = [e_lo]
    for t in np.linspace(-LOCAL, LOCAL, NPTS)[::-1]:
        if t >= t_lo:
            continue
        e = tr.solve(t, prev)
        if not e["good"]:
            break
        below.append(e)
        prev = float(t)
    # Upwards over the local, then the wide scan, then galloping: the first state not good.
    grid = sorted({float(t) for t in np.concatenate([np.linspace(-LOCAL, LOCAL, NPTS),
                                                      np.linspace(-WIDE, WIDE, NPTS)]) if t > t_lo})
    t = grid[-1]
    while t < 1e-2:
        t *= 2
        grid.append(t)
    ta, tb, eb = t_lo, None, None
    above = []
    for t in grid:
        e = tr.solve(t, ta)
        if not e["good"]:
            tb, eb = t, e
            break
        above.append(e)
        ta = t
    good = sorted(below + above, key=lambda e: e["t"])
    row["scan_states"] = len(good)
    # The slope of g near the lower end, from the good states within the local scan.
    near = [e for e in good if abs(e["t"] - t_lo) <= LOCAL * 1.0001]
    if len(near) >= 2:
        row["slope"] = float(np.polyfit([e["t"] - t_lo for e in near], [e["g"] for e in near], 1)[0])
    if tb is None:
        return "no root and no end of the family up to 1e-2", None, None, None
    # Bisection, every trial from the good state below it; eb is the state that made tb bad.
    while tb - ta > ROOT_TOL:
        mid = 0.5 * (ta + tb)
        if not ta < mid < tb:
            break
        e = tr.solve(mid, ta)
        if e["good"]:
            ta = mid
        else:
            tb, eb = mid, e
    ea = tr.states[ta]
    slope = abs(row.get("slope") or 0.0)
    cont = 100 * max(slope, 1.0) * (tb - ta) + 1e-16  # |g| this small: at the root
    row["g_below"], row["g_above"] = ea["g"], eb["g"]
    row["lambda_min_below"] = ea["info"]["lambda_min"]
    row["above_ok"] = eb["info"]["ok"]
    if abs(ea["g"]) <= cont:
        if eb["info"]["ok"] and eb["g"] <= 0 and abs(eb["g"]) <= cont and eb["g"] != ea["g"]:
            return "root", float(ta - ea["g"] * (tb - ta) / (eb["g"] - ea["g"])), ea, eb
        return "root (no balanced state right above it)" if not eb["info"]["ok"] else "root", float(ta), ea, eb
    if not eb["info"]["ok"]:
        return "family ends (no balanced state above: fold)", float(tb), ea, eb
    return "family ends (g jumps: another branch above)", float(tb), ea, eb


def check_change(m, header, path, k_ulps):
    row = dict(file=path, change_index=int(m.change_index), cause=enum_name(m, "cause", "CHANGE_CAUSE_"),
               event_recorded=enum_name(m, "event", "CHANGE_EVENT_"), escaped=bool(m.escaped))
    lo, up = m.lower, m.upper
    dim = lo.dim or header.dim
    xl, s, net_l, rat_l = backbone(lo, header)
    if not net_l:
        row["skip"] = "lower end unjammed"
        return row
    _, _, net_u, rat_u = backbone(up, header)
    if not net_u:
        row["skip"] = "upper end unjammed"
        return row
    added, removed = sorted(net_u - net_l), sorted(net_l - net_u)
    rec_added = sorted(zip((int(a) for a in m.added_i), (int(b) for b in m.added_j)))
    rec_removed = sorted(zip((int(a) for a in m.removed_i), (int(b) for b in m.removed_j)))
    row["pairs_differ_recorded"] = bool(rec_added != added or rec_removed != removed)
    if len(added) + len(removed) == 0:
        row["skip"] = "no pair differs"
        return row
    if len(added) + len(removed) > 1:
        row["skip"] = "several pairs differ" if (rat_l == rat_u).all() else "rattlers change"
        row["n_differ"] = len(added) + len(removed)
        return row
    kind, pair = ("formed", added[0]) if added else ("opened", removed[0])
    row.update(kind=kind, pair=list(pair))
    if rat_l[pair[0]] or rat_l[pair[1]]:
        row["skip"] = "formed pair touches a lower-end rattler"
        return row

    L0, gamma, alpha = lo.box_len, lo.strain, header.alpha
    nonr = np.flatnonzero(~rat_l)
    # Non-network pairs among non-rattlers with a small gap (the formed pair among them).
    ii, jj = np.triu_indices(len(s), 1)
    keep = ~rat_l[ii] & ~rat_l[jj]
    ii, jj = ii[keep], jj[keep]
    d = sc.min_image(xl[ii] - xl[jj], L0, gamma)
    gap = np.sqrt((d * d).sum(axis=1)) / (0.5 * (s[ii] + s[jj])) - 1
    watch = [(int(a), int(b)) for a, b, g in zip(ii, jj, gap) if g < GAP_CUTOFF and (int(a), int(b)) not in net_l]
    if kind == "formed" and pair not in watch:
        watch.append(pair)
    fam = Family(xl, s, L0, gamma, alpha, net_l, rat_l, watch)
    tr = Tracker(fam, kind, pair)
    row.update(n_network=len(net_l), n_nonrattlers=int(len(nonr)), n_watched_gaps=len(watch))

    phi_l, phi_u = lo.phi, up.phi
    ulp_l, ulp_u = ulps(phi_l), ulps(phi_u)
    ulp_t = ulp_l / phi_l  # one ulp of phi_lower in t = ln(phi/phi_lower)
    # t of the upper end, from phi (the exact difference of two f64, Sterbenz) and from L.
    t_u = float(np.log1p(LD(phi_u - phi_l) / LD(phi_l)))
    t_u_L = float(-LD(dim) * np.log(LD(up.box_len) / LD(L0)))
    row.update(phi_lower=phi_l, phi_upper=phi_u, bracket_ulps=(phi_u - phi_l) / ulp_l,
               bracket_phi_vs_L_ulps=(t_u - t_u_L) * phi_u / ulp_u)

    # The recorded lower end itself: its event function and net forces on N (longdouble).
    g_rec = float(tr.g(fam.observe(fam.X0, fam.L0)))
    tm = fam.terms(fam.X0, fam.L0)
    F = np.asarray(fam.gradient(fam.X0, fam.L0, tm)[nonr], float)
    du, d2u = np.abs(np.asarray(tm[3], float)), np.asarray(tm[4], float)
    row["g_recorded"] = g_rec
    row["lower_recorded_balance_units"] = float(np.sqrt((F**2).sum(axis=1)).max() / (EPS * (L0 * d2u.max() + du.max())))
    row["lower_recorded_units"] = lo.max_force_ratio / lo.force_floor_ratio if lo.force_floor_ratio > 0 else None
    row["pressure_lower_recorded"] = lo.pressure

    outcome, tend, ea, eb = locate(tr, row, ulp_t)
    e0 = tr.states[0.0]
    row.update(outcome=outcome, lower_polished_ok=e0["info"]["ok"], lower_lambda_min=e0["info"]["lambda_min"],
               lower_residual_f64_floors=e0["info"]["residual_f64_floors"])
    slope = row.get("slope")
    sig_pair = float(0.5 * (s[pair[0]] + s[pair[1]]))
    if e0["info"]["ok"]:
        row["g_polished"] = e0["g"]
        row["pressure_lower_indep"] = e0["obs"]["pressure"]
        if slope:
            row["polish_shift_ulps"] = -(e0["g"] - g_rec) / slope / ulp_t
    if slope:
        row["resolution_ulps"] = EPS * L0 / (sig_pair * abs(slope)) / ulp_t
    if tend is None:
        row["agree"] = False
        return row
    phi_star = LD(phi_l) * np.exp(LD(tend))
    row["phi_star_indep"] = float(phi_star)
    row["t_star_eps"] = tend / EPS  # (phi* - phi_l)/phi_l in units of eps_mach
    row["from_lower_ulps"] = tend / ulp_t
    row["from_upper_ulps"] = (tend - t_u) * phi_u / ulp_u
    if row["from_lower_ulps"] < 0:
        outside = row["from_lower_ulps"]
    elif row["from_upper_ulps"] > 0:
        outside = row["from_upper_ulps"]
    else:
        outside = 0.0
    row["outside_ulps"] = float(outside)
    row["agree"] = bool(-k_ulps <= row["from_lower_ulps"] and row["from_upper_ulps"] <= k_ulps)
    # Explained by the recorded lower end's own precision: for a root, within k ulps plus the
    # coordinate resolution plus the polish shift (the root of g on the recorded state, not
    # the exact one, lies in the bracket); for the family's end, when no exact balanced state
    # exists at phi_lower but the best state there is within 4 f64 floors (what the
    # simulator accepts as balanced).
    if outcome.startswith("root"):
        res = (row.get("resolution_ulps") or 0.0) + abs(row.get("polish_shift_ulps") or 0.0)
        row["explained"] = bool(abs(outside) <= k_ulps + res)
    else:
        best = e0["info"]["residual_f64_floors"]
        row["explained"] = bool(outside == 0 or (not e0["info"]["ok"] and outside < 0 and best <= 4))

    # The state at the change: pressure, and whether another pair's event came first.
    row["pressure_star_indep"] = ea["obs"]["pressure"]
    row["pressure_star_recorded"] = m.pressure_star
    row["pressure_star_rel_diff"] = (ea["obs"]["pressure"] - m.pressure_star) / m.pressure_star if m.pressure_star else None
    row["earlier_events"] = other_events(fam, tr, ea)
    row["other_events_at_lower"] = other_events(fam, tr, tr.states[0.0]) if e0["info"]["ok"] else None
    if row["earlier_events"]:
        row["agree"] = False
        row["explained"] = False
    return row


def summarize(rows):
    checked = [r for r in rows if "skip" not in r]
    skips = {}
    for r in rows:
        if "skip" in r:
            skips[r["skip"]] = skips.get(r["skip"], 0) + 1
    located = [r for r in checked if r.get("bracket_ulps") is not None and r["bracket_ulps"] <= LOCATED_ULPS]

    def mx(key, among=checked):
        v = [abs(r[key]) for r in among if r.get(key) is not None and math.isfinite(r[key])]
        return max(v, default=None)

    bad = [r for r in checked if not r.get("agree")]
    return dict(
        changes=len(rows), checked=len(checked), agree=len(checked) - len(bad), disagree=len(bad),
        disagree_explained=sum(bool(r.get("explained")) for r in bad),
        disagree_unexplained=sum(not r.get("explained") for r in bad),
        skipped=skips,
        outcomes={o: sum(r.get("outcome") == o for r in checked) for o in sorted({r.get("outcome") for r in checked})},
        located=len(located), wide_brackets=len(checked) - len(located),
        max_outside_ulps=mx("outside_ulps"),
        max_outside_ulps_unexplained=mx("outside_ulps", [r for r in bad if not r.get("explained")]),
        max_abs_t_star_eps_located=mx("t_star_eps", located),
        max_resolution_ulps=mx("resolution_ulps"),
        max_polish_shift_ulps=mx("polish_shift_ulps"),
        max_pressure_star_rel_diff_located=mx("pressure_star_rel_diff", located),
        pairs_differ_from_recorded_lists=sum(bool(r.get("pairs_differ_recorded")) for r in rows),
    )


def fmt(v, spec=".3g"):
    return "-" if v is None else format(v, spec)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("files", nargs="+", metavar="RUN.mcap")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--k", type=float, default=K_ULPS, help="tolerance beyond the bracket, ulps of phi (8)")
    ap.add_argument("--accept-explained", action="store_true",
                    help="exit 0 when every disagreement is explained by the recorded lower end's precision")
    args = ap.parse_args()

    per_file, all_rows = {}, []
    for path in args.files:
        try:
            header, changes = read_changes(path)
        except Unreadable as e:
            print(f"event-check: {e}", file=sys.stderr)
            sys.exit(2)
        rows = [check_change(m, header, path, args.k) for m in changes]
        per_file[path] = dict(run_id=header.run_id, dim=header.dim, n=header.n, alpha=header.alpha,
                              seed=header.seed, **summarize(rows))
        all_rows += rows
    total = summarize(all_rows)
    bad = [r for r in all_rows if "skip" not in r and not r.get("agree")]
    failing = [r for r in bad if not (args.accept_explained and r.get("explained"))]
    code = 1 if failing else 0

    if args.json:
        json.dump(dict(k_ulps=args.k, longdouble_eps=EPS_LD, files=per_file, total=total, changes=all_rows,
                       disagreements=bad), sys.stdout, indent=1, default=float)
        print()
        sys.exit(code)

    def block(name, s):
        print(name)
        sk = ", ".join(f"{k}: {v}" for k, v in sorted(s["skipped"].items())) or "none"
        print(f"  changes {s['changes']}  checked {s['checked']} (located to <= {LOCATED_ULPS:g} ulps: {s['located']})"
              f"  agree {s['agree']}  disagree {s['disagree']} (explained by the lower end's precision: "
              f"{s['disagree_explained']})  skipped: {sk}")
        print(f"  outcomes: " + ", ".join(f"{k} {v}" for k, v in s["outcomes"].items()))
        print(f"  outside the bracket: max {fmt(s['max_outside_ulps'])} ulps (unexplained: "
              f"{fmt(s['max_outside_ulps_unexplained'])}); located: |phi*-phi_lower|/phi_lower <= "
              f"{fmt(s['max_abs_t_star_eps_located'])} eps, |P(phi*)/P* - 1| <= "
              f"{fmt(s['max_pressure_star_rel_diff_located'])}; resolution <= {fmt(s['max_resolution_ulps'])} ulps, "
              f"|polish shift| <= {fmt(s['max_polish_shift_ulps'])} ulps")
        if s["pairs_differ_from_recorded_lists"]:
            print(f"  changes whose recomputed pair difference is not the recorded added/removed lists: "
                  f"{s['pairs_differ_from_recorded_lists']}")

    for path, s in per_file.items():
        block(f"{path}  [{s['run_id']}: d={s['dim']} N={s['n']} alpha={s['alpha']:g} seed={s['seed']}]", s)
    if len(per_file) > 1:
        block("TOTAL", total)
    print(f"\nchecked changes (k = {args.k:g}; in ulps of phi; t* = (phi*-phi_lower)/phi_lower in eps; res: the "
          f"coordinate resolution; polish: the shift of the root by balancing the recorded lower end exactly):")
    print(f"  {'file':<22} {'chg':>4} {'kind':<6} {'pair':<9} {'cause':<18} {'bracket':>8} {'t*_eps':>10} "
          f"{'from_lo':>8} {'from_up':>8} {'outside':>8} {'res':>7} {'polish':>8} {'P_rel':>9}  agree")
    for r in all_rows:
        if "skip" in r:
            continue
        verdict = "yes" if r.get("agree") else ("no (explained)" if r.get("explained") else "NO")
        print(f"  {Path(r['file']).name:<22} {r['change_index']:>4} {r['kind']:<6} {str(tuple(r['pair'])):<9} "
              f"{r['cause']:<18} {fmt(r.get('bracket_ulps'), '8.3g')} {fmt(r.get('t_star_eps'), '10.3f')} "
              f"{fmt(r.get('from_lower_ulps'), '8.2f')} {fmt(r.get('from_upper_ulps'), '8.2f')} "
              f"{fmt(r.get('outside_ulps'), '8.2f')} {fmt(r.get('resolution_ulps'), '7.2f')} "
              f"{fmt(r.get('polish_shift_ulps'), '8.2f')} {fmt(r.get('pressure_star_rel_diff'), '9.1e')}  {verdict}"
              + ("" if r.get("outcome") == "root" else f"  [{r.get('outcome')}]"))
    print(f"\ndisagreements ({len(bad)}):")
    for r in bad:
        extra = ""
        if r.get("earlier_events"):
            extra += f"; other events at or before it: {r['earlier_events']}"
        if not r.get("outcome", "").startswith("root") and r.get("lower_residual_f64_floors") is not None:
            extra += (f"; best state on N at phi_lower: {r['lower_residual_f64_floors']:.3g} f64 floors, "
                      f"lambda_min {r['lower_lambda_min']:.3g}")
        print(f"  {r['file']}: change {r['change_index']} {r['kind']} {tuple(r['pair'])} (cause {r['cause']}): "
              f"{r.get('outcome')} at phi* {fmt(r.get('phi_star_indep'), '.17g')}, bracket "
              f"[{r['phi_lower']!r}, {r['phi_upper']!r}] ({fmt(r.get('bracket_ulps'), '.3g')} ulps): "
              f"{fmt(r.get('outside_ulps'), '.2f')} ulps outside (t* {fmt(r.get('t_star_eps'), '.3f')} eps); "
              f"resolution {fmt(r.get('resolution_ulps'), '.2f')} ulps, polish shift "
              f"{fmt(r.get('polish_shift_ulps'), '.2f')} ulps; "
              f"{'explained' if r.get('explained') else 'NOT explained'}{extra}")
    sys.exit(code)


if __name__ == "__main__":
    main()
