"""A reduced ADAN56 twin (#17; the full study is scripts/twin_adan56.py, docs/twin-adan56.md):
ADAN56 on the study's coarse mesh (elements of about 1 cm here, dt = 1e-4 s), the first 0.4 s
from rest, and the distal resistances R2 of three outlets (right renal, superior mesenteric,
right internal carotid) estimated from the flow at the middle of those three vessels and the
pressure at the middle of the ascending aorta. Noise-free data from the same model: every
resistance must come back to 1e-3 relative from a start 20-30 % off."""
from pathlib import Path

import numpy as np
import pytest

import tg1d

MODEL = Path(__file__).resolve().parents[2] / "tests" / "data" / "openbf" / "adan56.yaml"
SITES = ["renal_R", "superior_mesenteric", "internal_carotid_R"]


def coarse_adan56(h, dt, n_steps):
    """ADAN56 as load_openbf reads it, on elements of about `h` cm (at least 2 per vessel; A0 and
    beta0 interpolated linearly), as scripts/twin_adan56.py `build` does."""
    net = tg1d.load_openbf(MODEL, n_cycles=1).network
    vessels = {}
    for name in net.names:
        v = net.vessels[name]
        z = np.linspace(v.z[0], v.z[-1], max(2, int(round(v.length / h))) + 1)
        vessels[name] = tg1d.Vessel(nodes=z, area0=np.interp(z, v.z, v.area0),
                                    beta0=np.interp(z, v.z, v.beta0), beta1=v.beta1,
                                    alpha=v.alpha, friction=v.friction, density=v.density,
                                    external_pressure=v.external_pressure)
    cnet = tg1d.Network(vessels=vessels, junctions=net.junctions, inlets=net.inlets,
                        outlets=net.outlets)
    return tg1d.Problem(cnet, dt=dt, n_steps=n_steps)


@pytest.mark.skipif(not MODEL.exists(), reason="tests/data/openbf/adan56.yaml not in the tree")
def test_reduced_adan56_twin_recovers_three_outlet_resistances_noise_free():
    truth = coarse_adan56(h=1.0, dt=1e-4, n_steps=4000)
    every = 40
    sim = truth.simulate(every=every)
    t = sim.t[1:]
    obs = []
    for name in SITES:
        v = sim[name]
        i = v.z.size // 2
        q = v.flux[1:, i:i + 1]
        obs.append(tg1d.Observations(z=[v.z[i]], t=t, flux=q, weight_flux=1.0 / np.ptp(q),
                                     vessel=name))
    v = sim["aortic_arch_I"]
    i = v.z.size // 2
    p = v.pressure[1:, i:i + 1]
    obs.append(tg1d.Observations(z=[v.z[i]], t=t, pressure=p, weight_pressure=1.0 / np.ptp(p),
                                 vessel="aortic_arch_I"))
    names = [f"{s}.r2" for s in SITES]
    true = np.array([float(truth.get_param(n)) for n in names])
    start = truth.with_params(**{n: f * x for n, f, x in zip(names, [1.3, 0.8, 1.2], true)})
    assert start.misfit(obs).J_rel > 1e-4          # the start is visibly off
    res = tg1d.estimate(start, obs, params={n: (0.4 * x, 2.5 * x) for n, x in zip(names, true)},
                        max_iter=100)
    est = np.array([float(res.params[n]) for n in names])
    rel = np.abs(est - true) / true
    assert rel.max() < 1e-3, dict(zip(names, rel))
