"""The periodic state with and without Anderson acceleration (docs/performance.md, "Anderson
acceleration of the periodic state").

    python scripts/periodic_anderson.py [--model tests/data/openbf/adan56.yaml] [--mesh openbf]
        [--tol 1,0.1,0.01] [--anderson 0,3]

Prints, per tolerance (mmHg) and Anderson memory, the cycles, the wall time, whether it
converged, and the change of the returned state over one more cycle (max |P_next - P_last| over
the kept instants and every node, mmHg): what the state is worth as a periodic state."""

import argparse
import time
from pathlib import Path

import numpy as np

import tg1d

ROOT = Path(__file__).resolve().parents[1]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default=str(ROOT / "tests" / "data" / "openbf" / "adan56.yaml"))
    ap.add_argument("--mesh", default="openbf")
    ap.add_argument("--tol", default="1,0.1,0.01")
    ap.add_argument("--anderson", default="0,3")
    ap.add_argument("--max-cycles", type=int, default=40)
    args = ap.parse_args()
    p = tg1d.load_openbf(args.model, mesh=args.mesh)
    print(f"{'tol mmHg':>8}  {'anderson':>8}  {'cycles':>6}  {'wall s':>7}  {'converged':>9}  "
          f"{'one more cycle: max|dP| mmHg':>28}", flush=True)
    for tol in [float(x) for x in args.tol.split(",")]:
        for m in [int(x) for x in args.anderson.split(",")]:
            t0 = time.perf_counter()
            r = p.periodic(tol_mmhg=tol, anderson=m, max_cycles=args.max_cycles)
            wall = time.perf_counter() - t0
            nxt = r.problem.simulate(every=r.every)
            last = r.simulation
            d = max(float(np.max(np.abs(nxt[n].pressure - last[n].pressure))) for n in r.names) / 1333.22
            print(f"{tol:8.3g}  {m:8d}  {r.cycles:6d}  {wall:7.1f}  {str(r.converged):>9}  {d:28.3g}", flush=True)


if __name__ == "__main__":
    main()
