#!/usr/bin/env python3
"""Independent reference implementation of EAIS (shared/specs/eais.md), written from the spec.

Usage: python3 eais_ref.py EPISODES.json [> MANIFEST.json]

Input:  {"episodes": [{"episode": id, "scene": [[...] per frame],
          "robots": [{"base": [[x, y, z, yaw] ...], "body": [[29] ...],
                      "hands": [[14] ...], "contact": [0/1 ...]}]}]}
        (yaw raw; it is unwrapped over the episode here, spec section 1).
Output: the spec section 11 manifest JSON on stdout.

Interpretations where the spec is silent are marked "INTERPRETATION" and match the ones
documented in the Rust crate mate-eais.
"""

import json
import math
import sys

import numpy as np

H = 40
HE = 20
PERSIST = 3
REFRACTORY = 25
ROBOT_ON = 0.40
SCENE_ON = 0.45
EPS = {"base": 0.015, "body": 0.040, "hands": 0.010, "scene": 0.010}
GROUPS = ["base", "body", "hands", "scene"]
ROBOT_GROUPS = ["base", "body", "hands"]
PRIORITY = {"acquisition": 5, "release": 4, "scene_onset": 3, "robot_onset": 2, "group_change": 1}
CAP = 8

PARAMS = {
    "H": H, "He": HE, "frame_rate_hz": 50.0, "displacement_lag": 5, "scale_percentile": 90.0,
    "robot_onset_threshold": ROBOT_ON, "scene_onset_threshold": SCENE_ON,
    "persistence": PERSIST, "refractory": REFRACTORY, "merge_window": 3, "suppress_window": 10,
    "coord_percentile_low": 5.0, "coord_percentile_high": 95.0,
    "eps_base": 0.015, "eps_body": 0.040, "eps_hands": 0.010, "eps_scene": 0.010,
}


# ---------------------------------------------------------------- section 1 and 2: signals, activity

def rms_rows(diff):
    """rms over the variables (axis 1) of a frames x variables array; 0 without variables."""
    if diff.shape[1] == 0:
        return np.zeros(diff.shape[0])
    return np.sqrt(np.mean(diff ** 2, axis=1))


def step_velocity(x):
    T = x.shape[0]
    if T < 2:
        return np.zeros(T)
    v = rms_rows(x[1:] - x[:-1])
    return np.append(v, v[-1])


def short_displacement(x):
    T = x.shape[0]
    ahead = np.minimum(np.arange(T) + 5, T - 1)
    return rms_rows(x[ahead] - x)


def load(path):
    with open(path) as f:
        doc = json.load(f)
    episodes = []
    for e in doc["episodes"]:
        robots = []
        for r in e["robots"]:
            base = np.array(r["base"], dtype=float).reshape(-1, 4)
            base[:, 3] = np.unwrap(base[:, 3])
            robots.append({
                "base": base,
                "body": np.array(r["body"], dtype=float).reshape(-1, 29),
                "hands": np.array(r["hands"], dtype=float).reshape(-1, 14),
                "contact": np.array(r["contact"], dtype=int),
            })
        T = robots[0]["base"].shape[0] if robots else len(e["scene"])
        scene = np.array(e["scene"], dtype=float)
        if scene.size == 0:
            scene = np.zeros((T, 0))
        episodes.append({"id": e["episode"], "T": T, "scene": scene, "robots": robots})
    return episodes


def dataset_scales(episodes):
    """Sv_g, Sd_g: 90th percentile of the strictly positive values (section 2)."""
    pools_v = {g: [] for g in GROUPS}
    pools_d = {g: [] for g in GROUPS}
    for ep in episodes:
        sources = [(g, r[g]) for r in ep["robots"] for g in ROBOT_GROUPS]
        sources.append(("scene", ep["scene"]))
        for g, x in sources:
            v = step_velocity(x)
            d = short_displacement(x)
            pools_v[g].append(v[v > 0])
            pools_d[g].append(d[d > 0])
    sv, sd = {}, {}
    for g in GROUPS:
        for pools, out in ((pools_v, sv), (pools_d, sd)):
            vals = np.concatenate(pools[g]) if pools[g] else np.zeros(0)
            out[g] = float(np.percentile(vals, 90)) if vals.size else 1.0
    return sv, sd


