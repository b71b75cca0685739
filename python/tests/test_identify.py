"""tg1d.identifiability on single vessels and networks: shapes and names, the one-vessel network
equal to the single vessel, null directions, and standard errors against the spread of noisy
twin estimates."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import tg1d

sys.path.insert(0, str(Path(__file__).parent))
from test_network import DT, N_STEPS, bifurcation  # noqa: E402


def _twin_data(problem, every=20):
    """Flux at three nodes of every vessel, every `every` steps, from the model itself."""
    sim = problem.simulate(every=every)
    sets = []
    for name in problem.network.names:
        s = sim[name]
        idx = [s.z.size // 4, s.z.size // 2, (3 * s.z.size) // 4]
        sets.append((name, s.z[idx], sim.t[1:], s.flux[1:, idx]))
    return sets


def _obs(sets, noise_sd=0.0, seed=0):
    rng = np.random.default_rng(seed)
    return [tg1d.Observations(z=z, t=t, flux=q + noise_sd * rng.standard_normal(q.shape), vessel=n)
            for (n, z, t, q) in sets]


def test_identifiability_reports_every_field_with_names_and_sites():
    p = tg1d.Problem(bifurcation(), dt=DT, n_steps=N_STEPS)
    sets = _twin_data(p)
    id = tg1d.identifiability(p, _obs(sets), ["c1.r1", "c2.rt", "p.beta0"], noise={"flux": 0.05})
    n = 2 + p.network.vessels["p"].z.size
    assert id["names"] == ["c1.r1", "c2.rt", "p.beta0"]
    assert id["sizes"] == [1, 1, p.network.vessels["p"].z.size]
    assert id["labels"][:3] == ["c1.r1", "c2.rt", "p.beta0[0]"]
    for key in ("correlations", "covariance", "gauss_newton", "eigenvectors"):
        assert id[key].shape == (n, n)
    assert id["std_errors"].shape == (n,) and id["eigenvalues"].shape == (n,)
    assert np.all(np.diff(id["eigenvalues"]) <= 0)
    assert len(id["poorly_determined"]) == 3
    assert len(id["sites"]) == 9 and {s["vessel"] for s in id["sites"]} == {"p", "c1", "c2"}
    assert all(s["sensitivity"].shape == (n,) and s["quantity"] == "flux" for s in id["sites"])
    np.testing.assert_allclose(np.diag(id["correlations"])[np.isfinite(id["std_errors"])], 1.0, rtol=1e-12)


def test_single_vessel_identifiability_is_that_of_its_one_vessel_network():
    v = tg1d.Vessel(nodes=np.linspace(0, 10, 21), area0=3.0, beta=1e5)
    t = np.linspace(0, 0.05, 51)
    inflow = tg1d.Flux(t, 20 * np.sin(np.pi * t / 0.05) ** 2)
    wk = tg1d.Windkessel(r1=100.0, c=1e-4, r2=1e3)
    p = tg1d.Problem(v, inflow, wk, dt=2e-4, n_steps=250)
    sim = p.simulate()
    obs = tg1d.Observations(z=[5.0], t=sim.t[::25], flux=sim.flux[::25, 10:11])
    a = tg1d.identifiability(p, obs, ["beta", "r1"], noise={"flux": 0.1})
    net = tg1d.Network(vessels={"v": v}, junctions=[], inlets={"v": inflow}, outlets={"v": wk})
    pn = tg1d.Problem(net, dt=2e-4, n_steps=250)
    obs_n = tg1d.Observations(z=[5.0], t=sim.t[::25], flux=sim.flux[::25, 10:11], vessel="v")
    b = tg1d.identifiability(pn, [obs_n], ["v.beta", "v.r1"], noise={"flux": 0.1})
    np.testing.assert_array_equal(a["std_errors"], b["std_errors"])
    np.testing.assert_array_equal(a["gauss_newton"], b["gauss_newton"])


def test_bad_noise_and_names_are_input_errors():
    p = tg1d.Problem(bifurcation(), dt=DT, n_steps=N_STEPS)
    obs = _obs(_twin_data(p))
    with pytest.raises(tg1d.InputError, match="noise"):
        tg1d.identifiability(p, obs, ["c1.r1"], noise={"flow": 0.1})
    with pytest.raises(tg1d.InputError, match=r"noise\[\"flux\"\]"):
        tg1d.identifiability(p, obs, ["c1.r1"], noise={"flux": -1.0})
    with pytest.raises(tg1d.InputError, match="noise"):
        tg1d.identifiability(p, obs, ["c1.r1"], noise=0.1)
    with pytest.raises(tg1d.InputError):
        tg1d.identifiability(p, obs, ["nowhere.r1"], noise={"flux": 0.1})
    with pytest.raises(tg1d.InputError, match="params"):
        tg1d.identifiability(p, obs, [], noise={"flux": 0.1})


def test_standard_errors_match_the_spread_of_noisy_twin_estimates():
    truth = tg1d.Problem(bifurcation(), dt=DT, n_steps=N_STEPS)
    sets = _twin_data(truth)
    qmax = max(np.abs(q).max() for (_, _, _, q) in sets)
    sd = 0.01 * qmax
    names = ["c1.r1", "c2.rt"]
    true = np.array([float(truth.get_param(n)) for n in names])
    id = tg1d.identifiability(truth, _obs(sets), names, noise={"flux": sd})
    se = id["std_errors"]
    assert np.all(np.isfinite(se)) and np.all(se > 0)
    start = truth.with_params(**{"c1.r1": 1.3 * true[0], "c2.rt": 0.6 * true[1]})
    est = []
    for seed in range(12):
        res = tg1d.estimate(start, _obs(sets, sd, seed),
                            params={"c1.r1": (100.0, 1e4), "c2.rt": (-0.9, 0.9)})
        est.append([float(res.params["c1.r1"]), float(res.params["c2.rt"])])
    est = np.array(est)
    z = (est - true) / se
    spread = est.std(axis=0, ddof=1)
    print("standard errors", se, "spread over seeds", spread, "max |z|", np.abs(z).max(axis=0))
    # the spread of 12 estimates estimates the standard error within about +-40 % (chi^2, 11
    # dof); about 95 % of the estimates fall within two standard errors (over 40 seeds the
    # spread of z is 0.91 and 1.10; seed 10 gives a 4.3-sigma rt, a true minimum of its data)
    assert np.all(spread / se < 1.6) and np.all(se / spread < 1.6)
    assert np.mean(np.abs(z) < 2.0) >= 0.75


def test_clinical_values_add_rows_with_their_own_noise():
    """Cuff values, a mean flow and a flow split are rows of the analysis: each is a site named by
    what it is, and with them no standard error grows (more data, H larger)."""
    p = tg1d.Problem(bifurcation(), dt=DT, n_steps=N_STEPS)
    sets = _twin_data(p)
    sim = p.simulate()
    t_end = DT * N_STEPS
    win = (0.1 * t_end, 0.95 * t_end)
    pp = sim["p"].pressure
    clinical = [
        tg1d.CuffPressure(z=0.5, t_window=win, systolic=float(pp.max()), diastolic=float(pp.min()),
                          weight_systolic=1e-3, weight_diastolic=1e-3, vessel="p"),
        tg1d.MeanFlow(z=0.4, t_window=win, value=2.0, weight=0.5, vessel="c1"),
        tg1d.FlowSplit(z=0.2, reference_z=0.5, t_window=win, fraction=0.6, weight=3.0, vessel="c1",
                       reference_vessel="p"),
    ]
    names = ["c1.r1", "c1.r2", "c2.rt"]
    noise = {"flux": 0.05, "pressure": 50.0, "split": 0.01}
    base = tg1d.identifiability(p, _obs(sets), names, noise=noise)
    more = tg1d.identifiability(p, _obs(sets) + clinical, names, noise=noise)
    assert [s["quantity"] for s in more["sites"][len(base["sites"]):]] == [
        "systolic", "diastolic", "mean_flow", "flow_split"]
    assert [s["vessel"] for s in more["sites"][len(base["sites"]):]] == ["p", "p", "c1", "c1"]
    assert np.all(more["std_errors"] <= base["std_errors"] * (1 + 1e-9))
    assert not np.array_equal(more["gauss_newton"], base["gauss_newton"])
    with pytest.raises(tg1d.InputError, match='unknown key "cuff".*"split"'):
        tg1d.identifiability(p, _obs(sets), names, noise={"cuff": 1.0})
