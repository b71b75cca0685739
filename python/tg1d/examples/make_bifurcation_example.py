"""Regenerate the observation files of ``bifurcation.toml`` from its own model.

    python -m tg1d.examples.make_bifurcation_example [DIR]

The twin: the configuration's network with ``iliac_L.r1 = 1000`` and ``iliac_R.r1 = 450``.
Writes ``bifurcation_obs_iliac_L.csv`` and ``..._iliac_R.csv`` (flux at the iliac midpoints)
and ``bifurcation_obs_aorta.csv`` (pressure at the aorta midpoint), every 2 ms, long format
``t, z, area, flux[, pressure]`` with the values not measured left empty.
"""

import sys
from pathlib import Path

import numpy as np

from tg1d import config

TRUTH = {"iliac_L.r1": 1000.0, "iliac_R.r1": 450.0}


def write(out: Path) -> None:
    here = Path(__file__).parent
    cfg = config.parse(_without_data(here), here / "bifurcation.toml")
    truth = cfg.build_problem().with_params(**TRUTH)
    sim = truth.simulate(every=20)  # every 2 ms
    keep = slice(1, None)  # not t = 0
    for name, what in (("iliac_L", "flux"), ("iliac_R", "flux"), ("aorta", "pressure")):
        v = sim[name]
        i = v.z.size // 2
        t = sim.t[keep]
        vals = getattr(v, what)[keep, i]
        with open(out / f"bifurcation_obs_{name}.csv", "w") as f:
            f.write("t,z,area,flux" + (",pressure" if what == "pressure" else "") + "\n")
            for tk, x in zip(t, vals):
                f.write(f"{tk:.6g},{v.z[i]:.12g},,{x:.12g}\n" if what == "flux" else f"{tk:.6g},{v.z[i]:.12g},,,{x:.12g}\n")


def _without_data(here: Path) -> dict:
    """The configuration without its observations and estimation (they are what is written)."""
    doc = config.tomllib.loads((here / "bifurcation.toml").read_text())
    doc.pop("observations", None)
    doc.pop("estimate", None)
    return doc


if __name__ == "__main__":
    write(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parent)