def evidence(x, g, sv, sd):
    return np.maximum(step_velocity(x) / sv[g], short_displacement(x) / sd[g])


# ---------------------------------------------------------------- section 3: events

def contact_events(raw):
    T = len(raw)
    c = np.zeros(T, dtype=int)
    c[0] = raw[0]
    for t in range(1, T):
        new = raw[t]
        if new != c[t - 1] and all(raw[k] == new for k in range(t, min(t + 2, T - 1) + 1)):
            c[t] = new
        else:
            c[t] = c[t - 1]
    out = []
    for t in range(1, T):
        if c[t - 1] == 0 and c[t] == 1:
            out.append((t, "acquisition"))
        elif c[t - 1] == 1 and c[t] == 0:
            out.append((t, "release"))
    return out


def onset_events(x, thr, kind):
    T = len(x)
    out = []
    last = None
    for t in range(1, T - 2):
        if x[t - 1] < thr and x[t] >= thr and x[t + 1] >= thr and x[t + 2] >= thr:
            if last is None or t - last >= REFRACTORY:
                out.append((t, kind))
                last = t
    return out


def group_change_events(a, dom):
    # INTERPRETATION: a >= 0.40 and dom constant, both on every frame of t..t+2 (inside the
    # episode); compared with dom at the latest earlier frame with a >= 0.40.
    T = len(a)
    out = []
    last = None
    prev_active = None
    for t in range(T):
        if t + 2 <= T - 1 and prev_active is not None:
            ok = all(a[k] >= ROBOT_ON for k in (t, t + 1, t + 2))
            ok = ok and dom[t] == dom[t + 1] == dom[t + 2] and dom[t] != dom[prev_active]
            if ok and (last is None or t - last >= REFRACTORY):
                out.append((t, "group_change"))
                last = t
        if a[t] >= ROBOT_ON:
            prev_active = t
    return out


def merge(events):
    events = sorted(events, key=lambda e: e[0])
    clusters = []
    for e in events:
        if clusters and e[0] <= clusters[-1][0][0] + 3:
            clusters[-1].append(e)
        else:
            clusters.append([e])
    merged = []
    for cl in clusters:
        best = cl[0]
        for e in cl[1:]:
            if PRIORITY[e[1]] > PRIORITY[best[1]] or (
                PRIORITY[e[1]] == PRIORITY[best[1]] and e[0] < best[0]
            ):
                best = e
        merged.append(best)
    kept = []
    for e in merged:
        if any(1 <= f[0] - e[0] <= 10 and PRIORITY[f[1]] > PRIORITY[e[1]] for f in merged):
            continue
        kept.append(e)
    return kept


# ---------------------------------------------------------------- sections 4-9: scoring

def coord_scale(x, eps):
    if x.shape[1] == 0:
        return np.zeros(0)
    return np.maximum(np.percentile(x, 95, axis=0) - np.percentile(x, 5, axis=0), eps)


def dist(x, c, a, b):
    if x.shape[1] == 0:
        return 0.0
    z = (x[a] - x[b]) / c
    return float(np.sqrt(np.mean(z ** 2)))


def prefix_max_delta(x, N):
    """Delta_g(t) for t = 0..N-1 (section 5)."""
    if x.shape[1] == 0 or N == 0:
        return np.zeros(N)
    best = np.zeros(N)
    for h in range(1, HE + 1):
        best = np.maximum(best, rms_rows(x[h:h + N] - x[:N]))
    return best


def longest_run(mask):
    best = cur = 0
    for m in mask:
        cur = cur + 1 if m else 0
        best = max(best, cur)
    return best


def clip(x, lo, hi):
    return min(max(x, lo), hi)


