"""Clinical data (docs/model.md section 5.1) from Python: tg1d.CuffPressure, tg1d.MeanFlow and
tg1d.FlowSplit in the observation lists of misfit / gradient / estimate, on a single vessel
and on a bifurcation; the soft extremes against an independent NumPy evaluation; gradients
against central differences; a twin that recovers a Windkessel resistance from cuff values and
one flow waveform; pickling and typed errors."""

from __future__ import annotations

import pickle
import sys
from pathlib import Path

import numpy as np
import pytest

import tg1d

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_network import T_END, bifurcation  # noqa: E402

MMHG = tg1d.MMHG
CYCLE = 1.0
DT = 5e-5
STEPS = 40_000  # two cycles; the data are taken on the second
WINDOW = (1.0, 2.0)
SITE = 1.0  # a node of the mesh below


def aortic(r2=1.0e3):
    """A 2 cm aortic segment, half-sine systole (400 ml/s peak), RCR outlet."""
    v = tg1d.Vessel(nodes=np.linspace(0.0, 2.0, 9), area0=np.full(9, 4.0), beta0=np.full(9, 4.0e6),
                    beta1=0.5, alpha=1.1, friction=8 * np.pi * 0.04, density=1.05)
    t = np.arange(201) * 0.005
    q = np.where(t < 0.35, 400.0 * np.sin(np.pi * np.clip(t, 0, 0.35) / 0.35), 0.0)
    inlet = tg1d.Flux(t, q, periodic=True)
    outlet = tg1d.Windkessel(r1=360.0, c=1.0e-3, r2=r2, p_out=5 * MMHG)
    return tg1d.Problem(v, inlet, outlet, dt=DT, n_steps=STEPS)


def soft(p, k, dt):
    """The soft maximum of docs/model.md 5.1, written independently: trapezoid weights, a
    shifted log-sum-exp."""
    w = np.full(p.shape, dt)
    w[0] = w[-1] = 0.5 * dt
    x = k * p
    m = x.max()
    return (m + np.log(np.sum(w * np.exp(x - m))) - np.log(w.sum())) / k


@pytest.fixture(scope="module")
def truth():
    return aortic()


@pytest.fixture(scope="module")
def site_data(truth):
    sim = truth.simulate(every=1)
    i = int(np.argmin(np.abs(sim.z - SITE)))
    lo, hi = int(round(WINDOW[0] / DT)), int(round(WINDOW[1] / DT))
    p = sim.pressure[lo : hi + 1, i]
    q = sim.flux[lo : hi + 1, i]
    k = tg1d.DEFAULT_SHARPNESS
    w = np.full(q.shape, DT)
    w[0] = w[-1] = 0.5 * DT
    return dict(sys=soft(p, k, DT), dia=soft(p, -k, DT), pmax=p.max(), pmin=p.min(),
                qmean=float(np.sum(w * q) / w.sum()), sim=sim, i=i)


def cuff_of(d, **kw):
    return tg1d.CuffPressure(z=SITE, t_window=WINDOW, systolic=d["sys"], diastolic=d["dia"],
                             weight_systolic=1e-3, weight_diastolic=1e-3, **kw)


def test_the_soft_extremes_are_the_documented_formula_and_sit_inside_the_true_ones(truth, site_data):
    d = site_data
    # the core's soft values are the NumPy formula's: J vanishes to round-off at the truth
    m = truth.misfit([cuff_of(d), tg1d.MeanFlow(z=SITE, t_window=WINDOW, value=d["qmean"])])
    assert m.J < 1e-16 * (1e-3 * d["sys"]) ** 2, m.J
    # and they sit inside the true extremes, by less than a mmHg at the default sharpness
    assert 0 < d["pmax"] - d["sys"] < 1.0 * MMHG
    assert 0 < d["dia"] - d["pmin"] < 1.0 * MMHG
    # a cuff 1 mmHg off: J = 1/2 (1e-3 * 1 mmHg)^2
    off = tg1d.CuffPressure(z=SITE, t_window=WINDOW, systolic=d["sys"] + MMHG, weight_systolic=1e-3)
    assert truth.misfit(off).J == pytest.approx(0.5 * (1e-3 * MMHG) ** 2, rel=1e-8)


