#!/usr/bin/env python3
"""The 37-artery in-vitro network (Matthys et al. 2007, openBF's input) with elastic and with
visco-elastic walls, each at its periodic state (docs/validation-visco.md).

The visco-elastic run is the same YAML with `visco-elastic: true` on every tube: openBF's
built-in coefficient Gamma = 0.6 + 0.0015 / (2 R0) (SI, docs/model.md section 14), the one
openBF users get. The measured waveforms of the in-vitro experiment are not in the repository
(shared/reference-data/matthys2007_invitro_openBF/README.md), and neither are the per-tube
coefficients of Alastruey et al. 2011: the figure shows what the wall viscosity changes, not
which model is closer to the experiment.

Reported per site: systolic, diastolic and pulse pressure of both runs, the RMS difference of
P and Q over the cycle, and the largest viscous pressure Gamma / (A0 sqrt(A)) (-dQ/dz) along
the tube over the cycle (what the junction, outlet and pressure-data operators leave out) as a
fraction of the pulse pressure.

Usage:
    python scripts/visco_invitro.py [--data /work/shared/reference-data] [--out docs/figures]

Writes OUT/visco_invitro.json and OUT/visco_invitro.png.
"""
from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

import tg1d

MMHG = 1333.22
SITES = ["v1", "v10", "v17", "v25", "v29", "v34"]


def periodic(path: Path):
    problem = tg1d.load_openbf(path, n_cycles=1)
    every = max(8, round(problem.n_steps / 100 / 8) * 8)
    t0 = time.perf_counter()
    res = problem.periodic(tol_mmhg=1.0, max_cycles=60, every=every)
    wall = time.perf_counter() - t0
    sim = res.problem.simulate(every=max(1, every // 8))
    return res, sim, wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default="/work/shared/reference-data")
    ap.add_argument("--out", default="docs/figures")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    src = Path(args.data) / "matthys2007_invitro_openBF"
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for f in src.iterdir():
            if f.is_file():
                shutil.copy(f, tmp / f.name)
        text = (src / "invitro_model.yaml").read_text()
        n_tubes = text.count("    gamma profile: 9")
        (tmp / "visco.yaml").write_text(text.replace("    gamma profile: 9",
                                                     "    gamma profile: 9\n    visco-elastic: true"))
        runs = {}
        for kind, path in (("elastic", src / "invitro_model.yaml"), ("visco-elastic", tmp / "visco.yaml")):
            res, sim, wall = periodic(path)
            runs[kind] = (res, sim, wall)
            print(f"{kind}: {res.message} in {wall:.1f} s", flush=True)
    net_v = runs["visco-elastic"][0].problem.network
    assert sum(net_v.vessels[n].wall_viscosity is not None for n in net_v.names) == n_tubes
    rows = {}
    for s in SITES:
        pe, qe = runs["elastic"][1][s].pressure, runs["elastic"][1][s].flux
        pv, qv = runs["visco-elastic"][1][s].pressure, runs["visco-elastic"][1][s].flux
        mid = pe.shape[1] // 2
        ves = net_v.vessels[s]
        # the viscous pressure Gamma / (A0 sqrt(A)) dA/dt = -Gamma / (A0 sqrt(A)) dQ/dz, every node
        av = runs["visco-elastic"][1][s].area
        dqdz = np.gradient(qv, ves.z, axis=1)
        p_visc = -ves.wall_viscosity / (ves.area0 * np.sqrt(av)) * dqdz
        pp_v = pv[:, mid].max() - pv[:, mid].min()
        rows[s] = dict(
            elastic_mmhg=dict(sys=pe[:, mid].max() / MMHG, dia=pe[:, mid].min() / MMHG,
                              pulse=(pe[:, mid].max() - pe[:, mid].min()) / MMHG),
            visco_mmhg=dict(sys=pv[:, mid].max() / MMHG, dia=pv[:, mid].min() / MMHG, pulse=pp_v / MMHG),
            rms_dp_mmhg=float(np.sqrt(np.mean((pv[:, mid] - pe[:, mid]) ** 2)) / MMHG),
            rms_dq_rel=float(np.sqrt(np.mean((qv[:, mid] - qe[:, mid]) ** 2)) / np.abs(qe[:, mid]).max()),
            viscous_pressure_max_mmhg=float(np.abs(p_visc).max() / MMHG),
            viscous_pressure_over_pulse=float(np.abs(p_visc).max() / pp_v),
            gamma_g_per_s=[float(ves.wall_viscosity.min()), float(ves.wall_viscosity.max())],
        )
        r = rows[s]
        print(f"{s}: pulse {r['elastic_mmhg']['pulse']:.2f} -> {r['visco_mmhg']['pulse']:.2f} mmHg, "
              f"RMS dP {r['rms_dp_mmhg']:.3f} mmHg, RMS dQ {100 * r['rms_dq_rel']:.2f} % of max, "
              f"viscous pressure up to {r['viscous_pressure_max_mmhg']:.3f} mmHg "
              f"({100 * r['viscous_pressure_over_pulse']:.2f} % of the pulse)", flush=True)
    summary = dict(tubes=n_tubes, sites=rows,
                   cycles={k: v[0].cycles for k, v in runs.items()},
                   wall_seconds={k: v[2] for k, v in runs.items()})
    (out / "visco_invitro.json").write_text(json.dumps(summary, indent=1))
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is missing: no figure")
        return
    fig, ax = plt.subplots(2, len(SITES), figsize=(3.0 * len(SITES), 5.5), sharex=True)
    for j, s in enumerate(SITES):
        for kind, style in (("elastic", "-"), ("visco-elastic", "--")):
            sim = runs[kind][1]
            t = sim.t - sim.t[0]
            v = sim[s]
            mid = v.pressure.shape[1] // 2
            ax[0, j].plot(t, v.pressure[:, mid] / MMHG, style, lw=1.2, label=kind)
            ax[1, j].plot(t, v.flux[:, mid], style, lw=1.2)
        ax[0, j].set_title(s)
        ax[1, j].set_xlabel("t (s)")
    ax[0, 0].set_ylabel("P at the midpoint (mmHg)")
    ax[1, 0].set_ylabel("Q at the midpoint (ml/s)")
    ax[0, 0].legend(fontsize=8)
    fig.suptitle("37-artery in-vitro network at its periodic state: elastic and visco-elastic "
                 "(openBF's built-in Gamma) walls")
    fig.tight_layout()
    fig.savefig(out / "visco_invitro.png", dpi=100)
    print(f"wrote {out / 'visco_invitro.json'} and {out / 'visco_invitro.png'}")


if __name__ == "__main__":
    main()