def score_robot(T, xs, cs, a, events):
    N = T - H + 1 if T >= H else 0
    delta = {g: prefix_max_delta(xs[g], N) for g in GROUPS}
    cands = []
    for t in range(N):
        # section 6 target
        tau = None
        for fr, _ in events:
            if fr >= t + 5:
                tau = fr
                break
        if tau is None:
            tau = t + 80
        tau = min(tau, t + 100, T - 1)
        gam = [dist(xs[g], cs[g], tau, t) for g in GROUPS]
        thr = max(0.25, 0.30 * max(gam))
        act = [k for k in range(4) if gam[k] >= thr]
        if not act:
            act = [int(np.argmax(gam))]
        ell = []
        for b in range(5):
            vals = [dist(xs[GROUPS[k]], cs[GROUPS[k]], t + 5 * b, tau) for k in act]
            ell.append(sum(vals) / len(vals))
        eta = max(0.01, 0.02 * ell[0])
        q = sum(1 for b in range(1, 5) if ell[b - 1] - ell[b] > -eta) / 4
        n = clip((ell[0] - ell[4]) / max(ell[0], 1e-6), -2, 2)
        L = longest_run(a[t:t + HE] < 0.22)
        R = bool(np.any(a[t:t + 4] >= 0.25))
        A = any(delta[g][t] >= EPS[g] for g in GROUPS)
        s = 0.45 * clip((q - 0.5) / 0.5, 0, 1) + 0.40 * clip(n / 0.35, 0, 1) \
            + 0.15 * clip(1 - L / 8, 0, 1)
        cont = q >= 0.75 and n >= 0.08 and L <= 5 and R and A
        b_cont = 0.20 + 0.80 * s if cont else 0.0
        # section 7
        aligned = None
        for idx, (fr, kind) in enumerate(events):
            if t + 4 <= fr <= t + 16:
                if aligned is None or PRIORITY[kind] > PRIORITY[events[aligned][1]]:
                    aligned = idx
        generic = q >= 0.75 and n >= 0.04 and L <= 5 and R and A
        b_trans = 0.0
        akind = events[aligned][1] if aligned is not None else None
        if akind in ("acquisition", "release"):
            if generic or delta["hands"][t] >= 0.010 or delta["scene"][t] >= 0.010:
                b_trans = 0.95 + 0.05 * s
        elif akind is not None and generic:
            b_trans = 0.85 + 0.15 * s
        # section 8
        high = a[t + 1:t + HE] >= 0.25
        U = a[t] < 0.22 and longest_run(high) >= 5 and b_cont == 0 and b_trans == 0
        # section 9
        w_prog = max(b_cont, b_trans, 0.06 if U else 0.0)
        lead = b_cont > 0 and any(
            kind == "acquisition" and t + 16 < fr <= t + H - 1 for fr, kind in events
        )
        qual = akind if b_trans > 0 else None
        if qual == "acquisition":
            w_int, cat = 8.0, "acquisition"
        elif qual == "release":
            w_int, cat = 6.0, "release"
        elif lead:
            w_int, cat = 3.0, "lead"
        elif qual is not None:
            w_int, cat = 1.25, "transition"
        else:
            w_int, cat = 1.0, ("progress" if b_cont > 0 else "resume")
        w = w_prog * w_int
        if w > 0:
            cover = aligned if qual in ("acquisition", "release") else None
            cands.append({"t": t, "w": w, "cat": cat, "U": bool(U), "cover": cover})
    return N, cands


# ---------------------------------------------------------------- section 10: plan