def test_gradients_of_the_clinical_terms_match_central_differences(site_data):
    p = aortic(r2=1.3e3)
    d = site_data
    items = [
        cuff_of(d),
        tg1d.MeanFlow(z=0.5, t_window=WINDOW, value=d["qmean"], weight=0.1),
        tg1d.FlowSplit(z=2.0, reference_z=0.0, t_window=WINDOW, fraction=0.98, weight=10.0),
    ]
    for obs in [items[0], items[1], items[2], items]:
        J, g = p.gradient(obs, wrt=["r1", "c", "r2"])
        # (a derivative far below the others, e.g. of a mean flow with respect to r1, is only
        # checked to the differences' round-off relative to the largest one)
        scale = max(abs(float(g[k]) * float(p.get_param(k))) for k in g)
        for k in ("r1", "c", "r2"):
            x = float(p.get_param(k))
            h = 1e-4 * x
            jp = p.with_params(**{k: x + h}).misfit(obs).J
            jm = p.with_params(**{k: x - h}).misfit(obs).J
            fd = (jp - jm) / (2 * h)
            assert float(g[k]) == pytest.approx(fd, rel=1e-5, abs=1e-6 * scale / x), (k, obs)


def test_a_twin_recovers_the_windkessel_resistance_from_cuff_values_and_one_flow_waveform(truth, site_data):
    d = site_data
    sim = d["sim"]
    # one flow waveform at the outlet (4D-flow plane), every 100th step of the second cycle
    rows = np.arange(int(WINDOW[0] / DT), STEPS + 1, 100)
    col = len(sim.z) - 1
    wave = tg1d.Observations(z=sim.z[[col]], t=sim.t[rows], flux=sim.flux[rows][:, [col]], weight_flux=0.01)
    obs = [wave, cuff_of(d)]
    start = aortic(r2=1.6e3)
    res = tg1d.estimate(start, obs, params={"r2": (200.0, 5000.0)})
    assert res.success, res.message
    assert float(res.params["r2"]) == pytest.approx(1.0e3, rel=1e-3)
    # the waveform alone hardly determines r2: the cuff values are what pin it
    J_w, g_w = start.gradient(wave, wrt=["r2"])
    J_c, g_c = start.gradient(cuff_of(d), wrt=["r2"])
    assert abs(float(g_c["r2"])) > 10 * abs(float(g_w["r2"]))


def test_on_a_bifurcation_clinical_data_name_their_vessels_and_their_gradient_is_exact():
    net = tg1d.Problem(bifurcation(), dt=2e-5, n_steps=400)
    win = (0.1 * T_END, 0.95 * T_END)
    obs = [
        tg1d.CuffPressure(z=0.5, t_window=win, systolic=3000.0, diastolic=100.0, weight_systolic=1e-3,
                          weight_diastolic=1e-3, vessel="p"),
        tg1d.MeanFlow(z=0.4, t_window=win, value=2.0, weight=0.5, vessel="c1"),
        tg1d.FlowSplit(z=0.2, reference_z=0.5, t_window=win, fraction=0.6, weight=3.0, vessel="c1",
                       reference_vessel="p"),
    ]
    J, g = net.gradient(obs, wrt=["c1.r2", "p.beta0"])
    x = float(net.get_param("c1.r2"))
    h = 1e-4 * x
    fd = (net.with_params(**{"c1.r2": x + h}).misfit(obs).J - net.with_params(**{"c1.r2": x - h}).misfit(obs).J) / (2 * h)
    assert float(g["c1.r2"]) == pytest.approx(fd, rel=1e-5)
    b = net.get_param("p.beta0")
    e = 1e-4
    fd = (net.with_params(**{"p.beta0": b * (1 + e)}).misfit(obs).J
          - net.with_params(**{"p.beta0": b * (1 - e)}).misfit(obs).J) / (2 * e)
    assert float(g["p.beta0"] @ b) == pytest.approx(fd, rel=1e-5)
    # a vessel-less datum on a network, an unknown vessel, an unknown reference vessel
    with pytest.raises(tg1d.InputError, match="names no vessel"):
        net.misfit([tg1d.MeanFlow(z=0.4, t_window=win, value=2.0)])
    with pytest.raises(tg1d.InputError, match="'aorta' is no vessel"):
        net.misfit([tg1d.MeanFlow(z=0.4, t_window=win, value=2.0, vessel="aorta")])
    with pytest.raises(tg1d.InputError, match="reference_vessel 'x' is no vessel"):
        net.misfit(tg1d.FlowSplit(z=0.2, reference_z=0.5, t_window=win, fraction=0.6, vessel="c1",
                                  reference_vessel="x"))
    with pytest.raises(tg1d.InputError, match="c2.*outside the vessel"):
        net.misfit([tg1d.CuffPressure(z=5.0, t_window=win, systolic=3000.0, vessel="c2")])


