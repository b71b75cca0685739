#!/usr/bin/env python3
"""openBF's meshes against balanced ones (`tg1d.load_openbf(..., mesh="balanced")`: each
vessel's elements sized to its own wave speed for the common dt, docs/model.md section 10) on
ADAN56 and the 37-artery in-vitro network: nodes, CPU time per cycle, and how far the periodic
state moves (docs/validation-networks.md).

For each model and mesh: `Problem.periodic(tol_mmhg=1)`, then one more cycle kept finely; at the
midpoint of named sites (linear interpolation in z, the two meshes' nodes differ) the RMS over
the cycle of the difference of P (as a % of the site's pulse pressure; also split into its mean,
which the periodic tolerance of 1 mmHg leaves free, and the rest) and of Q (as a % of its largest
|Q|), openBF's mesh taken as the reference.

Usage:
    python scripts/balanced_mesh.py [--data /work/shared/reference-data] [--out docs/figures]

Writes OUT/balanced_mesh.json.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import tg1d

MODELS = {
    "adan56": ("boileau2015_adan56_openBF/adan56.yaml",
               ["aortic_arch_I", "thoracic_aorta_II", "abdominal_aorta_V", "common_carotid_R",
                "brachial_R", "radial_R", "common_iliac_R", "femoral_R_II", "posterior_tibial_R"]),
    "invitro": ("matthys2007_invitro_openBF/invitro_model.yaml", ["v1", "v10", "v17", "v25", "v29", "v34"]),
}


def run(path: Path, mesh: str):
    problem = tg1d.load_openbf(path, n_cycles=1, mesh=mesh)
    nodes = sum(v.z.size for v in problem.network.vessels.values())
    every = max(8, round(problem.n_steps / 100 / 8) * 8)
    c0 = time.process_time()
    res = problem.periodic(tol_mmhg=1.0, max_cycles=60, every=every)
    cpu = time.process_time() - c0
    c1 = time.process_time()
    sim = res.problem.simulate(every=max(1, every // 8))
    cycle_cpu = time.process_time() - c1
    return dict(nodes=nodes, dt=problem.dt, cycles=res.cycles, cpu_to_periodic=cpu, cpu_one_cycle=cycle_cpu), sim


def at_mid(v, field):
    z = v.z
    zm = 0.5 * (z[0] + z[-1])
    return np.array([np.interp(zm, z, row) for row in field])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default="/work/shared/reference-data")
    ap.add_argument("--out", default="docs/figures")
    ap.add_argument("--models", default="adan56,invitro")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary = {}
    for name in args.models.split(","):
        rel, sites = MODELS[name]
        path = Path(args.data) / rel
        ra, sa = run(path, "openbf")
        rb, sb = run(path, "balanced")
        rows = {}
        for s in sites:
            pa, pb = at_mid(sa[s], sa[s].pressure), at_mid(sb[s], sb[s].pressure)
            qa, qb = at_mid(sa[s], sa[s].flux), at_mid(sb[s], sb[s].flux)
            k = min(len(pa), len(pb))
            d = pb[:k] - pa[:k]
            pulse = pa.max() - pa.min()
            rows[s] = dict(
                dp_rms_pct_pulse=float(100 * np.sqrt(np.mean(d ** 2)) / pulse),
                # the mean offset (within the periodic tolerance) and the rest (the waveform)
                dp_mean_mmhg=float(np.mean(d) / tg1d.MMHG),
                dp_shape_rms_pct_pulse=float(100 * np.std(d) / pulse),
                dq_rms_pct_max=float(100 * np.sqrt(np.mean((qb[:k] - qa[:k]) ** 2)) / np.abs(qa).max()),
            )
        summary[name] = dict(openbf=ra, balanced=rb, sites=rows,
                             cpu_per_cycle_ratio=rb["cpu_one_cycle"] / ra["cpu_one_cycle"])
        print(f"{name}: {ra['nodes']} -> {rb['nodes']} nodes, dt {ra['dt']:.4e} s; one cycle "
              f"{ra['cpu_one_cycle']:.2f} -> {rb['cpu_one_cycle']:.2f} CPU s "
              f"(ratio {summary[name]['cpu_per_cycle_ratio']:.3f}); cycles {ra['cycles']} / {rb['cycles']}", flush=True)
        for s, r in rows.items():
            print(f"  {s:20s} RMS dP {r['dp_rms_pct_pulse']:.3f} % of the pulse (mean {r['dp_mean_mmhg']:+.3f} mmHg, "
                  f"the rest {r['dp_shape_rms_pct_pulse']:.3f} %), RMS dQ {r['dq_rms_pct_max']:.3f} % of max",
                  flush=True)
    (out / "balanced_mesh.json").write_text(json.dumps(summary, indent=1))
    print(f"wrote {out / 'balanced_mesh.json'}")


if __name__ == "__main__":
    main()