def allocate(B, u):
    n = len(u)
    m = np.zeros(n, dtype=int)
    if B == 0 or n == 0:
        return m
    u = np.asarray(u, dtype=float)
    r = B * u / u.sum()
    capped = np.zeros(n, dtype=bool)
    while True:
        over = (~capped) & (r > CAP)
        if not over.any():
            break
        excess = float((r[over] - CAP).sum())
        r[over] = CAP
        capped |= over
        if capped.all():
            break
        free = ~capped
        r[free] = r[free] + excess * u[free] / u[free].sum()
    m = np.minimum(np.floor(r).astype(int), CAP)
    frac = r - np.floor(r)
    rest = B - int(m.sum())
    if rest > 0:
        order = sorted((i for i in range(n) if m[i] < CAP), key=lambda i: (-frac[i], i))
        for i in order[:rest]:
            m[i] += 1
    elif rest < 0:
        order = sorted((i for i in range(n) if m[i] > 0), key=lambda i: (frac[i], -i))
        for i in order[:-rest]:
            m[i] -= 1
    return m


def ess(N, m):
    s = int(sum(m))
    s2 = int(sum(int(x) * int(x) for x in m))
    if s == 0 or N == 0:
        return 0.0
    return (s * s) / (N * s2)


def plan(N, cands):
    K = len(cands)
    M = min(N, 8 * K)
    res = [i for i in range(K) if cands[i]["U"]]
    main = [i for i in range(K) if not cands[i]["U"]]
    if not main:
        Mm, Mr = 0, min(M, 8 * len(res))
    else:
        Mr = min(int(round(0.0075 * M)), math.floor(0.01 * M), 8 * len(res))
        Mm = M - Mr
    m = np.zeros(K, dtype=int)
    m[res] = allocate(Mr, [1.0] * len(res)) if res else []
    alpha = 0.0
    for k in range(21):
        alpha = round(1 - 0.05 * k, 2)
        u = [cands[i]["w"] ** alpha for i in main]
        if main:
            m[main] = allocate(Mm, u)
        if ess(N, m) >= 0.20:
            break
    # coverage
    protected = set()
    covers = sorted({c["cover"] for c in cands if c["cover"] is not None})
    for ev in covers:
        members = [i for i in range(K) if cands[i]["cover"] == ev]
        if all(m[i] == 0 for i in members):
            best = max(members, key=lambda i: (cands[i]["w"], -cands[i]["t"]))
            donors = [i for i in range(K) if i not in protected and m[i] > 0]
            if donors:
                d = max(donors, key=lambda i: (m[i], cands[i]["t"]))
                m[d] -= 1
                m[best] = 1
                protected.add(best)
    return M, alpha, ess(N, m), m


# ---------------------------------------------------------------- driver

def main():
    episodes = load(sys.argv[1])
    sv, sd = dataset_scales(episodes)
    entries = []
    for ep in episodes:
        T = ep["T"]
        scene = ep["scene"]
        s_act = evidence(scene, "scene", sv, sd)
        for i, r in enumerate(ep["robots"]):
            e = [evidence(r[g], g, sv, sd) for g in ROBOT_GROUPS]
            stack = np.vstack(e)
            a = stack.max(axis=0)
            dom = stack.argmax(axis=0)
            events = contact_events(r["contact"]) + onset_events(s_act, SCENE_ON, "scene_onset") \
                + onset_events(a, ROBOT_ON, "robot_onset") + group_change_events(a, dom)
            events = merge(events)
            xs = {"base": r["base"], "body": r["body"], "hands": r["hands"], "scene": scene}
            cs = {g: coord_scale(xs[g], EPS[g]) for g in GROUPS}
            N, cands = score_robot(T, xs, cs, a, events)
            M, alpha, ess_f, m = plan(N, cands)
            entries.append({
                "episode": ep["id"], "robot": i, "frames": T, "eligible": N,
                "positive": len(cands), "draws": M, "alpha": alpha, "ess_fraction": ess_f,
                "events": [[fr, kind] for fr, kind in events],
                "windows": [[c["t"], int(mm), c["w"], c["cat"]] for c, mm in zip(cands, m)],
            })
    doc = {
        "version": 1,
        "params": PARAMS,
        "scales": {"velocity": sv, "displacement": sd},
        "episodes": entries,
    }
    json.dump(doc, sys.stdout)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
