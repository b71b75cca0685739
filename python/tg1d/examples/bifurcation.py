"""A small bifurcation with RCR Windkessel outlets and a periodic inflow, from rest: the
example of ``Problem.periodic`` (docs/validation-networks.md).

``python -m tg1d.examples.bifurcation`` runs it to the periodic state and prints the
per-vessel table.
"""

from __future__ import annotations

import numpy as np

import tg1d

#: the cardiac cycle (s) and the time step (s): 8000 steps per cycle
PERIOD = 0.8
DT = 1e-4


def _vessel(length: float, n_elements: int, area0: float, beta0: float) -> tg1d.Vessel:
    z = np.linspace(0.0, length, n_elements + 1)
    return tg1d.Vessel(nodes=z, area0=area0 * (1.0 - 0.1 * z / length), beta0=beta0, friction=0.8)


def inflow(scale: float = 1.0) -> tg1d.Flux:
    """One cycle of inflow (cm^3/s), periodic: a systolic pulse over a mean flow."""
    t = np.linspace(0.0, PERIOD, 81)
    s = np.where(t < 0.3, np.sin(np.pi * t / 0.3), 0.0)
    return tg1d.Flux(t, scale * (5.0 + 20.0 * s**2), periodic=True)


def bifurcation() -> tg1d.Problem:
    """A parent ``p`` and two children ``c1``, ``c2`` with RCR outlets, at rest."""
    net = tg1d.Network(
        vessels={"p": _vessel(10.0, 20, 0.8, 1.5e6), "c1": _vessel(8.0, 16, 0.45, 1.8e6),
                 "c2": _vessel(7.0, 15, 0.4, 2.0e6)},
        junctions=[tg1d.Junction(parents=["p"], children=["c1", "c2"])],
        inlets={"p": inflow()},
        outlets={"c1": tg1d.Windkessel(r1=2000.0, c=3e-5, r2=3.0e4),
                 "c2": tg1d.Windkessel(r1=2200.0, c=2.5e-5, r2=3.5e4)},
    )
    return tg1d.Problem(net, dt=DT, n_steps=round(PERIOD / DT))


def main() -> None:
    res = bifurcation().periodic(tol_mmhg=0.5, progress=True)
    print(res.table())


if __name__ == "__main__":  # pragma: no cover
    main()
