"""The aortic bifurcation of Boileau et al. 2015 (benchmark test 4), run by ``tg1d demo --bifurcation``.

One aorta (8.6 cm) splits into two identical common iliacs (8.5 cm) with a three-element
Windkessel on each; the measured inflow (one cycle of 1.1 s) enters the aorta. The network is
run cycle after cycle to its periodic state, and the last cycle is compared with the 3-D
fluid-structure results of Xiao et al. 2014 at the aorta midpoint, the junction (the aorta's
distal end) and the iliac midpoint, with the benchmark's measures: the RMS of the pointwise
relative pressure error, and the RMS of the flow error as a percentage of the 3-D
``max |Q|``. The benchmark's own 1-D finite-volume scheme scores ``FV_VS_3D`` on them.

The data ship with the package (``tg1d/examples/boileau_bifurcation/``, 83 kB): the inflow
(1000 samples, 10 digits, and the first repeated at the period's end) and the 3-D pressure and flow at the three sites (1 ms, all digits;
the radius column and the FV files of the benchmark are not shipped, FV's scores are the
constants below, recomputed from its files in ``docs/junction-gap.md``).

The model (CGS) is the *base* case of ``docs/junction-gap.md``: ``A0 = pi Rd^2``,
``beta0 = (4/3) E h / Rd``, ``beta1 = 1/2``, ``Pext`` = the diastolic pressure
``Pd = 94666.67`` dyn/cm^2, ``rho = 1.06``, a Poiseuille profile (``Kr = 8 pi nu``,
``alpha = 1``), total pressure at the junction, ``2 round(L / 2h)`` elements per vessel for
``h = 2`` mm (42 in each: even, so that the midpoints are nodes), ``dt = 0.1`` ms.

>>> from tg1d import bifurcation
>>> run = bifurcation.run()                                 # doctest: +SKIP
>>> run["errors"]["junction"]["Q_rms"]                      # doctest: +SKIP
1.156...
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any, Callable, Dict, Optional

import numpy as np

from . import _files, _tg1d

__all__ = ["DATA", "FV_VS_3D", "SITES", "PERIOD", "load_data", "build_problem", "run", "errors", "figure"]

#: the shipped data of the case
DATA = Path(__file__).with_name("examples") / "boileau_bifurcation"
#: one cardiac cycle (s)
PERIOD = 1.1
#: the three comparison sites: name -> (vessel, where: "mid" or "end")
SITES = {"aorta_mid": ("aorta", "mid"), "junction": ("aorta", "end"), "iliac_mid": ("iliac_L", "mid")}
#: the benchmark's 1-D finite-volume scheme against 3-D (%): P RMS (relative) and Q RMS (of max |Q|)
FV_VS_3D = {
    "aorta_mid": {"P_rms": 0.454, "Q_rms": 0.912},
    "junction": {"P_rms": 0.483, "Q_rms": 1.107},
    "iliac_mid": {"P_rms": 0.509, "Q_rms": 0.542},
}

# params.json of the benchmark, in CGS
_RHO = 1.06
_NU = 0.04 / 1.06
_PD = 94666.67
_VESSELS = {  # name -> (length cm, Rd cm, beta0 = (4/3) E h / Rd dyn/cm^2)
    "aorta": (8.6, 0.86, 4.0 / 3.0 * 5.0e6 * 0.1032 / 0.86),
    "iliac_L": (8.5, 0.6, 4.0 / 3.0 * 7.0e6 * 0.072 / 0.6),
    "iliac_R": (8.5, 0.6, 4.0 / 3.0 * 7.0e6 * 0.072 / 0.6),
}
_WK = dict(r1=681.23, c=3.6664e-5, r2=31013.0, p_out=0.0)
_KPA = 1e4  # dyn/cm^2 per kPa


def load_data() -> Dict[str, np.ndarray]:
    """The shipped inflow (``t``, ``q`` in s, ml/s; 1001 samples, the last at ``t = 1.1`` s
    repeating the first) and the 3-D results (``ref``: site ->
    ``(P kPa, Q ml/s)`` on ``t_ref``, 1 ms over one cycle)."""
    inflow = np.loadtxt(DATA / "inflow.csv", delimiter=",", comments="#", skiprows=4)
    ref = np.loadtxt(DATA / "reference_3d.csv", delimiter=",", comments="#", skiprows=3)
    out: Dict[str, Any] = {"t": inflow[:, 0], "q": inflow[:, 1], "t_ref": ref[:, 0], "ref": {}}
    for k, site in enumerate(SITES):
        out["ref"][site] = (ref[:, 1 + 2 * k], ref[:, 2 + 2 * k])
    return out


def _elements(length: float, h: float) -> int:
    return 2 * max(1, int(round(length / (2.0 * h))))


def build_problem(h: float = 0.2, dt: float = 1e-4, initial: Optional[Dict[str, Any]] = None,
                  pressure: str = "total") -> "_tg1d.Problem":
    """The bifurcation as a network problem of one cycle (``round(PERIOD / dt)`` steps) with
    elements of about ``h`` cm; ``initial`` None starts at rest."""
    d = load_data()
    t, q = d["t"], d["q"]                  # one period: the last sample repeats the first
    vessels = {}
    for name, (length, rd, beta0) in _VESSELS.items():
        vessels[name] = _tg1d.Vessel(length=length, n_elements=_elements(length, h), area0=math.pi * rd * rd,
                                     beta0=beta0, beta1=0.5, alpha=1.0, friction=8.0 * math.pi * _NU,
                                     density=_RHO, external_pressure=_PD)
    net = _tg1d.Network(
        vessels=vessels,
        junctions=[_tg1d.Junction(parents=["aorta"], children=["iliac_L", "iliac_R"], pressure=pressure)],
        inlets={"aorta": _tg1d.Flux(t, q, periodic=True)},
        outlets={"iliac_L": _tg1d.Windkessel(**_WK), "iliac_R": _tg1d.Windkessel(**_WK)},
    )
    return _tg1d.Problem(net, dt=dt, n_steps=int(round(PERIOD / dt)), initial=initial)


def _mean_pressure_state(problem) -> Dict[str, Any]:
    """Every vessel at rest at the mean arterial pressure (Q_mean (R1 + R2) / 2): closer to the
    periodic state than the diastolic rest state."""
    qmean = float(np.mean(load_data()["q"][:-1]))
    p = qmean * (_WK["r1"] + _WK["r2"]) / 2.0
    out = {}
    for name, v in problem.network.vessels.items():
        a0 = np.broadcast_to(v.area0, v.z.shape)
        area = a0 * (1.0 + (p - v.external_pressure) / v.beta0) ** 2
        out[name] = (np.array(area, dtype=float), np.zeros(v.z.size))
    return out


def _site_values(sim, site: str):
    name, where = SITES[site]
    v = sim[name]
    i = v.z.size - 1 if where == "end" else v.z.size // 2
    return v.pressure[:, i], v.flux[:, i]


def run(h: float = 0.2, dt: float = 1e-4, tol: float = 1e-6, max_cycles: int = 60,
        progress: Optional[Callable[[str], None]] = None) -> Dict[str, Any]:
    """Run the bifurcation to its periodic state and compare its last cycle with 3-D.

    Cycle after cycle from the mean pressure until the pressure and flux at the three sites
    change by less than ``tol`` (of the pulse pressure and of ``max |Q|``) from one cycle to the
    next; the slow decay (the Windkessels' and the vessels' compliance, about x0.64 per cycle)
    is extrapolated geometrically (Aitken) at most three times when two successive ratios agree,
    and the run goes on until the change itself is below ``tol``. Returns a dict: ``errors``
    (site -> P_rms, Q_rms, P_max, Q_max in %), ``fv`` (:data:`FV_VS_3D`), ``cycles``,
    ``changes``, ``converged``, ``t`` and ``model`` / ``ref`` (site -> (P kPa, Q ml/s)) over the
    cycle, the mesh and step, and ``seconds``.
    """
    say = progress or (lambda s: None)
    t0 = time.perf_counter()
    problem = build_problem(h, dt)
    every = int(round(1e-3 / dt))
    if abs(every * dt - 1e-3) > 1e-9 * dt or int(round(PERIOD / dt)) % every:
        raise _tg1d.InputError(f"invalid input `dt`: {dt} does not divide 1 ms -- give e.g. 1e-4 or 5e-5")
    state = _mean_pressure_state(problem)
    prev = None
    changes = []          # change from the previous cycle, per cycle from the second one on
    clean = 0             # changes measured since the last extrapolation (decay ratios need 3)
    prev_start = None
    n_extrap = 0
    converged = False
    for cycle in range(1, max_cycles + 1):
        if clean >= 3 and n_extrap < 3 and changes[-1] > 2 * tol and prev_start is not None:
            r1, r2 = changes[-1] / changes[-2], changes[-2] / changes[-3]
            if 0.2 < r1 < 0.95 and abs(r1 - r2) < 0.05 * r1:
                f = r1 / (1.0 - r1)
                state = {n: (a + f * (a - prev_start[n][0]), q + f * (q - prev_start[n][1]))
                         for n, (a, q) in state.items()}
                n_extrap += 1
                clean = -1  # the next change compares with a cycle from before the jump
                say(f"  cycle {cycle}: start extrapolated (decay ratio {r1:.3f})")
        p = _tg1d.Problem(problem.network, dt=problem.dt, n_steps=problem.n_steps, initial=state)
        sim = p.simulate(every=every)
        cur = {s: _site_values(sim, s) for s in SITES}
        if prev is not None:
            ch = 0.0
            for s in SITES:
                (pc, qc), (pp, qp) = cur[s], prev[s]
                ch = max(ch, np.max(np.abs(pc - pp)) / np.ptp(pc), np.max(np.abs(qc - qp)) / np.max(np.abs(qc)))
            changes.append(float(ch))
            clean += 1
            say(f"  cycle {cycle}: change {ch:.2e} ({time.perf_counter() - t0:.1f} s)")
            if ch < tol:
                converged = True
                break
        prev = cur
        prev_start = state
        state = {n: (sim[n].area[-1].copy(), sim[n].flux[-1].copy()) for n in sim.names}
    d = load_data()
    n_ref = d["t_ref"].size
    model = {s: (cur[s][0][:n_ref] / _KPA, cur[s][1][:n_ref]) for s in SITES}
    return {
        "errors": errors(model, d["ref"]),
        "fv": FV_VS_3D,
        "cycles": cycle,
        "extrapolations": n_extrap,
        "changes": changes,
        "converged": converged,
        "t": d["t_ref"],
        "model": model,
        "ref": d["ref"],
        "h": h,
        "dt": dt,
        "n_elements": {n: v.n_elements for n, v in problem.network.vessels.items()},
        "seconds": time.perf_counter() - t0,
    }


def errors(model: Dict[str, Any], ref: Dict[str, Any]) -> Dict[str, Dict[str, float]]:
    """The benchmark's measures (%) per site: ``P_rms`` = RMS of ``(P - P_ref) / P_ref``,
    ``Q_rms`` = RMS of ``Q - Q_ref`` over ``max |Q_ref|``, and the maxima ``P_max``, ``Q_max``."""
    out = {}
    for s in SITES:
        (p, q), (pr, qr) = model[s], ref[s]
        qs = np.max(np.abs(qr))
        out[s] = {
            "P_rms": 100.0 * math.sqrt(np.mean(((p - pr) / pr) ** 2)),
            "Q_rms": 100.0 * math.sqrt(np.mean((q - qr) ** 2)) / qs,
            "P_max": 100.0 * float(np.max(np.abs((p - pr) / pr))),
            "Q_max": 100.0 * float(np.max(np.abs(q - qr))) / qs,
        }
    return out


def figure(result: Dict[str, Any], path: Path) -> Path:
    """Pressure and flux over the periodic cycle at the three sites, tg1d against 3-D."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    titles = {"aorta_mid": "aorta, midpoint", "junction": "junction", "iliac_mid": "iliac, midpoint"}
    fig, axes = plt.subplots(2, 3, figsize=(12, 6), sharex=True)
    t = result["t"]
    for k, s in enumerate(SITES):
        (p, q), (pr, qr) = result["model"][s], result["ref"][s]
        e, fv = result["errors"][s], result["fv"][s]
        ax = axes[0, k]
        ax.plot(t, pr, "k-", lw=2.0, alpha=0.45, label="3-D (Xiao et al. 2014)")
        ax.plot(t, p, "C0-", lw=1.0, label="tg1d")
        ax.set_title(f"{titles[s]}: P RMS {e['P_rms']:.3f} % (FV {fv['P_rms']:.3f} %)", fontsize=9)
        ax.set_ylabel("P (kPa)")
        ax = axes[1, k]
        ax.plot(t, qr, "k-", lw=2.0, alpha=0.45, label="3-D (Xiao et al. 2014)")
        ax.plot(t, q, "C0-", lw=1.0, label="tg1d")
        ax.set_title(f"Q RMS {e['Q_rms']:.3f} % of max (FV {fv['Q_rms']:.3f} %)", fontsize=9)
        ax.set_ylabel("Q (ml/s)")
        ax.set_xlabel("t in the cycle (s)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Boileau et al. 2015, test 4: aortic bifurcation, periodic cycle", fontsize=10)
    fig.tight_layout()
    path = Path(path)
    _files.savefig(fig, path, 120)
    plt.close(fig)
    return path
