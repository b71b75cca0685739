#!/usr/bin/env python3
"""ADAN56 (Boileau et al. 2015) and the 37-artery in-vitro network (Matthys et al. 2007) to
their periodic state, with figures of pressure and flow at named sites
(docs/validation-networks.md).

Usage:
    python scripts/periodic_networks.py [--models adan56,invitro] [--tol-mmhg 1.0]
                                        [--data /work/shared/reference-data] [--out docs/figures]

For each model: ``tg1d.load_openbf`` (openBF's meshes, a stable dt), ``Problem.periodic``
(``tol_mmhg`` on max |P_k - P_k-1| over about 100 instants of the cycle, ``every`` a multiple
of 8 steps, and every node; a progress line per cycle), then one more cycle from the returned state (``res.problem``) kept finely for
the figures, which also measures how far that restart moves. Writes into OUT:

  periodic_<model>_sites.png        P (mmHg) and Q (ml/s) at the midpoint of the sites, last cycle
  periodic_<model>_convergence.png  max |dP| per cycle of every vessel, the slowest highlighted
  periodic_networks.json            cycles, wall and CPU times, the slowest vessel, the restart check
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

import tg1d

MMHG = 1333.22

MODELS = {
    "adan56": ("boileau2015_adan56_openBF/adan56.yaml",
               "ADAN56 (Boileau et al. 2015, openBF's input)",
               ["aortic_arch_I", "thoracic_aorta_II", "abdominal_aorta_V", "common_carotid_R",
                "brachial_R", "radial_R", "common_iliac_R", "femoral_R_II", "posterior_tibial_R"]),
    "invitro": ("matthys2007_invitro_openBF/invitro_model.yaml",
                "37-artery in-vitro network (Matthys et al. 2007, openBF's input)",
                None),
}


def path_sites(net, k=7):
    """Sites along the longest path (by length) from the inlet: ``k`` vessels evenly spaced on it."""
    children = {n: [] for n in net.names}
    for j in net.junctions:
        for p in j.parents:
            children[p].extend(j.children)
    length = {n: float(v.z[-1] - v.z[0]) for n, v in net.vessels.items()}
    best = {}

    def longest(n):
        if n not in best:
            tails = [longest(c) for c in children[n]]
            tail = max(tails, key=lambda t: t[0]) if tails else (0.0, [])
            best[n] = (length[n] + tail[0], [n] + tail[1])
        return best[n]

    root = next(iter(net.inlets))
    path = longest(root)[1]
    idx = np.unique(np.round(np.linspace(0, len(path) - 1, min(k, len(path)))).astype(int))
    return [path[i] for i in idx]


def run(name, data_dir, out, tol):
    rel, title, sites = MODELS[name]
    path = Path(data_dir) / rel
    problem = tg1d.load_openbf(path, n_cycles=1)
    net = problem.network
    nodes = sum(v.z.size for v in net.vessels.values())
    sites = sites or path_sites(net)
    print(f"{name}: {len(net)} vessels, {nodes} nodes, dt = {problem.dt:.4e} s, "
          f"{problem.n_steps} steps per cycle", file=sys.stderr, flush=True)
    # about 100 instants per cycle (as the default), a multiple of 8 so that the extra cycle
    # below can be kept 8 times finer with the compared instants among its own
    every = max(8, round(problem.n_steps / 100 / 8) * 8)
    w0, c0 = time.perf_counter(), time.process_time()
    res = problem.periodic(tol_mmhg=tol, max_cycles=60, every=every, progress=True)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    print(res.table(limit=12), file=sys.stderr)
    # one more cycle from the returned state, kept finely (the coarse instants among them)
    fine = res.every // 8
    w1, c1 = time.perf_counter(), time.process_time()
    nxt = res.problem.simulate(every=fine)
    extra_wall, extra_cpu = time.perf_counter() - w1, time.process_time() - c1
    step = res.every // fine
    moved = {}
    for v in net.names:
        a = nxt[v].pressure[::step]
        b = res.simulation[v].pressure
        rows = min(len(a), len(b))
        # the last kept step of a cycle is its end, kept by both samplings
        d = max(np.abs(a[: rows - 1] - b[: rows - 1]).max(), np.abs(nxt[v].pressure[-1] - b[-1]).max())
        moved[v] = d / MMHG
    worst_moved = max(moved, key=moved.get)
    # openBF's measure (RMS over the cycle of the change at each vessel's middle node): the
    # largest over the vessels per cycle, and the cycle at which openBF's test would stop
    rms = np.array([r["history"]["dp_rms_mid_mmhg"] for r in res.report.values()])
    rms_max = np.nanmax(np.where(np.isnan(rms), -np.inf, rms), axis=0)
    rms_max[0] = np.nan
    below = [k + 1 for k in range(1, res.cycles) if rms_max[k] < tol]
    figures = plot(name, title, res, nxt, sites, out, tol)
    return {
        "model": str(path),
        "vessels": len(net),
        "nodes": nodes,
        "dt": problem.dt,
        "steps_per_cycle": res.steps_per_cycle,
        "period": res.period,
        "tol_mmhg": tol,
        "converged": res.converged,
        "cycles": res.cycles,
        "message": res.message,
        "slowest": res.slowest,
        "wall_seconds": wall,
        "cpu_seconds": cpu,
        "cycle_wall_seconds": [float(x) for x in res.cycle_seconds],
        "cpu_seconds_per_cycle": cpu / res.cycles,
        "node_steps_per_cpu_second": nodes * res.steps_per_cycle * res.cycles / cpu,
        "restart": {"max_dp_mmhg": moved[worst_moved], "vessel": worst_moved,
                    "wall_seconds": extra_wall, "cpu_seconds": extra_cpu},
        "openbf_measure_mmhg": [None if np.isnan(x) else float(x) for x in rms_max],
        "openbf_would_stop_at": below[0] if below else None,
        "every": res.every,
        "sites": sites,
        "figures": figures,
        "load_average": os.getloadavg(),
    }


def plot(name, title, res, sim, sites, out, tol):
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    fig, (ax_p, ax_q) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    t = sim.t
    cmap = plt.get_cmap("viridis")
    for k, s in enumerate(sites):
        v = sim[s]
        mid = v.z.size // 2
        c = cmap(k / max(1, len(sites) - 1))
        ax_p.plot(t, v.pressure[:, mid] / MMHG, color=c, lw=1.3, label=s)
        ax_q.plot(t, v.flux[:, mid], color=c, lw=1.3, label=s)
    ax_p.set_ylabel("pressure at the midpoint (mmHg)")
    ax_q.set_ylabel("flow at the midpoint (ml/s)")
    ax_q.set_xlabel("t within the cycle (s)")
    ax_p.set_title(f"{title}\nperiodic state: cycle {res.cycles + 1} from the state after "
                   f"{res.cycles} cycles (tol {tol:g} mmHg)", fontsize=10)
    ax_p.legend(fontsize=7, ncol=3)
    for ax in (ax_p, ax_q):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    p = Path(out) / f"periodic_{name}_sites.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    paths.append(str(p))

    fig, ax = plt.subplots(figsize=(7, 4.5))
    cycles = np.arange(1, res.cycles + 1)
    for v, r in res.report.items():
        h = r["history"]["dp_max_mmhg"]
        hi = v == res.slowest
        ax.semilogy(cycles, h, color="tab:red" if hi else "0.6", lw=2.0 if hi else 0.7,
                    marker="o" if hi else None, ms=3, zorder=3 if hi else 1,
                    label=f"{v} (slowest)" if hi else None)
    ax.axhline(tol, color="k", ls="--", lw=1, label=f"tolerance {tol:g} mmHg")
    ax.set_xlabel("cycle k")
    ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
    ax.set_ylabel("max |P_k - P_k-1| over the cycle and the vessel (mmHg)")
    ax.set_title(f"{title}: every vessel's change per cycle", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    p = Path(out) / f"periodic_{name}_convergence.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    paths.append(str(p))
    return paths


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--models", default="adan56,invitro")
    ap.add_argument("--tol-mmhg", type=float, default=1.0)
    ap.add_argument("--data", default="/work/shared/reference-data")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" / "figures"))
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary_path = out / "periodic_networks.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    for name in args.models.split(","):
        if name not in MODELS:
            ap.error(f"--models: '{name}' is none of {', '.join(MODELS)}")
        summary[name] = run(name, args.data, out, args.tol_mmhg)
        summary_path.write_text(json.dumps(summary, indent=1) + "\n")
        s = summary[name]
        print(f"{name}: {s['message']}; {s['wall_seconds']:.1f} s wall, {s['cpu_seconds']:.1f} s CPU "
              f"({s['cpu_seconds_per_cycle']:.2f} s CPU per cycle); one more cycle moves "
              f"{s['restart']['max_dp_mmhg']:.3f} mmHg ({s['restart']['vessel']})")
    print(f"wrote {summary_path}")


if __name__ == "__main__":
    main()