def test_clinical_data_pickle_compare_and_refuse_bad_values():
    items = [
        tg1d.CuffPressure(z=1.0, t_window=(0.0, 1.0), systolic=1.6e5, diastolic=np.nan, vessel="a"),
        tg1d.MeanFlow(z=0.5, t_window=(0.0, 1.0), value=80.0, weight=0.1),
        tg1d.FlowSplit(z=0.5, reference_z=1.0, t_window=(0.0, 1.0), fraction=0.3, vessel="b",
                       reference_vessel="a"),
    ]
    for c in items:
        assert pickle.loads(pickle.dumps(c)) == c
        assert repr(c).startswith(type(c).__name__)
    assert items[0].sharpness == tg1d.DEFAULT_SHARPNESS and np.isnan(items[0].diastolic)
    bad = [
        (dict(sharpness=-1.0), "sharpness"),
        (dict(t_window=(1.0, 0.5)), "t0 < t1"),
        (dict(t_window=(1.0,)), "pair"),
        (dict(systolic=np.inf), "systolic"),
        (dict(weight_diastolic=-2.0), "weight_diastolic"),
        (dict(systolic=1e4, diastolic=2e4), "below diastolic"),
    ]
    for kw, msg in bad:
        args = dict(z=1.0, t_window=(0.0, 1.0), systolic=1.6e5, diastolic=1.1e5)
        args.update(kw)
        with pytest.raises(tg1d.InputError, match=msg) as e:
            tg1d.CuffPressure(**args)
        assert isinstance(e.value, ValueError)
    with pytest.raises(tg1d.InputError, match="weight"):
        tg1d.MeanFlow(z=0.5, t_window=(0.0, 1.0), value=1.0, weight=np.nan)
    p = aortic()
    with pytest.raises(tg1d.InputError, match="second tg1d.Observations"):
        o = tg1d.Observations(z=[1.0], t=[0.1], flux=[[1.0]])
        p.misfit([o, o])
    with pytest.raises(tg1d.InputError, match="not inside the run"):
        p.misfit(tg1d.MeanFlow(z=0.5, t_window=(1.0, 9.0), value=1.0))
    with pytest.raises(tg1d.InputError, match="nothing is measured"):
        p.misfit(tg1d.MeanFlow(z=0.5, t_window=(1.0, 2.0), value=np.nan))


def _trapezoid_mean(q, dt):
    w = np.full(q.shape, dt)
    w[0] = w[-1] = 0.5 * dt
    return float(np.sum(w * q) / w.sum())


def test_a_network_estimate_takes_clinical_data():
    truth = tg1d.Problem(bifurcation(), dt=2e-5, n_steps=400)
    sim = truth.simulate(every=1)
    lo, hi = 40, 380
    win = (lo * 2e-5, hi * 2e-5)
    mean = {}
    for name, i in (("p", 7), ("c1", 5)):  # a node of each vessel
        s = sim[name]
        mean[name] = _trapezoid_mean(s.flux[lo : hi + 1, i], 2e-5)
        mean[name + "_z"] = float(s.z[i])
    split = tg1d.FlowSplit(z=mean["c1_z"], reference_z=mean["p_z"], t_window=win,
                           fraction=mean["c1"] / mean["p"], weight=100.0, vessel="c1", reference_vessel="p")
    flow = tg1d.MeanFlow(z=mean["p_z"], t_window=win, value=mean["p"], weight=1.0, vessel="p")
    assert truth.misfit([split, flow]).J < 1e-20
    start = truth.with_params(**{"c1.r1": 2500.0})
    res = tg1d.estimate(start, [split, flow], {"c1.r1": (500.0, 5000.0)})
    assert res.success, res.message
    assert float(res.params["c1.r1"]) == pytest.approx(1500.0, rel=1e-3)
