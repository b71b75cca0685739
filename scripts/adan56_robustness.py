#!/usr/bin/env python3
"""ADAN56 with every segment's stiffness and every outlet's resistances perturbed at random (#16
"robustness at scale"): each draw multiplies every vessel's beta0 field and every Windkessel's
R1 and R2 by its own factor uniform in [0.5, 1.5], runs to the periodic state (1 mmHg), and
records whether it got there, in how many cycles, or which typed error stopped it and where.

Usage:
    python scripts/adan56_robustness.py [--draws 100] [--seed 0] [--max-cycles 30]
                                        [--data /work/shared/reference-data] [--out docs/figures]

Writes OUT/adan56_robustness.json (one record per draw, and a summary).
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import tg1d


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-cycles", type=int, default=30)
    ap.add_argument("--data", default="/work/shared/reference-data")
    ap.add_argument("--out", default="docs/figures")
    a = ap.parse_args()
    path = Path(a.data) / "boileau2015_adan56_openBF" / "adan56.yaml"
    base = tg1d.load_openbf(path)
    net = base.network
    wk = [n for n in net.names if isinstance(net.outlets.get(n), tg1d.Windkessel)]
    rng = np.random.default_rng(a.seed)
    records = []
    t_all = time.time()
    for d in range(a.draws):
        values = {}
        for n in net.names:
            values[f"{n}.beta0"] = base.get_param(f"{n}.beta0") * rng.uniform(0.5, 1.5)
        for n in wk:
            for r in ("r1", "r2"):
                values[f"{n}.{r}"] = float(base.get_param(f"{n}.{r}")) * rng.uniform(0.5, 1.5)
        rec = {"draw": d}
        t0 = time.time()
        try:
            p = base.with_params(**values)
            res = p.periodic(tol_mmhg=1.0, max_cycles=a.max_cycles)
            rec.update(converged=bool(res.converged), cycles=int(res.cycles),
                       slowest=res.slowest, message=res.message)
            areas = [np.min(res.simulation[n].area / net.vessels[n].area0) for n in net.names]
            rec["min_area_ratio"] = float(np.min(areas))
        except tg1d.Tg1dError as e:
            rec.update(converged=False, error=type(e).__name__, message=str(e).splitlines()[0])
        rec["seconds"] = round(time.time() - t0, 2)
        records.append(rec)
        print(json.dumps(rec), flush=True)
    ok = [r for r in records if r.get("converged")]
    summary = {
        "draws": a.draws,
        "converged": len(ok),
        "errors": sorted({r["error"] for r in records if "error" in r}),
        "not_converged_within_cap": sum(1 for r in records if "error" not in r and not r["converged"]),
        "cycles_median": float(np.median([r["cycles"] for r in ok])) if ok else None,
        "cycles_max": max((r["cycles"] for r in ok), default=None),
        "min_area_ratio": min((r["min_area_ratio"] for r in ok), default=None),
        "seconds": round(time.time() - t_all, 1),
    }
    print(json.dumps(summary))
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "adan56_robustness.json").write_text(json.dumps({"summary": summary, "draws": records}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
