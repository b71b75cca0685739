#!/usr/bin/env python3
"""Twin study on ADAN56 (Boileau et al. 2015, openBF's input; #17): 41 parameters (the distal
resistance R2 of all 31 Windkessel outlets and the scalar stiffness `beta` of 10 untapered
vessels) from flow at 6 "4D-flow planes", one pressure trace (right radial) and cuff systolic /
diastolic pressure (left brachial), noise-free and with 1 % and 3 % noise; the standard errors
of `tg1d.identifiability` against the spread over seeds; tg1d.estimate against
scipy.optimize.minimize(method="L-BFGS-B") fed with tg1d's gradient.

The model (docs/twin-adan56.md): ADAN56 as `tg1d.load_openbf` reads it, on a coarser mesh
(elements of about H = 0.5 cm, at least 2 per vessel, the fields A0 and beta0 interpolated) and
dt = 1e-4 s (10 000 steps per cycle, CFL below 0.6 of the limit at the truth). The data are one
cycle of the truth's periodic state.

Evaluation mode ("periodic restart", docs/twin-adan56.md): the misfit of a parameter point is
that of ONE cycle started from a fixed state U_k, the periodic state of the current outer
estimate theta_k (Problem.periodic from the previous U_{k-1}); tg1d.estimate (or scipy) minimizes
that one-cycle misfit, then U_{k+1} = periodic state at the new estimate, and again, until the
estimate stops moving. At the fixed point theta* the initial state is the periodic state of
theta* itself.

Usage:
    python scripts/twin_adan56.py [--parts free,scipy,ident,noise,line,oracle,report]
                                  [--seeds 3] [--levels 0.01,0.03] [--budget 600]
                                  [--noise-budget 300] [--out docs/figures]

Parts: free (noise-free, tg1d.estimate), scipy (the same with scipy's L-BFGS-B and tg1d's
gradient), ident (standard errors at the truth), noise (fits at each level and seed, from the
truth), line (the periodic misfit along the start-truth segment), oracle (a diagnostic: one
search from the truth's periodic state, no restarts), periodic (one tg1d.estimate call with
periodic=True: every run from the periodic state of its own parameters, the gradient through
it), periodic_noise (the same from the truth with noisy data, per level and seed), report
(print the tables of the JSON).

Writes OUT/twin_adan56.json (merged with an existing one, part by part) and OUT/twin_adan56.png;
docs/twin-adan56.md reports a run.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

import tg1d

DATA = "/work/shared/reference-data/boileau2015_adan56_openBF/adan56.yaml"
H = 0.5          # target element size (cm)
DT = 1e-4        # time step (s)
EVERY = 50       # data every 50 steps = 5 ms (200 frames per cycle)
TOL = 1e-3       # periodic state: max |P_k - P_k-1| below 1e-3 mmHg (docs/model.md section 9)
# 4D-flow planes (flow at the vessel's middle node): ascending aorta, descending thoracic aorta,
# infrarenal abdominal aorta, right common carotid, right renal, right external iliac
FLOW_SITES = ["aortic_arch_I", "thoracic_aorta_V", "abdominal_aorta_V", "common_carotid_R",
              "renal_R", "external_iliac_R"]
PRESSURE_SITE = "radial_R"     # tonometry trace
CUFF_SITE = "brachial_L"       # cuff systolic / diastolic
# untapered vessels (A0 and beta0 constant in the file): a `beta` vessel (beta0 = 2 rho A0 beta,
# docs/model.md section 6) is then exactly the vessel of the file, with one stiffness parameter
STIFF = ["internal_carotid_R", "external_carotid_R", "vertebral_R", "radial_R",
         "superior_mesenteric", "renal_R", "common_hepatic", "internal_iliac_R",
         "profunda_femoris_R", "posterior_tibial_R"]
START_RANGE = (0.7, 1.4)       # start = truth x uniform factors in this range (seed 0)
BOUNDS = (0.4, 2.5)            # bounds = truth x these
MAX_OUTER = 15
SHORT_ITER = 20    # inner iterations per pass while the estimate still moves by > 1e-3 in a pass
MAX_ITER = 300     # then: the inner search runs to its own convergence
GN_ITER = 1        # Gauss-Newton iterations per pass (--parts gn)


def log(*a):
    print(*a, file=sys.stderr, flush=True)


def build(h=H, dt=DT):
    """ADAN56 on elements of about `h` cm (at least 2 per vessel, A0 and beta0 interpolated
    linearly onto the new nodes), the STIFF vessels built from `beta`; one cycle, from rest."""
    base = tg1d.load_openbf(DATA, n_cycles=1)
    net = base.network
    period = base.t_end
    n = int(round(period / dt))
    vessels = {}
    for name in net.names:
        v = net.vessels[name]
        ne = max(2, int(round(v.length / h)))
        z = np.linspace(v.z[0], v.z[-1], ne + 1)
        a0 = np.interp(z, v.z, v.area0)
        kw = dict(nodes=z, area0=a0, alpha=v.alpha, friction=v.friction, density=v.density,
                  external_pressure=v.external_pressure)
        if name in STIFF:
            b = v.beta0 / (2.0 * v.density * v.area0)
            assert np.ptp(b) <= 1e-12 * b.mean() and v.beta1 == 0.5, name
            vessels[name] = tg1d.Vessel(beta=float(b.mean()), **kw)
        else:
            vessels[name] = tg1d.Vessel(beta0=np.interp(z, v.z, v.beta0), beta1=v.beta1, **kw)
    cnet = tg1d.Network(vessels=vessels, junctions=net.junctions, inlets=net.inlets,
                        outlets=net.outlets)
    return tg1d.Problem(cnet, dt=period / n, n_steps=n)


def param_names(problem):
    net = problem.network
    wk = [n for n in net.names if isinstance(net.outlets.get(n), tg1d.Windkessel)]
    return [f"{n}.r2" for n in wk] + [f"{n}.beta" for n in STIFF]


def values(problem, names):
    return np.array([float(problem.get_param(n)) for n in names])


def one_cycle(problem, theta, names, initial):
    """One cycle of the network at parameters `theta` from `initial`."""
    p = problem.with_params(**dict(zip(names, theta)))
    return tg1d.Problem(p.network, dt=problem.dt, n_steps=problem.n_steps, initial=initial)


def periodic_state(problem, theta, names, initial=None, tol=TOL):
    """The periodic state at `theta` (Problem.periodic from `initial`; None: rest)."""
    p = one_cycle(problem, theta, names, initial)
    t0 = time.perf_counter()
    res = p.periodic(tol_mmhg=tol, max_cycles=80, require_converged=True)
    return res.initial, int(res.cycles), time.perf_counter() - t0


def mid(v):
    return v.z.size // 2


def soft_cuff(problem, vessel, z, window=None):
    """The model's soft systolic / diastolic values (docs/model.md section 5.1) at `z` over
    `window` (None: the whole run), read from the misfit of a cuff datum of 1 with weight 1:
    J = (f - 1)^2 / 2, f > 1 (Python has no view of the clinical model values)."""
    T = problem.n_steps * problem.dt
    window = (0.0, T) if window is None else window
    out = []
    for kind in ("systolic", "diastolic"):
        kw = {"systolic": float("nan"), "diastolic": float("nan")}
        kw[kind] = 1.0
        kw[f"weight_{kind}"] = 1.0
        c = tg1d.CuffPressure(z=z, t_window=window, vessel=vessel, **kw)
        out.append(1.0 + math.sqrt(2.0 * problem.misfit([c]).J))
    return out


def make_data(twin, level=0.0, seed=0, skip=0):
    """Flow at the FLOW_SITES' middle nodes, pressure at PRESSURE_SITE's, every EVERY steps of
    the cycle (step 0 left out: the initial state is not a parameter), cuff values at
    CUFF_SITE's middle node over the cycle. Gaussian noise of `level` times each signal's range
    (the cuff: times the site's pulse pressure); weight 1 / that range, so every datum has
    w * sigma = level (the misfit is the negative log-likelihood times level^2). `skip`: the
    run has that many cycles before the one the data cover (the data of its last cycle)."""
    sim = twin.simulate(every=EVERY)
    period = twin.n_steps * twin.dt / (skip + 1)
    k0 = int(round(skip * period / (EVERY * twin.dt)))
    sl = slice(k0 + 1, None)
    t = sim.t[sl]
    rng = np.random.default_rng(seed)
    obs, scales = [], {}
    for name in FLOW_SITES:
        v = sim[name]
        i = mid(v)
        q = v.flux[sl, i]
        r = float(np.ptp(q))
        scales[f"{name}.flux"] = r
        qd = q + level * r * rng.standard_normal(q.size)
        obs.append(tg1d.Observations(z=[v.z[i]], t=t, flux=qd[:, None], weight_flux=1.0 / r,
                                     vessel=name))
    v = sim[PRESSURE_SITE]
    i = mid(v)
    p = v.pressure[sl, i]
    r = float(np.ptp(p))
    scales[f"{PRESSURE_SITE}.pressure"] = r
    pd = p + level * r * rng.standard_normal(p.size)
    obs.append(tg1d.Observations(z=[v.z[i]], t=t, pressure=pd[:, None], weight_pressure=1.0 / r,
                                 vessel=PRESSURE_SITE))
    waveforms = list(obs)
    v = sim[CUFF_SITE]
    zc = float(v.z[mid(v)])
    window = (skip * period, (skip + 1) * period)
    sys_, dia = soft_cuff(twin, CUFF_SITE, zc, window)
    pp = sys_ - dia
    scales["cuff_pulse_pressure"] = pp
    e = level * pp * rng.standard_normal(2)
    obs.append(tg1d.CuffPressure(z=zc, t_window=window, systolic=sys_ + e[0],
                                 diastolic=dia + e[1], weight_systolic=1.0 / pp,
                                 weight_diastolic=1.0 / pp, vessel=CUFF_SITE))
    return obs, waveforms, scales


class Scipy:
    """The one-cycle misfit in tg1d.estimate's scaled variables y = (theta - lo) / (hi - lo),
    divided by its value at the start (docs/model.md section 6; optim/estimate.rs `estimate`),
    for scipy.optimize.minimize(jac=True, method="L-BFGS-B")."""

    def __init__(self, problem, obs, names, lo, hi, theta0):
        self.p, self.obs, self.names, self.lo, self.hi = problem, obs, names, lo, hi
        self.nfev = 0
        self.scale = 1.0
        j0, _ = self.raw(theta0)
        self.scale = j0 if j0 > 0 else 1.0

    def raw(self, theta):
        q = self.p.with_params(**dict(zip(self.names, theta)))
        J, g = q.gradient(self.obs, wrt=self.names)
        self.nfev += 1
        return J, np.array([float(g[n]) for n in self.names])

    def __call__(self, y):
        theta = self.lo + (self.hi - self.lo) * y
        J, g = self.raw(theta)
        return J / self.scale, g * (self.hi - self.lo) / self.scale


def fit(base, names, obs, theta0, lo, hi, inner="tg1d", budget=None, label="", truth=None,
        state0=None, cycles=1):
    """The periodic-restart estimation (module docstring): outer passes of (periodic state at the
    current estimate, inner L-BFGS on the one-cycle misfit from it: SHORT_ITER iterations while
    the estimate moves by more than 1e-3 relative in a pass, MAX_ITER after) until the estimate
    moves by less than 1e-6 relative in a pass, MAX_OUTER passes, or `budget` seconds (no new
    pass started after it). Returns a record."""
    t_all = time.perf_counter()
    c_all = time.process_time()
    theta = theta0.copy()
    state, cyc, sec = periodic_state(base, theta, names, state0)
    passes = [{"periodic_cycles": cyc, "periodic_seconds": round(sec, 2)}]
    log(f"[{label}] periodic state at the start: {cyc} cycles, {sec:.1f} s")
    nit = nfev = 0
    move = 1.0
    deadline = t_all + budget if budget else float("inf")

    def stop(*_):
        # the budget also ends the inner search (tg1d.estimate and scipy both stop on it)
        if time.perf_counter() > deadline:
            raise StopIteration

    for k in range(MAX_OUTER if inner != "gn" else 4 * MAX_OUTER):
        iters = SHORT_ITER if move > 1e-3 else MAX_ITER
        p = one_cycle(base, theta, names, state)
        if cycles > 1:
            # runs of `cycles` cycles, the data (obs) on the last
            p = tg1d.Problem(p.network, dt=base.dt, n_steps=cycles * base.n_steps, initial=state)
        t0 = time.perf_counter()
        if inner == "gn":
            # damped Gauss-Newton (docs/model.md section 6): GN_ITER iterations per pass (it keeps
            # no memory, so a pass loses nothing), in log-scaled parameters
            iters = GN_ITER
            res = tg1d.estimate(p, obs, params={n: (a, b) for n, a, b in zip(names, lo, hi)},
                                max_iter=iters, method="gauss_newton", log_scale=True,
                                progress=True, callback=stop)
            new = np.array([float(res.params[n]) for n in names])
            rec = {"nit": int(res.nit), "nfev": int(res.nfev), "njev": int(res.njev),
                   "termination": res.termination, "J": float(res.fun), "J_rel": float(res.J_rel)}
        elif inner == "tg1d":
            res = tg1d.estimate(p, obs, params={n: (a, b) for n, a, b in zip(names, lo, hi)},
                                max_iter=iters, progress=True, callback=stop)
            new = np.array([float(res.params[n]) for n in names])
            rec = {"nit": int(res.nit), "nfev": int(res.nfev), "termination": res.termination,
                   "J": float(res.fun), "J_rel": float(res.J_rel)}
        else:
            from scipy.optimize import minimize
            f = Scipy(p, obs, names, lo, hi, theta)
            y0 = (theta - lo) / (hi - lo)
            r = minimize(f, y0, jac=True, method="L-BFGS-B", bounds=[(0.0, 1.0)] * len(y0),
                         options={"maxiter": iters, "ftol": 1e-10, "gtol": 1e-8, "maxcor": 10},
                         callback=stop)
            new = lo + (hi - lo) * r.x
            rec = {"nit": int(r.nit), "nfev": int(f.nfev), "termination": str(r.message),
                   "J": float(r.fun * f.scale)}
        rec["seconds"] = round(time.perf_counter() - t0, 2)
        rec["max_iter"] = iters
        move = float(np.max(np.abs(new - theta) / np.abs(theta)))
        rec["max_rel_move"] = move
        theta = new
        nit += rec["nit"]
        nfev += rec["nfev"]
        state, cyc, sec = periodic_state(base, theta, names, state)
        rec.update(periodic_cycles=cyc, periodic_seconds=round(sec, 2),
                   elapsed=round(time.perf_counter() - t_all, 1),
                   cpu=round(time.process_time() - c_all, 1),
                   max_rel_error_vs=None if truth is None else float(np.max(np.abs(theta / truth - 1))))
        passes.append(rec)
        log(f"[{label}] pass {k + 1}: {json.dumps(rec)}")
        if move < 1e-6 or time.perf_counter() > deadline:
            break
    # the misfit at the estimate, one cycle from its own periodic state (the exact periodic
    # objective up to TOL) against the last pass's value
    pe = one_cycle(base, theta, names, state)
    if cycles > 1:
        pe = tg1d.Problem(pe.network, dt=base.dt, n_steps=cycles * base.n_steps, initial=state)
    J_exact = pe.misfit(obs).J
    return {"inner": inner, "theta": theta.tolist(), "nit": nit, "nfev": nfev,
            "passes": passes, "J_final_pass": passes[-1]["J"], "J_periodic": float(J_exact),
            "seconds": round(time.perf_counter() - t_all, 1),
            "cpu_seconds": round(time.process_time() - c_all, 1)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parts", default="free,scipy,ident,noise,line")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--levels", default="0.01,0.03")
    ap.add_argument("--out", default="docs/figures")
    ap.add_argument("--budget", type=float, default=600.0,
                    help="seconds after which a fit starts no new pass (the issue's 10 minutes)")
    ap.add_argument("--noise-budget", type=float, default=300.0,
                    help="the same for each noisy fit (which starts at the truth)")
    ap.add_argument("--oracle-level", type=float, default=0.0,
                    help="oracle part: noise level (0: noise-free, from the start; else from the truth)")
    ap.add_argument("--oracle-seed", type=int, default=100)
    ap.add_argument("--method", default="lbfgs",
                    help="periodic part: lbfgs or gauss_newton (its Jacobian through the periodic state)")
    ap.add_argument("--log-scale", action="store_true",
                    help="restart part: parameters scaled in their logarithm (log_scale=True)")
    a = ap.parse_args()
    parts = a.parts.split(",")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    jpath = out / "twin_adan56.json"
    doc = json.loads(jpath.read_text()) if jpath.exists() else {}

    def save():
        jpath.write_text(json.dumps(doc, indent=1))

    if parts == ["report"]:
        print(report(doc))
        plot(doc, out)
        return 0
    t0 = time.perf_counter()
    base = build()
    names = param_names(base)
    true = values(base, names)
    nodes = sum(v.z.size for v in base.network.vessels.values())
    state_t, cyc_t, sec_t = periodic_state(base, true, names, None)
    twin = one_cycle(base, true, names, state_t)
    t1 = time.perf_counter()
    twin.simulate(every=base.n_steps)
    cycle_s = time.perf_counter() - t1
    obs0, wave0, scales = make_data(twin)
    t1 = time.perf_counter()
    twin.gradient(obs0, wrt=names)
    grad_s = time.perf_counter() - t1
    rng = np.random.default_rng(0)
    theta0 = true * rng.uniform(*START_RANGE, size=true.size)
    lo, hi = BOUNDS[0] * true, BOUNDS[1] * true
    doc["setup"] = {
        "names": names, "truth": true.tolist(), "start": theta0.tolist(), "bounds": list(BOUNDS),
        "vessels": len(base.network), "nodes": nodes, "dt": base.dt, "steps_per_cycle": base.n_steps,
        "h_cm": H, "every": EVERY, "tol_mmhg": TOL, "flow_sites": FLOW_SITES,
        "pressure_site": PRESSURE_SITE, "cuff_site": CUFF_SITE, "scales": scales,
        "truth_periodic_cycles": cyc_t, "truth_periodic_seconds": round(sec_t, 1),
        "cycle_seconds": round(cycle_s, 2), "gradient_seconds": round(grad_s, 2),
        "J_start": float(one_cycle(base, theta0, names, state_t).misfit(obs0).J),
        "threads": os.environ.get("RAYON_NUM_THREADS", "1 (estimate is single-threaded)"),
    }
    log(json.dumps(doc["setup"]))
    save()

    def errors(rec):
        th = np.array(rec["theta"])
        rec["rel_error"] = ((th - true) / true).tolist()
        rec["max_abs_rel_error"] = float(np.max(np.abs(rec["rel_error"])))
        return rec

    if "free" in parts:
        rec = errors(fit(base, names, obs0, theta0, lo, hi, "tg1d", label="free tg1d", truth=true,
                         budget=a.budget))
        doc["free"] = rec
        save()
    if "gn" in parts:
        rec = errors(fit(base, names, obs0, theta0, lo, hi, "gn", label="gn", truth=true,
                         budget=a.budget))
        doc["gn"] = rec
        save()
    if "gn_oracle" in parts:
        # the diagnostic of the "oracle" part with Gauss-Newton: one call from the truth's own
        # periodic state (unknown in practice), no restarts
        t1, c1 = time.perf_counter(), time.process_time()
        p = one_cycle(base, theta0, names, state_t)
        hist = []

        def cb_gn(info):
            x = np.array([float(info["params"][n]) for n in names])
            hist.append([round(time.perf_counter() - t1, 1), float(info["fun"]), int(info["nfev"]),
                         float(np.max(np.abs(x / true - 1)))])
            log(f"[gn_oracle] {hist[-1]}")
            if time.perf_counter() - t1 > a.budget:
                raise StopIteration

        res = tg1d.estimate(p, obs0, params={n: (x, y) for n, x, y in zip(names, lo, hi)},
                            max_iter=MAX_ITER, method="gauss_newton", log_scale=True,
                            progress=True, callback=cb_gn)
        th = np.array([float(res.params[n]) for n in names])
        doc["gn_oracle"] = errors({"theta": th.tolist(), "nit": int(res.nit), "nfev": int(res.nfev),
                                   "njev": int(res.njev), "termination": res.termination,
                                   "J": float(res.fun),
                                   "seconds": round(time.perf_counter() - t1, 1),
                                   "cpu_seconds": round(time.process_time() - c1, 1),
                                   "history": hist})
        save()
    if "gn_noise" in parts:
        # noisy data, one Gauss-Newton call per seed from the truth and its periodic state (the
        # state the standard errors of the "ident" part linearize about): converged fits, to
        # compare the spread of the estimates with the standard errors
        doc.setdefault("gn_noisy", [])
        for level in [float(x) for x in a.levels.split(",")]:
            for s_ in range(a.seeds):
                seed = 100 + s_
                if any(r["level"] == level and r["seed"] == seed for r in doc["gn_noisy"]):
                    continue
                obs, _, _ = make_data(twin, level, seed)
                t1, c1 = time.perf_counter(), time.process_time()
                deadline = t1 + a.noise_budget

                def stop_gn(*_):
                    if time.perf_counter() > deadline:
                        raise StopIteration

                res = tg1d.estimate(one_cycle(base, true, names, state_t), obs,
                                    params={n: (x, y) for n, x, y in zip(names, lo, hi)},
                                    max_iter=20, method="gauss_newton", log_scale=True,
                                    progress=True, callback=stop_gn)
                th = np.array([float(res.params[n]) for n in names])
                rec = errors({"theta": th.tolist(), "nit": int(res.nit), "nfev": int(res.nfev),
                              "termination": res.termination, "J": float(res.fun),
                              "seconds": round(time.perf_counter() - t1, 1),
                              "cpu_seconds": round(time.process_time() - c1, 1)})
                rec.update(level=level, seed=seed)
                log(f"[gn_noise] {json.dumps({k: v for k, v in rec.items() if k not in ('theta', 'rel_error')})}")
                doc["gn_noisy"].append(rec)
                save()
    truth_tight = []

    def tight():
        # the truth's periodic state to 1e-10 (Anderson), for the periodic parts
        if not truth_tight:
            truth_tight.append(one_cycle(base, true, names, None).periodic(
                tol_mmhg=None, rtol=1e-10, anderson=5, max_cycles=200, require_converged=True))
        return truth_tight[0]

    if "periodic" in parts:
        # one tg1d.estimate call with periodic=True (docs/model.md section 9, "Estimation on the
        # periodic state"): every run the cycle from the periodic state of its own parameters,
        # the gradient through that state; the data from the truth's periodic state to 1e-10
        # (Anderson), the start from rest at theta0
        pt = tight()
        obs_p, _, _ = make_data(pt.problem)
        t1, c1 = time.perf_counter(), time.process_time()
        hist = []

        def cb_p(info):
            x = np.array([float(info["params"][n]) for n in names])
            hist.append([round(time.perf_counter() - t1, 1), float(info["fun"]), int(info["nfev"]),
                         float(np.max(np.abs(x / true - 1)))])
            log(f"[periodic] {hist[-1]}")
            if time.perf_counter() - t1 > a.budget:
                raise StopIteration

        res = tg1d.estimate(one_cycle(base, theta0, names, None), obs_p,
                            params={n: (x, y) for n, x, y in zip(names, lo, hi)},
                            max_iter=MAX_ITER, periodic=True, log_scale=True,
                            progress=True, callback=cb_p, method=a.method)
        th = np.array([float(res.params[n]) for n in names])
        doc["periodic" if a.method == "lbfgs" else f"periodic_{a.method}"] = errors({"theta": th.tolist(), "nit": int(res.nit), "nfev": int(res.nfev),
                                  "njev": int(res.njev), "termination": res.termination,
                                  "J": float(res.fun), "periodic_cycles": int(res.periodic_cycles),
                                  "periodic_sweeps": int(res.periodic_sweeps),
                                  "truth_cycles": int(pt.cycles),
                                  "seconds": round(time.perf_counter() - t1, 1),
                                  "cpu_seconds": round(time.process_time() - c1, 1),
                                  "history": hist})
        save()
    if "periodic_noise" in parts:
        # noisy data of the truth's periodic cycle, one periodic=True fit per level and seed from
        # the truth (its periodic state the first search's start): the spread of converged fits
        # of the exact periodic objective against the standard errors
        pt = tight()
        doc.setdefault("periodic_noisy", [])
        for level in [float(x) for x in a.levels.split(",")]:
            for s_ in range(a.seeds):
                seed = 100 + s_
                if any(r["level"] == level and r["seed"] == seed for r in doc["periodic_noisy"]):
                    continue
                obs, _, _ = make_data(pt.problem, level, seed)
                t1, c1 = time.perf_counter(), time.process_time()
                deadline = t1 + a.noise_budget

                def stop_p(*_):
                    if time.perf_counter() > deadline:
                        raise StopIteration

                res = tg1d.estimate(pt.problem, obs, params={n: (x, y) for n, x, y in zip(names, lo, hi)},
                                    max_iter=MAX_ITER, periodic=True, log_scale=True,
                                    progress=True, callback=stop_p)
                th = np.array([float(res.params[n]) for n in names])
                rec = errors({"theta": th.tolist(), "nit": int(res.nit), "nfev": int(res.nfev),
                              "njev": int(res.njev), "termination": res.termination,
                              "J": float(res.fun), "periodic_cycles": int(res.periodic_cycles),
                              "periodic_sweeps": int(res.periodic_sweeps),
                              "seconds": round(time.perf_counter() - t1, 1),
                              "cpu_seconds": round(time.process_time() - c1, 1)})
                rec.update(level=level, seed=seed)
                log(f"[periodic_noise] {json.dumps({k: v for k, v in rec.items() if k not in ('theta', 'rel_error')})}")
                doc["periodic_noisy"].append(rec)
                save()
    if "gn2" in parts:
        # Gauss-Newton passes on runs of two cycles with the data on the second (the cycle
        # before the data damps the start state's lag), each pass from the periodic state at
        # the last estimate
        two_t = tg1d.Problem(twin.network, dt=base.dt, n_steps=2 * base.n_steps, initial=state_t)
        obs2, _, _ = make_data(two_t, skip=1)
        rec = errors(fit(base, names, obs2, theta0, lo, hi, "gn", label="gn2", truth=true,
                         budget=a.budget, cycles=2))
        doc["gn2"] = rec
        save()
    if "ident" in parts:
        # every datum the fits use, the cuff's two values included (one row each, docs/
        # identifiability.md section 6); only the Gauss-Newton matrix is used below, so the
        # noise given does not matter: every datum has w * sigma = level
        t1 = time.perf_counter()
        ident = tg1d.identifiability(twin, obs0, names, noise={"flux": 1.0, "pressure": 1.0})
        gn = np.asarray(ident["gauss_newton"])
        d = np.diag(true)
        h_rel = d @ gn @ d          # Gauss-Newton matrix in relative parameters dtheta/theta
        # with w * sigma = level on every datum, C = level^2 H^-1 (docs/identifiability.md)
        cov1 = np.linalg.pinv(h_rel, rcond=1e-14)
        ev, evec = np.linalg.eigh(h_rel)
        doc["ident"] = {"se_rel_per_unit_noise": np.sqrt(np.maximum(np.diag(cov1), 0)).tolist(),
                        "eigenvalues_rel": ev.tolist(),
                        "weakest_direction": evec[:, 0].tolist(),
                        "seconds": round(time.perf_counter() - t1, 1)}
        save()
    if "scipy" in parts:
        rec = errors(fit(base, names, obs0, theta0, lo, hi, "scipy", label="free scipy", truth=true,
                         budget=a.budget))
        doc["scipy"] = rec
        save()
    if "noise" in parts:
        doc.setdefault("noisy", [])
        for level in [float(x) for x in a.levels.split(",")]:
            for s in range(a.seeds):
                seed = 100 + s
                if any(r["level"] == level and r["seed"] == seed for r in doc["noisy"]):
                    continue
                obs, _, _ = make_data(twin, level, seed)
                # from the truth and its periodic state: these fits measure the estimator's
                # spread against the standard errors, not the way from a far start
                rec = errors(fit(base, names, obs, true, lo, hi, "tg1d",
                                 label=f"noise {level} seed {seed}", truth=true, state0=state_t,
                                 budget=a.noise_budget))
                rec.update(level=level, seed=seed)
                doc["noisy"].append(rec)
                save()
    if "restart" in parts:
        # the core's periodic restart (EstimateOptions::restart_every, docs/model.md section 9):
        # one tg1d.estimate, runs of two cycles with the misfit on the second, each run from the
        # end of the last accepted one, starting from the periodic state at the start values; no
        # ftol test (a restart can make one iteration's decrease tiny without the search being
        # done: the first run with it stopped there after 31 iterations, 188 s, J 3.6e-3)
        t1 = time.perf_counter()
        c1 = time.process_time()
        state0, cyc0, _ = periodic_state(base, theta0, names, None)
        two = lambda th, st: tg1d.Problem(base.with_params(**dict(zip(names, th))).network,
                                          dt=base.dt, n_steps=2 * base.n_steps, initial=st)
        obs2, _, _ = make_data(two(true, state_t), skip=1)
        deadline = t1 + a.budget

        def stop_at_deadline(*_):
            if time.perf_counter() > deadline:
                raise StopIteration

        res = tg1d.estimate(two(theta0, state0), obs2,
                            params={n: (l, h) for n, l, h in zip(names, lo, hi)}, max_iter=2000,
                            restart_every=1, ftol=0.0, log_scale=a.log_scale, progress=True,
                            callback=stop_at_deadline)
        th = np.array([float(res.params[n]) for n in names])
        rec = errors({"theta": th.tolist(), "nit": int(res.nit), "nfev": int(res.nfev),
                      "restarts": int(res["restarts"]), "termination": res.termination,
                      "J": float(res.fun), "start_periodic_cycles": cyc0,
                      "seconds": round(time.perf_counter() - t1, 1),
                      "cpu_seconds": round(time.process_time() - c1, 1)})
        key = "restart_log" if a.log_scale else "restart"
        log(f"[{key}] {json.dumps({k: v for k, v in rec.items() if k not in ('theta', 'rel_error')})}")
        doc[key] = rec
        save()
    if "oracle" in parts:
        # a diagnostic, not a method: one inner search of up to MAX_ITER iterations from the
        # truth's own periodic state (unknown in practice), no restarts: what the L-BFGS alone
        # achieves on the 41 parameters in the budget, without the restarts' lost memory
        t1, c1 = time.perf_counter(), time.process_time()
        o_obs, o_start, o_key = obs0, theta0, "oracle"
        if a.oracle_level > 0:
            o_obs = make_data(twin, a.oracle_level, a.oracle_seed)[0]
            o_start, o_key = true, f"oracle_noise_{a.oracle_level}_{a.oracle_seed}"
        p = one_cycle(base, o_start, names, state_t)
        hist = []

        def cb(info):
            x = np.array([float(info["params"][n]) for n in names])
            hist.append([round(time.perf_counter() - t1, 1), float(info["fun"]), int(info["nfev"]),
                         float(np.max(np.abs(x / true - 1)))])
            if time.perf_counter() - t1 > a.budget:
                raise StopIteration

        res = tg1d.estimate(p, o_obs, params={n: (x, y) for n, x, y in zip(names, lo, hi)},
                            max_iter=MAX_ITER, progress=True, callback=cb)
        th = np.array([float(res.params[n]) for n in names])
        doc[o_key] = errors({"theta": th.tolist(), "nit": int(res.nit), "nfev": int(res.nfev),
                                "termination": res.termination, "J": float(res.fun),
                                "seconds": round(time.perf_counter() - t1, 1),
                                "cpu_seconds": round(time.process_time() - c1, 1),
                                "history": hist})
        save()
    if "line" in parts:
        # the exact periodic misfit along the straight line from the start to the truth (each
        # point's periodic state from the previous one's): a basin check in 41 dimensions where
        # the 16-point / 8 x 8 scan of one or two components (docs/model.md section 6) cannot go
        t1 = time.perf_counter()
        line, state = [], None
        for s_ in np.linspace(0.0, 1.0, 11):
            th = theta0 + s_ * (true - theta0)
            state, cyc, _ = periodic_state(base, th, names, state)
            line.append({"s": float(s_), "J": float(one_cycle(base, th, names, state).misfit(obs0).J),
                         "cycles": cyc})
            log(json.dumps(line[-1]))
        doc["line"] = {"points": line, "seconds": round(time.perf_counter() - t1, 1)}
        save()
    doc["seconds_this_run"] = round(time.perf_counter() - t0, 1)
    save()
    plot(doc, out)
    return 0


def report(doc):
    """Markdown tables of a run (docs/twin-adan56.md quotes them)."""
    st = doc["setup"]
    names, true = st["names"], np.array(st["truth"])
    lines = []
    fits = [("noise-free, tg1d.estimate", doc.get("free")), ("noise-free, scipy L-BFGS-B", doc.get("scipy"))]
    fits += [(f"{r['level'] * 100:.0f} % noise, seed {r['seed']} (from the truth)", r) for r in doc.get("noisy", [])]
    lines.append("| fit | passes | iterations | evaluations | wall s | CPU s | periodic-state cycles (s) | J (last pass) | J periodic | max rel. error |")
    lines.append("|---|---|---|---|---|---|---|---|---|---|")
    for label, r in fits:
        if r is None:
            continue
        pc = sum(q["periodic_cycles"] for q in r["passes"])
        psec = sum(q["periodic_seconds"] for q in r["passes"])
        lines.append(f"| {label} | {len(r['passes']) - 1} | {r['nit']} | {r['nfev']} | {r['seconds']} | "
                     f"{r.get('cpu_seconds', '–')} | {pc} ({psec:.0f}) | {r['J_final_pass']:.3e} | {r['J_periodic']:.3e} | "
                     f"{r['max_abs_rel_error']:.2e} |")
    if "oracle" in doc:
        r = doc["oracle"]
        lines.append(f"| noise-free, one search from the truth's periodic state (diagnostic) | – | {r['nit']} | "
                     f"{r['nfev']} | {r['seconds']} | {r['cpu_seconds']} | – | {r['J']:.3e} | – | "
                     f"{r['max_abs_rel_error']:.2e} |")
    for key in ("free", "scipy"):
        if key in doc:
            ps = [q for q in doc[key]["passes"][1:] if q["elapsed"] <= 620]
            if ps:
                q = ps[-1]
                lines.append(f"| {key}: the passes done within 600 s (+20 s) | {len(ps)} | "
                             f"{sum(x['nit'] for x in ps)} | {sum(x['nfev'] for x in ps)} | {q['elapsed']} | "
                             f"{q.get('cpu', '–')} | – | {q['J']:.3e} | – | {q['max_rel_error_vs']:.2e} |")
    se = np.array(doc["ident"]["se_rel_per_unit_noise"]) if "ident" in doc else None
    lines.append("")
    head = "| parameter | start / truth | noise-free rel. error (tg1d) | (scipy) | SE at 1 % noise | spread 1 % | SE at 3 % | spread 3 % | max abs(error)/SE |"
    lines.append(head)
    lines.append("|---|---|---|---|---|---|---|---|---|")
    noisy = doc.get("noisy", [])
    for k, n in enumerate(names):
        row = [n, f"{st['start'][k] / true[k]:.3f}"]
        for key in ("free", "scipy"):
            row.append(f"{doc[key]['rel_error'][k]:+.1e}" if key in doc else "–")
        zmax = 0.0
        for level in (0.01, 0.03):
            row.append(f"{se[k] * level * 100:.2g} %" if se is not None else "–")
            e = [r["rel_error"][k] for r in noisy if r["level"] == level]
            row.append(f"{np.std(e, ddof=1) * 100:.2g} %" if len(e) > 1 else "–")
            if se is not None and e:
                zmax = max(zmax, max(abs(x) / (se[k] * level) for x in e))
        row.append(f"{zmax:.2f}" if noisy and se is not None else "–")
        lines.append("| " + " | ".join(row) + " |")
    if se is not None:
        ev = np.array(doc["ident"]["eigenvalues_rel"])
        lines.append("")
        lines.append(f"Gauss-Newton matrix in relative parameters: eigenvalues {ev.min():.2e} .. "
                     f"{ev.max():.2e} (condition {ev.max() / ev.min():.1e}); "
                     f"{int(np.sum(ev < 1e-4 * ev.max()))} below 1e-4 of the largest.")
        order = np.argsort(se)
        for cut in (1.0, 5.0):
            sel = [names[i] for i in order if se[i] <= cut]
            lines.append(f"SE at 1 % noise <= {cut:g} %: {len(sel)} parameters: {', '.join(sel)}")
        lines.append(f"SE at 1 % noise > 10 %: {int(np.sum(se > 10))} parameters")
        for key in ("free", "scipy", "oracle"):
            if key in doc:
                e = np.abs(doc[key]["rel_error"])
                det = se <= 1.0
                lines.append(f"{key}: |error| < 1e-3 for {int(np.sum(e < 1e-3))} of 41; "
                             f"largest |error| over the SE <= 1 % set {e[det].max():.1e}, "
                             f"over the SE <= 5 % set {e[se <= 5.0].max():.1e}")
        for key in sorted(k for k in doc if k.startswith("oracle_noise_")):
            r = doc[key]
            level = float(key.split("_")[2])
            z = np.array(r["rel_error"]) / (se * level)
            sel = [i for i in order if se[i] <= 5.0]
            lines.append(f"{key} ({r['nit']} iterations, {r['nfev']} evaluations, {r['seconds']} s, "
                         f"J = {r['J']:.4g}, {r['termination']}): error / SE for the SE <= 5 % set: "
                         + ", ".join(f"{names[i]} {z[i]:+.2f}" for i in sel))
    if "line" in doc:
        lines.append("")
        lines.append("J (periodic) along start -> truth: " + ", ".join(
            f"s={q['s']:.1f}: {q['J']:.3e}" for q in doc["line"]["points"]))
    return "\n".join(lines)


def plot(doc, out):
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    names = doc["setup"]["names"]
    k = np.arange(len(names))
    fig = plt.figure(figsize=(13, 13))
    gs = fig.add_gridspec(3, 2)
    ax = fig.add_subplot(gs[0, :])
    if "free" in doc:
        ax.semilogy(k, np.maximum(np.abs(doc["free"]["rel_error"]), 1e-12), "k.", ms=8,
                    label="noise-free, tg1d.estimate (periodic restart)")
    if "scipy" in doc:
        ax.semilogy(k + 0.2, np.maximum(np.abs(doc["scipy"]["rel_error"]), 1e-12), "r+",
                    label="noise-free, scipy L-BFGS-B (periodic restart)")
    if "oracle" in doc:
        ax.semilogy(k - 0.2, np.maximum(np.abs(doc["oracle"]["rel_error"]), 1e-12), "g^", ms=4,
                    label="noise-free, one search from the truth's periodic state")
    if "ident" in doc:
        se = np.array(doc["ident"]["se_rel_per_unit_noise"])
        ax.semilogy(k, se * 0.01, "b_", ms=12, label="SE at 1 % noise (identifiability)")
    start = np.array(doc["setup"]["start"]) / np.array(doc["setup"]["truth"]) - 1
    ax.semilogy(k, np.abs(start), "x", color="grey", label="start")
    ax.axhline(1e-3, color="grey", lw=0.5)
    ax.set_xticks(k, names, fontsize=6, rotation=90)
    ax.set_ylabel("|estimate/truth - 1|")
    ax.legend(fontsize=7, ncol=3)
    ax.set_title("ADAN56 twin, 41 parameters: 6 flow planes, radial pressure, brachial cuff")
    ax = fig.add_subplot(gs[1, :])
    for r in doc.get("noisy", []):
        if "ident" not in doc:
            break
        se = np.array(doc["ident"]["se_rel_per_unit_noise"]) * r["level"]
        z = np.array(r["rel_error"]) / np.where(se > 0, se, np.nan)
        ax.plot(k + (0.15 if r["level"] > 0.02 else -0.15), z, "o" if r["level"] < 0.02 else "s",
                ms=3, color="C0" if r["level"] < 0.02 else "C1", alpha=0.7)
    ax.axhline(2, color="k", lw=0.5)
    ax.axhline(-2, color="k", lw=0.5)
    ax.set_ylim(-6, 6)
    ax.set_xticks(k, names, fontsize=6, rotation=90)
    ax.set_ylabel("(estimate - truth) / SE")
    ax.set_title("noisy fits from the truth (blue 1 %, orange 3 %): error in units of the reported SE")
    ax = fig.add_subplot(gs[2, 0])
    for key, c in (("free", "k"), ("scipy", "r")):
        if key in doc:
            ps = [q for q in doc[key]["passes"][1:]]
            ax.semilogy([q["elapsed"] for q in ps], [q["J"] for q in ps], c + "o-", ms=3,
                        label=f"{key}: J at the end of each pass")
    if "oracle" in doc and doc["oracle"]["history"]:
        h = np.array(doc["oracle"]["history"])
        ax.semilogy(h[:, 0], h[:, 1], "g-", label="one search from the truth's periodic state")
    ax.axvline(600, color="grey", lw=0.5)
    ax.set_xlabel("wall time (s)")
    ax.set_ylabel("J")
    ax.legend(fontsize=7)
    ax = fig.add_subplot(gs[2, 1])
    if "ident" in doc:
        ev = np.array(doc["ident"]["eigenvalues_rel"])
        ax.semilogy(np.arange(ev.size), np.maximum(ev, 1e-30), "b.")
        ax.set_xlabel("eigenvalue index")
        ax.set_ylabel("eigenvalue of the Gauss-Newton matrix (relative parameters)")
    fig.tight_layout()
    fig.savefig(out / "twin_adan56.png", dpi=110)


if __name__ == "__main__":
    raise SystemExit(main())
