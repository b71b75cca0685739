#!/usr/bin/env python3
"""The damping and the speed of a harmonic wave in a visco-elastic tube (docs/model.md section 14)
against the dispersion relation of the linearized Kelvin-Voigt tube, and how the error falls when
h and dt are halved (docs/validation-visco.md).

A uniform tube of 80 cm, A0 = 1 cm^2, beta0 = 2e5 dyn/cm^2, beta1 = 1/2 (c0 = 316.2 cm/s),
rho = 1, no friction, a non-reflecting outlet; the inflow q(t) = min(t / 0.1 s, 1) sin(w t)
(1 cm^3/s, a linear regime: u / c0 ~ 3e-3). Linearized, q_tt = c0^2 q_zz + nu q_zzt with
nu = Gamma / (rho sqrt(A0)), so that exp(i (k z - w t)) has k^2 (c0^2 - i w nu) = w^2. The flux
at 31 sites 2 cm apart (10 to 70 cm) is projected on exp(i w t) over the last 10 periods of a
run of 0.6 s + 10 periods, and k is fitted from x_{j+1} + x_{j-1} = 2 cos(k D) x_j, which holds
for the wave and its reflection from the outlet alike (the elastic non-reflecting outlet
reflects a little of a visco-elastic wave: two sites alone were off by up to 10 % at 5-10 Hz).
Reported: the decay Im(k) 40 cm (minus the elastic run's own) and the speed w / Re(k).

Usage:
    python scripts/visco_dispersion.py [--out docs/figures]

Writes OUT/visco_dispersion.json and OUT/visco_dispersion.png.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import tg1d

L, A0, B0, RHO = 80.0, 1.0, 2e5, 1.0
C0 = np.sqrt(B0 * 0.5 / RHO)
SITES = (20.0, 60.0)  # the decay is reported over their 40 cm
D_FIT = 2.0
SITES_FIT = np.arange(10.0, 70.0 + 1e-9, D_FIT)  # where the wavenumber is fitted


def t_end(f: float) -> float:
    """The run: the ramp, the travel to the far site and back, then the 10 periods measured."""
    return 0.6 + 10.0 / f


def theory(f: float, gamma: float) -> tuple:
    """(decay over the two sites, phase speed) of the linearized tube."""
    w = 2 * np.pi * f
    nu = gamma / (RHO * np.sqrt(A0))
    k = w / np.sqrt(complex(C0 * C0, -w * nu))
    return k.imag * (SITES[1] - SITES[0]), w / k.real


def projections(f: float, gamma: float, h: float, dt: float) -> np.ndarray:
    """The complex amplitude X(z) of the flux at the sites SITES_FIT."""
    n_el = int(round(L / h))
    v = tg1d.Vessel(length=L, n_elements=n_el, area0=A0, beta0=B0, beta1=0.5, alpha=1.0, friction=0.0,
                    density=RHO, wall_viscosity=gamma)
    w = 2 * np.pi * f
    T_END = t_end(f)
    ts = np.arange(0.0, T_END + 1e-3, 1e-3)
    q = np.minimum(ts / 0.1, 1.0) * np.sin(w * ts)
    n_steps = int(round(T_END / dt))
    p = tg1d.Problem(v, tg1d.Flux(ts, q), tg1d.NonReflecting(), dt=dt, n_steps=n_steps)
    sim = p.simulate(every=1)
    k0 = int(round((T_END - 10.0 / f) / dt))
    t = sim.t[k0:n_steps]
    idx = np.rint(SITES_FIT / h).astype(int)
    return 2.0 * np.mean(sim.flux[k0:n_steps][:, idx] * np.exp(1j * w * t)[:, None], axis=0)


def wavenumber(x: np.ndarray) -> complex:
    """k from equally spaced amplitudes: any sum a exp(i k z) + b exp(-i k z) (the wave and its
    reflection) has x_{j+1} + x_{j-1} = 2 cos(k D) x_j; least squares for cos(k D)."""
    c = np.sum(np.conj(x[1:-1]) * (x[2:] + x[:-2])) / (2.0 * np.sum(np.abs(x[1:-1]) ** 2))
    k = np.arccos(complex(c)) / D_FIT
    return k if k.real > 0 else -k


def measure(f: float, gamma: float, h: float, dt: float) -> dict:
    k_el = wavenumber(projections(f, 0.0, h, dt))
    k_ve = wavenumber(projections(f, gamma, h, dt))
    dz = SITES[1] - SITES[0]
    decay = (k_ve.imag - k_el.imag) * dz
    w = 2 * np.pi * f
    speed = w / k_ve.real
    d_th, c_th = theory(f, gamma)
    return dict(f=f, gamma=gamma, h=h, dt=dt, decay=decay, decay_theory=d_th,
                decay_rel_err=(decay - d_th) / d_th, speed=speed, speed_theory=c_th,
                speed_rel_err=(speed - c_th) / c_th, elastic_decay=k_el.imag * dz)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="docs/figures")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows = []
    for gamma in (10.0, 30.0, 100.0):
        for f in (5.0, 10.0, 20.0, 40.0):
            r = measure(f, gamma, 0.2, 1e-4)
            rows.append(r)
            print(f"Gamma {gamma:5.0f} f {f:4.0f} Hz: decay {r['decay']:.5f} (theory {r['decay_theory']:.5f}, "
                  f"rel {r['decay_rel_err']:+.2e}); speed {r['speed']:.3f} (theory {r['speed_theory']:.3f}, "
                  f"rel {r['speed_rel_err']:+.2e})", flush=True)
    refine = []
    for h, dt in ((0.4, 2e-4), (0.2, 1e-4), (0.1, 5e-5)):
        r = measure(20.0, 30.0, h, dt)
        refine.append(r)
        print(f"refinement h {h} dt {dt:g}: decay rel {r['decay_rel_err']:+.3e}, speed rel {r['speed_rel_err']:+.3e}",
              flush=True)
    wall = time.perf_counter() - t0
    (out / "visco_dispersion.json").write_text(json.dumps(dict(rows=rows, refine=refine, wall_s=wall), indent=1))
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is missing: no figure")
        return
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    fs = np.linspace(1.0, 45.0, 200)
    for gamma, col in zip((10.0, 30.0, 100.0), ("C0", "C1", "C2")):
        ax[0].plot(fs, [theory(f, gamma)[0] for f in fs], color=col, label=f"theory, Gamma = {gamma:g} g/s")
        ax[1].plot(fs, [theory(f, gamma)[1] for f in fs], color=col)
        sel = [r for r in rows if r["gamma"] == gamma]
        ax[0].plot([r["f"] for r in sel], [r["decay"] for r in sel], "o", color=col)
        ax[1].plot([r["f"] for r in sel], [r["speed"] for r in sel], "o", color=col)
    ax[0].set_xlabel("frequency (Hz)")
    ax[0].set_ylabel("ln amplitude ratio over 40 cm")
    ax[0].legend(fontsize=8)
    ax[1].axhline(C0, color="k", lw=0.5, ls="--")
    ax[1].set_xlabel("frequency (Hz)")
    ax[1].set_ylabel("phase speed (cm/s)")
    fig.suptitle("Kelvin-Voigt tube: tg1d (dots) against the linear dispersion relation (lines)")
    fig.tight_layout()
    fig.savefig(out / "visco_dispersion.png", dpi=110)
    print(f"wrote {out / 'visco_dispersion.json'} and {out / 'visco_dispersion.png'} ({wall:.1f} s)")


if __name__ == "__main__":
    main()
