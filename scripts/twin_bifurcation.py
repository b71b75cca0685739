#!/usr/bin/env python3
"""Twin study on the aortic bifurcation (Boileau 2015, test 4; #17): three stiffnesses (the
paper's scalar `beta` of the aorta and of each iliac) and the two outlet resistances R2 from
flow at three planes (aorta, left and right iliac midpoints) and one pressure trace (aorta
midpoint), on the last of three cycles from a fixed start state (the gradient goes through all
three cycles). Noise-free, then 1 % and 3 % noise (of each signal's range) with several seeds;
the standard errors of `tg1d.identifiability` against the spread of the estimates.

Usage:
    python scripts/twin_bifurcation.py [--seeds 5] [--out docs/figures]

Writes OUT/twin_bifurcation.json and OUT/twin_bifurcation.png; docs/twin-bifurcation.md
reports a run.
"""
from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

import tg1d
from tg1d import bifurcation as bif

NAMES = ["aorta.beta", "iliac_L.beta", "iliac_R.beta", "iliac_L.r2", "iliac_R.r2"]
START = [1.3, 0.8, 1.2, 0.7, 1.4]   # start = truth x these factors
CYCLES = 3
DT = 1e-4
EVERY = 10


def build(truth_values=None):
    """The bifurcation with vessels built from the paper's beta (beta0 = 2 rho A0 beta), three
    cycles from the mean-pressure state of the truth."""
    d = bif.load_data()
    vessels = {}
    for name, (length, rd, beta0) in bif._VESSELS.items():
        a0 = math.pi * rd * rd
        vessels[name] = tg1d.Vessel(length=length, n_elements=bif._elements(length, 0.2), area0=a0,
                                    beta=beta0 / (2.0 * bif._RHO * a0), friction=8.0 * math.pi * bif._NU,
                                    alpha=1.0, density=bif._RHO, external_pressure=bif._PD)
    net = tg1d.Network(
        vessels=vessels,
        junctions=[tg1d.Junction(parents=["aorta"], children=["iliac_L", "iliac_R"], pressure="total")],
        inlets={"aorta": tg1d.Flux(d["t"], d["q"], periodic=True)},
        outlets={"iliac_L": tg1d.Windkessel(**bif._WK), "iliac_R": tg1d.Windkessel(**bif._WK)},
    )
    n_cycle = int(round(bif.PERIOD / DT))
    one = tg1d.Problem(net, dt=DT, n_steps=n_cycle)
    init = bif._mean_pressure_state(one)
    return tg1d.Problem(net, dt=DT, n_steps=CYCLES * n_cycle, initial=init), n_cycle


def ranges(p, n_cycle):
    """The aorta midpoint's flow and pressure ranges over the last cycle (the noise scales)."""
    sim = p.simulate(every=EVERY)
    k0 = (CYCLES - 1) * n_cycle // EVERY + 1
    v = sim["aorta"]
    i = v.z.size // 2
    q, pr = v.flux[k0:, i], v.pressure[k0:, i]
    return q.max() - q.min(), pr.max() - pr.min()


def data(p, n_cycle, noise=0.0, seed=0):
    """Flow at the three midpoints and pressure at the aorta's, every EVERY steps of the last
    cycle, with Gaussian noise of `noise` times the aorta's flow (pressure) range on every flow
    (the pressure) sample; pressure weighted by range_q / range_p."""
    sim = p.simulate(every=EVERY)
    k0 = (CYCLES - 1) * n_cycle // EVERY + 1       # the last cycle's kept steps
    t = sim.t[k0:]
    rq, rp = ranges(p, n_cycle)
    rng = np.random.default_rng(seed)
    obs = []
    for name in ["aorta", "iliac_L", "iliac_R"]:
        v = sim[name]
        i = v.z.size // 2
        q = v.flux[k0:, i:i + 1] + noise * rq * rng.standard_normal((t.size, 1))
        kw = dict(z=[v.z[i]], t=t, flux=q, weight_flux=1.0, vessel=name)
        if name == "aorta":
            pr = v.pressure[k0:, i:i + 1] + noise * rp * rng.standard_normal((t.size, 1))
            kw.update(pressure=pr, weight_pressure=rq / rp)
        obs.append(tg1d.Observations(**kw))
    return obs


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--out", default="docs/figures")
    a = ap.parse_args()
    truth, n_cycle = build()
    true = np.array([float(truth.get_param(n)) for n in NAMES])
    start = truth.with_params(**{n: f * t for n, f, t in zip(NAMES, START, true)})
    bounds = {n: (0.4 * t, 2.5 * t) for n, t in zip(NAMES, true)}
    runs = []

    def fit(noise, seed):
        obs = data(truth, n_cycle, noise, seed)
        t0 = time.time()
        res = tg1d.estimate(start, obs, params=bounds, max_iter=200)
        est = np.array([float(res.params[n]) for n in NAMES])
        rec = {"noise": noise, "seed": seed, "nit": int(res.nit), "nfev": int(res.nfev),
               "termination": res.termination, "seconds": round(time.time() - t0, 2),
               "estimate": est.tolist(), "rel_error": ((est - true) / true).tolist(),
               "J_rel": float(res.J_rel)}
        print(json.dumps(rec), flush=True)
        runs.append(rec)
        return obs

    obs0 = fit(0.0, 0)
    se = {}
    rq, rp = ranges(truth, n_cycle)
    for noise in (0.01, 0.03):
        ident = tg1d.identifiability(truth, obs0, NAMES,
                                     noise={"flux": noise * rq, "pressure": noise * rp})
        se[noise] = ident["std_errors"].tolist()
        for seed in range(a.seeds):
            fit(noise, 100 + seed)
    summary = {"names": NAMES, "truth": true.tolist(), "start_factors": START, "std_errors": se}
    for noise in (0.01, 0.03):
        est = np.array([r["estimate"] for r in runs if r["noise"] == noise])
        summary[f"spread_{noise}"] = est.std(axis=0, ddof=1).tolist() if len(est) > 1 else None
        summary[f"mean_abs_rel_error_{noise}"] = np.mean(np.abs((est - true) / true), axis=0).tolist()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "twin_bifurcation.json").write_text(json.dumps({"summary": summary, "runs": runs}, indent=1))
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(8, 4))
        for k, n in enumerate(NAMES):
            for noise, mk in ((0.01, "o"), (0.03, "s")):
                e = [r["rel_error"][k] * 100 for r in runs if r["noise"] == noise]
                ax.plot([k + (0.1 if noise == 0.03 else -0.1)] * len(e), e, mk, alpha=0.7,
                        color="C0" if noise == 0.01 else "C1",
                        label=f"{int(noise * 100)} % noise" if k == 0 else None)
                s = se[noise][k] / true[k] * 100
                ax.errorbar(k + (0.1 if noise == 0.03 else -0.1), 0, yerr=2 * s, color="k", capsize=4,
                            lw=1, label="±2 SE (identifiability)" if (k == 0 and noise == 0.01) else None)
        ax.axhline(0, color="grey", lw=0.5)
        ax.set_xticks(range(len(NAMES)), NAMES)
        ax.set_ylabel("estimate − truth (%)")
        ax.set_title("Aortic bifurcation twin: 3 planes of flow + 1 pressure trace, last of 3 cycles")
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / "twin_bifurcation.png", dpi=120)
    except ImportError:
        pass
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
