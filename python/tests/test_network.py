"""Networks from Python (docs/model.md section 9, API.md "Networks"): building, simulating,
misfit and gradient over named parameters, errors that name the vessel and the end, pickling,
the one-vessel network against the single-vessel problem, and tg1d against the independent
NumPy implementation of the network scheme (python/tests/netref.py)."""

from __future__ import annotations

import pickle
import sys
from pathlib import Path

import numpy as np
import pytest

import tg1d

sys.path.insert(0, str(Path(__file__).resolve().parent))
import netref as nr  # noqa: E402

DT = 2e-5
N_STEPS = 400
T_END = DT * N_STEPS
PEXT = 50.0


def _pulse(t):
    w = 0.5 * T_END
    return np.where((t > 0) & (t < w), np.sin(np.pi * t / w) ** 2, 0.0)


T_S = np.linspace(0.0, T_END * 1.0001, 81)
Q_S = 15.0 * _pulse(T_S)


def _vessel(length, n, a0, b0, beta1=0.5):
    z = np.linspace(0.0, length, n + 1)
    area0 = a0[0] + (a0[1] - a0[0]) * z / length
    beta0 = b0[0] + (b0[1] - b0[0]) * z / length
    return tg1d.Vessel(nodes=z, area0=area0, beta0=beta0, beta1=beta1, alpha=1.05,
                       friction=0.8, density=1.0, external_pressure=PEXT)


def bifurcation(pressure="total", reflect=0.3):
    vessels = {
        "p": _vessel(1.0, 14, (0.8, 0.72), (3.2e5, 3.4e5)),
        "c1": _vessel(0.8, 11, (0.45, 0.4), (4.0e5, 4.6e5)),
        "c2": _vessel(0.7, 9, (0.35, 0.33), (4.5e5, 4.8e5)),
    }
    return tg1d.Network(
        vessels=vessels,
        junctions=[tg1d.Junction(parents=["p"], children=["c1", "c2"], pressure=pressure)],
        inlets={"p": tg1d.Flux(T_S, Q_S)},
        outlets={"c1": tg1d.Windkessel(r1=1500.0, c=3e-5, r2=2e4, p_out=PEXT),
                 "c2": tg1d.Reflection(rt=reflect)},
    )


def obs_for(problem, seed=3):
    rng = np.random.default_rng(seed)
    out = []
    for name in problem.network.names:
        z = problem.network.vessels[name].z
        zs = np.linspace(z[0], z[-1], 4)
        ts = np.linspace(0.1, 0.99, 8) * T_END
        out.append(tg1d.Observations(z=zs, t=ts, flux=5.0 * rng.standard_normal((8, 4)),
                                     weight_flux=0.1, vessel=name))
    return out


def test_a_network_simulates_vessel_by_vessel():
    net = bifurcation()
    assert net.names == ["p", "c1", "c2"]
    assert net.junctions[0].children == ["c1", "c2"] and net.junctions[0].pressure == "total"
    assert isinstance(net.outlets["c2"], tg1d.Reflection) and net.outlets["c2"].rt == 0.3
    problem = tg1d.Problem(net, dt=DT, n_steps=N_STEPS)
    assert problem.network == net and problem.dt == DT
    sim = problem.simulate(every=10)
    assert sim.names == ["p", "c1", "c2"] and sim.t.shape == (41,)
    c1 = sim["c1"]
    assert c1.area.shape == (41, 12) and c1.z.shape == (12,)
    assert np.all(np.isfinite(c1.pressure))
    # the pulse crossed the junction, and the junction conserves mass
    qp, q1, q2 = sim["p"].flux[:, -1], sim["c1"].flux[:, 0], sim["c2"].flux[:, 0]
    assert np.max(np.abs(q1)) > 1.0
    assert np.max(np.abs(qp - q1 - q2)) <= 1e-12 * np.max(np.abs(qp))
    with pytest.raises(tg1d.InputError, match="'x' is no vessel"):
        sim["x"]


def test_network_errors_name_the_vessel_and_the_end():
    v = _vessel(1.0, 8, (0.5, 0.5), (3e5, 3e5))
    with pytest.raises(tg1d.InputError, match=r"vessel 'b' end \(z = L\).*no condition and no junction"):
        tg1d.Network(vessels={"a": v, "b": v}, junctions=[tg1d.Junction(parents=["a"], children=["b"])],
                     inlets={"a": tg1d.Flux(T_S, Q_S)})
    with pytest.raises(tg1d.InputError, match="names 'zz', which is no vessel"):
        tg1d.Network(vessels={"a": v}, inlets={"zz": tg1d.Flux(T_S, Q_S)})
    with pytest.raises(tg1d.InputError, match="list of vessel names"):
        tg1d.Junction(parents="a", children=["b"])
    with pytest.raises(tg1d.InputError, match="total.*static"):
        tg1d.Junction(parents=["a"], children=["b"], pressure="dynamic")
    with pytest.raises(tg1d.InputError, match="Problem\\(network, dt=..., n_steps=...\\)"):
        tg1d.Problem(bifurcation(), tg1d.NonReflecting(), None, DT, 10)
    problem = tg1d.Problem(bifurcation(), dt=DT, n_steps=N_STEPS)
    with pytest.raises(tg1d.InputError, match="vessel="):
        problem.misfit(tg1d.Observations(z=[0.5], t=[0.001], flux=[[1.0]]))


def test_gradient_by_name_matches_central_differences():
    problem = tg1d.Problem(bifurcation("static"), dt=DT, n_steps=N_STEPS)
    obs = obs_for(problem)
    names = ["p.beta0", "c1.r1", "c2.rt", "c1.friction", "p.inlet"]
    J, g = problem.gradient(obs, wrt=names)
    assert J == pytest.approx(problem.misfit(obs).J, rel=1e-15)
    assert g["p.beta0"].shape == (15,) and g["c1.r1"].shape == () and g["p.inlet"].shape == (81,)
    # every parameter by default
    _, every = problem.gradient(obs)
    assert set(names) <= set(every) and "c2.r1" not in every and "c1.inlet" not in every
    for name, idx in [("c1.r1", ()), ("c2.rt", ()), ("c1.friction", ()), ("p.beta0", (7,))]:
        x0 = np.array(problem.get_param(name), dtype=float)
        h = 1e-3 * np.max(np.abs(x0))

        def J_at(s):
            x = x0.copy()
            x[idx] += s * h
            return problem.with_params(**{name: x}).misfit(obs).J

        fd = (8 * (J_at(1) - J_at(-1)) - (J_at(2) - J_at(-2))) / (12 * h)
        assert g[name][idx] == pytest.approx(fd, rel=1e-6), name


def test_a_one_vessel_network_is_the_single_vessel_problem():
    v = _vessel(1.5, 20, (0.8, 0.6), (3.2e5, 4e5))
    wk = tg1d.Windkessel(r1=1500.0, c=3e-5, r2=2e4, p_out=PEXT)
    single = tg1d.Problem(v, tg1d.Flux(T_S, Q_S), wk, DT, N_STEPS)
    net = tg1d.Problem(tg1d.Network(vessels={"v": v}, inlets={"v": tg1d.Flux(T_S, Q_S)}, outlets={"v": wk}),
                       dt=DT, n_steps=N_STEPS)
    s1, s2 = single.simulate(every=7), net.simulate(every=7)
    assert np.array_equal(s1.area, s2["v"].area) and np.array_equal(s1.flux, s2["v"].flux)
    o = tg1d.Observations(z=[0.3, 1.2], t=[0.002, 0.006], flux=[[1.0, 2.0], [3.0, 4.0]])
    J1, g1 = single.gradient(o, wrt=["beta0", "r2"])
    J2, g2 = net.gradient(o, wrt=["v.beta0", "v.r2"])
    assert J1 == J2
    assert np.array_equal(g1["beta0"], g2["v.beta0"]) and np.array_equal(g1["r2"], g2["v.r2"])


def test_networks_pickle_and_save():
    problem = tg1d.Problem(bifurcation(), dt=DT, n_steps=N_STEPS, memory_budget=1 << 20)
    for obj in [problem, problem.network, problem.network.junctions[0], tg1d.Reflection(rt=-0.5)]:
        assert pickle.loads(pickle.dumps(obj)) == obj
    back = tg1d.Problem.from_json(problem.to_json())
    assert back == problem
    o = obs_for(problem)[0]
    assert pickle.loads(pickle.dumps(o)).vessel == "p"


def test_tg1d_matches_the_independent_numpy_network():
    """The same discrete model written independently from the model description (netref.py):
    a bifurcation with a Windkessel and a reflection outlet, total and static pressure."""
    for pressure in ["total", "static"]:
        net = bifurcation(pressure)
        sim = tg1d.Problem(net, dt=DT, n_steps=N_STEPS).simulate(every=N_STEPS)
        vessels = {}
        for name, v in net.vessels.items():
            vessels[name] = nr.Vessel(v.area0 if np.ndim(v.area0) else np.full(v.z.size, v.area0),
                                      v.beta0, nodes=v.z, beta1=v.beta1, alpha=v.alpha, Kr=v.friction,
                                      Pext=v.external_pressure)
        ref = nr.Network(
            vessels,
            junctions=[nr.Junction(parents=["p"], children=["c1", "c2"], pressure=pressure)],
            inlets={"p": nr.Flux(nr.Series(T_S, Q_S))},
            outlets={"c1": nr.Windkessel(1500.0, 3e-5, 2e4, PEXT), "c2": nr.Reflection(0.3)},
            rho=1.0, dt=DT,
        )
        ref.run(N_STEPS)
        state = ref.state()
        for name in net.names:
            A, Q = state[name]
            a, q = sim[name].area[-1], sim[name].flux[-1]
            assert np.max(np.abs(a - A)) <= 1e-12 * np.max(A), (pressure, name)
            assert np.max(np.abs(q - Q)) <= 1e-10 * np.max(np.abs(Q)), (pressure, name)


def test_estimate_on_a_network_recovers_a_twin():
    problem = tg1d.Problem(bifurcation("total"), dt=DT, n_steps=N_STEPS)
    truth = problem.with_params(**{"c2.rt": 0.55, "c1.friction": 1.3})
    # the truth's own flux at four sections of every vessel, every 45 steps (instants on steps,
    # sections interpolated in P1: exactly what the observation operator computes)
    sim = truth.simulate()
    steps = np.arange(1, 9) * 45
    obs = []
    for name in problem.network.names:
        s = sim[name]
        zs = np.linspace(s.z[0], s.z[-1], 4)
        q = np.array([[np.interp(z, s.z, s.flux[k]) for z in zs] for k in steps])
        obs.append(tg1d.Observations(z=zs, t=steps * DT, flux=q, vessel=name))
    # (friction is weakly determined by 8 ms of data: the default ftol stops at 1e-4 of it)
    res = tg1d.estimate(problem, obs, params={"c2.rt": (-0.9, 0.9), "c1.friction": (0.1, 5.0)},
                        ftol=1e-15, gtol=1e-12)
    assert res.success, res.message
    assert res.params["c2.rt"] == pytest.approx(0.55, rel=1e-5)
    assert res.params["c1.friction"] == pytest.approx(1.3, rel=1e-5)
    assert res.problem.network is not None
    assert res.problem.get_param("c2.rt") == pytest.approx(0.55, rel=1e-5)


DATA = Path(__file__).resolve().parents[2] / "tests" / "data" / "openbf"


def test_load_openbf_reads_the_aortic_bifurcation():
    problem = tg1d.load_openbf(DATA / "ibif.yaml", n_cycles=1)
    net = problem.network
    assert len(net) == 3 and len(net.junctions) == 1 and net.junctions[0].pressure == "static"
    assert all(isinstance(c, tg1d.Windkessel) for c in net.outlets.values())
    # openBF's 1 mm cells, CGS units
    for name in net.names:
        v = net.vessels[name]
        assert v.n_elements >= v.length / 0.1 - 1e-9
    with pytest.raises(tg1d.Tg1dError, match="no such file|not found|cannot read|does not exist"):
        tg1d.load_openbf(DATA / "missing.yaml")


def _twin_item(rt, friction, seed_steps=45):
    """A bifurcation, the flux of a twin (c2.rt = rt, c1.friction = friction) at four sections of
    every vessel, and the parameters to estimate."""
    problem = tg1d.Problem(bifurcation("total"), dt=DT, n_steps=N_STEPS)
    truth = problem.with_params(**{"c2.rt": rt, "c1.friction": friction})
    sim = truth.simulate()
    steps = np.arange(1, 9) * seed_steps
    obs = []
    for name in problem.network.names:
        s = sim[name]
        zs = np.linspace(s.z[0], s.z[-1], 4)
        q = np.array([[np.interp(z, s.z, s.flux[k]) for z in zs] for k in steps])
        obs.append(tg1d.Observations(z=zs, t=steps * DT, flux=q, vessel=name))
    return problem, obs, {"c2.rt": (-0.9, 0.9), "c1.friction": (0.1, 5.0)}


def test_estimate_batch_on_networks_is_bitwise_estimate_one_by_one(truth):
    items = [_twin_item(0.55, 1.3), _twin_item(0.1, 0.6, 40), _twin_item(-0.3, 2.0, 35)]
    items[1] = items[1] + ({"c2.rt": 0.2},)  # a start of its own
    kw = dict(max_iter=6)
    one = [tg1d.estimate(*it[:3], x0=(it[3] if len(it) > 3 else None), **kw) for it in items]
    serial = tg1d.estimate_batch(items, threads=1, **kw)
    parallel = tg1d.estimate_batch(items, threads=2, **kw)
    for k, r1 in enumerate(one):
        assert r1.nit > 0 and r1.fun < r1.history[0]
        for r in (serial[k], parallel[k]):
            assert isinstance(r, tg1d.EstimateResult) and r.problem.network is not None
            assert r.x.tobytes() == r1.x.tobytes() and r.jac.tobytes() == r1.jac.tobytes()
            assert r.history.tobytes() == r1.history.tobytes() and (r.nit, r.nfev) == (r1.nit, r1.nfev)
            assert sorted(r.params) == ["c1.friction", "c2.rt"] and r.params["c2.rt"].shape == ()
    assert serial[1].x_start[list(serial[1].names).index("c2.rt")] == 0.2
    # network and single-vessel items in one batch
    single = truth.estimation_problem(2.5e5)
    sobs = truth.observations(33, 100)
    mixed = tg1d.estimate_batch([items[0], (single, sobs, {"beta": (1e4, 2e6)})], threads=2,
                                max_iter=6, global_search="off")
    assert mixed[0].x.tobytes() == one[0].x.tobytes()
    assert mixed[1].problem.network is None and mixed[1].names == ["beta"]


def test_estimate_batch_network_errors_name_the_item_and_keep_their_attributes():
    problem, obs, params = _twin_item(0.55, 1.3)
    good = (problem, obs, params)
    with pytest.raises(tg1d.InputError, match=r"items\[1\].*'zz' is no vessel"):
        tg1d.estimate_batch([good, (problem, obs, {"zz.rt": (0.0, 0.5)})])
    with pytest.raises(tg1d.InputError, match=r"items\[1\].*obs\[0\] vessel.*'q' is no vessel"):
        tg1d.estimate_batch([good, (problem, [tg1d.Observations(z=[0.1], t=[0.001], flux=[[1.0]], vessel="q")], params)])
    with pytest.raises(tg1d.InputError, match=r"items\[1\].*x0.*'p.beta' .*not estimated|items\[1\].*x0.*not estimated"):
        tg1d.estimate_batch([good, (problem, obs, params, {"p.alpha": 1.0})])
    # a stiffness that breaks the CFL limit of vessel c1 at the start: located, in a vessel
    bad = (problem, obs, {"c1.beta0": (1e4, 1e12)}, {"c1.beta0": 1e11})
    with pytest.raises(tg1d.CflError) as e:
        tg1d.estimate_batch([good, bad], max_iter=3)
    assert str(e.value).startswith("items[1]")
    assert e.value.vessel == "c1" and isinstance(e.value.step, int) and isinstance(e.value.node, int)
    out = tg1d.estimate_batch([good, bad], max_iter=3, return_errors=True)
    assert isinstance(out[0], tg1d.EstimateResult)
    assert isinstance(out[1], tg1d.CflError) and out[1].vessel == "c1" and out[1].step == e.value.step


def test_network_estimate_calls_the_callback_and_stops_on_stop_iteration():
    problem, obs, params = _twin_item(0.55, 1.3)
    seen = []

    def cb(info):
        seen.append((info.nit, dict(info.params)))
        if info.nit >= 2:
            raise StopIteration

    res = tg1d.estimate(problem, obs, params=params, callback=cb)
    assert [s[0] for s in seen] == [1, 2] and res.nit == 2 and res.termination == "stopped"
    assert set(seen[0][1]) == {"c2.rt", "c1.friction"} and seen[0][1]["c2.rt"].shape == ()
    with pytest.raises(tg1d.InputError, match="callback"):
        tg1d.estimate(problem, obs, params=params, callback=3)


def test_misfit_gradient_estimate_and_batch_take_per_vessel_observation_lists():
    """API.md: on a network the four calls take a list of tg1d.Observations, one per measured
    vessel (area / flux / pressure, NaN = not measured); J is the sum over the sets."""
    problem = tg1d.Problem(bifurcation("static"), dt=DT, n_steps=N_STEPS)
    obs = obs_for(problem)
    zs = np.linspace(0.1, 0.6, 3)
    ts = np.linspace(0.2, 0.9, 5) * T_END
    pres = np.full((5, 3), PEXT + 500.0)
    pres[1, 2] = np.nan  # not measured
    obs.append(tg1d.Observations(z=zs, t=ts, pressure=pres, weight_pressure=1e-4, vessel="c2"))
    parts = [problem.misfit([o]).J for o in obs]
    J = problem.misfit(obs).J
    assert J == pytest.approx(sum(parts), rel=1e-13) and all(p > 0 for p in parts)
    assert problem.misfit(obs[3]).J == parts[3]  # one set alone, not in a list
    Jg, g = problem.gradient(obs, wrt=["c2.rt", "p.inlet"])
    assert Jg == pytest.approx(J, rel=1e-15) and g["c2.rt"] != 0.0
    params = {"c2.rt": (-0.9, 0.9)}
    res = tg1d.estimate(problem, obs, params=params, max_iter=2)
    assert res.history[0] == pytest.approx(J, rel=1e-15)
    (b,) = tg1d.estimate_batch([(problem, obs, params)], max_iter=2)
    assert b.x.tobytes() == res.x.tobytes() and b.history[0] == res.history[0]
    with pytest.raises(tg1d.InputError, match=r"obs\[1\].*must be a tg1d.Observations"):
        problem.misfit([obs[0], 3.0])
    with pytest.raises(tg1d.InputError, match="empty list"):
        problem.gradient([], wrt=["c2.rt"])


def test_a_shared_factor_is_a_parameter_by_name():
    problem = tg1d.Problem(bifurcation("static"), dt=DT, n_steps=N_STEPS)
    obs = obs_for(problem)
    kids = tg1d.factor("kids", ["c1.beta0", "c2.beta0"])
    assert kids == "kids=c1.beta0+c2.beta0"
    assert problem.get_param(kids) == 1.0 and problem.get_param(kids).shape == ()
    scaled = problem.with_params(**{kids: 1.1})
    for v in ("c1", "c2"):
        assert np.allclose(scaled.network.vessels[v].beta0, 1.1 * problem.network.vessels[v].beta0, rtol=1e-15)
    assert np.array_equal(scaled.network.vessels["p"].beta0, problem.network.vessels["p"].beta0)
    J, g = problem.gradient(obs, wrt=[kids, "p.beta0"])
    # the factor's gradient is the members' gradients along their values
    _, every = problem.gradient(obs, wrt=["c1.beta0", "c2.beta0"])
    via = sum(float(every[f"{v}.beta0"] @ problem.network.vessels[v].beta0) for v in ("c1", "c2"))
    assert float(g[kids]) == pytest.approx(via, rel=1e-12)
    h = 1e-4
    fd = (problem.with_params(**{kids: 1 + h}).misfit(obs).J - problem.with_params(**{kids: 1 - h}).misfit(obs).J) / (2 * h)
    assert float(g[kids]) == pytest.approx(fd, rel=1e-6)
    # estimated by name, the result keyed by the same name
    truth = problem.with_params(**{kids: 1.15})
    sim = truth.simulate(every=1)
    data = []
    for name in ("p", "c1"):
        z = problem.network.vessels[name].z
        data.append(tg1d.Observations(z=[z[len(z) // 2]], t=sim.t[20::20], flux=sim[name].flux[20::20, len(z) // 2:len(z) // 2 + 1],
                                      vessel=name))
    res = tg1d.estimate(problem, data, params={kids: (0.5, 2.0)})
    assert res.success and float(res.params[kids]) == pytest.approx(1.15, rel=1e-6)
    with pytest.raises(tg1d.InputError, match="is itself a factor"):
        problem.get_param("a=c1.beta0+b=c2.beta0")
    with pytest.raises(tg1d.InputError, match="label"):
        tg1d.factor("a=b", ["c1.beta0"])


def test_load_openbf_balanced_meshes_and_a_bad_mesh_name():
    path = Path(__file__).resolve().parents[2] / "tests" / "data" / "openbf" / "adan56.yaml"
    a = tg1d.load_openbf(path, n_cycles=1)
    b = tg1d.load_openbf(path, n_cycles=1, mesh="balanced")
    assert a.dt == b.dt and a.network.names == b.network.names
    na = sum(v.z.size for v in a.network.vessels.values())
    nb = sum(v.z.size for v in b.network.vessels.values())
    assert nb < na
    assert all(b.network.vessels[n].z.size <= a.network.vessels[n].z.size for n in a.network.names)
    with pytest.raises(tg1d.InputError, match='"openbf".*"balanced"'):
        tg1d.load_openbf(path, mesh="fine")


def test_restart_every_starts_later_runs_from_the_iterates_end_state():
    """The periodic restart (networks only): it counts its restarts, the estimate's problem starts
    from the state its last runs used (its misfit is the result's), and a single vessel refuses
    the option, naming it and the way to a one-vessel network."""
    problem = tg1d.Problem(bifurcation(), dt=DT, n_steps=N_STEPS)
    obs = obs_for(problem)
    params = {"c1.r2": (1e3, 1e5)}
    res = tg1d.estimate(problem, obs, params=params, max_iter=4, restart_every=1)
    assert 1 <= res["restarts"] <= res["nit"] + 1
    assert res["problem"].misfit(obs).J == res["fun"]
    plain = tg1d.estimate(problem, obs, params=params, max_iter=4)
    assert plain["restarts"] == 0 and plain["problem"].misfit(obs).J == plain["fun"]
    v = tg1d.Vessel(nodes=np.linspace(0, 10, 21), area0=3.0, beta=1e5)
    t = np.linspace(0, 0.05, 51)
    single = tg1d.Problem(v, tg1d.Flux(t, 20 * np.sin(np.pi * t / 0.05) ** 2),
                          tg1d.Windkessel(r1=100.0, c=1e-4, r2=1e3), dt=2e-4, n_steps=250)
    sim = single.simulate()
    o = tg1d.Observations(z=[5.0], t=sim.t[::25], flux=sim.flux[::25, 10:11])
    with pytest.raises(tg1d.InputError, match="restart_every.*one-vessel network"):
        tg1d.estimate(single, o, params={"r1": (10.0, 1e3)}, restart_every=2)


def twin_flux(truth):
    """The flux of ``truth`` at three nodes of every vessel, every 20 steps (step 0 left out)."""
    sim = truth.simulate(every=20)
    obs = []
    for name in truth.network.names:
        s = sim[name]
        idx = [s.z.size // 4, s.z.size // 2, (3 * s.z.size) // 4]
        obs.append(tg1d.Observations(z=s.z[idx], t=sim.t[1:], flux=s.flux[1:, idx], vessel=name))
    return obs


def test_log_scale_recovers_the_twin_and_a_single_vessel_refuses_it():
    problem = tg1d.Problem(bifurcation(), dt=DT, n_steps=N_STEPS)
    truth = problem.with_params(**{"c1.r2": 3.0e4})
    obs = twin_flux(truth)
    res = tg1d.estimate(problem, obs, params={"c1.r2": (1e3, 1e6)}, log_scale=True)
    assert res.success
    assert float(res.params["c1.r2"]) == pytest.approx(3.0e4, rel=1e-4)
    with pytest.raises(tg1d.InputError, match="log_scale.*one-vessel network"):
        v = tg1d.Vessel(nodes=np.linspace(0, 10, 21), area0=3.0, beta=1e5)
        t = np.linspace(0, 0.05, 51)
        single = tg1d.Problem(v, tg1d.Flux(t, 20 * np.sin(np.pi * t / 0.05) ** 2),
                              tg1d.Windkessel(r1=100.0, c=1e-4, r2=1e3), dt=2e-4, n_steps=250)
        o = tg1d.Observations(z=[5.0], t=[0.01, 0.02], flux=[[1.0], [2.0]])
        tg1d.estimate(single, o, params={"r2": (10.0, 1e4)}, log_scale=True)


def test_gauss_newton_recovers_the_twin_in_fewer_iterations_and_bad_methods_are_named():
    """``method="gauss_newton"``: the noise-free twin of a resistance and a reflection coefficient
    (scaled in its logarithm and linearly) comes back to 1e-8 in fewer iterations than L-BFGS,
    with one tangent run per component and one adjoint gradient per iteration (``njev``); an
    unknown method and the periodic restart with it are refused by name."""
    problem = tg1d.Problem(bifurcation(), dt=DT, n_steps=N_STEPS)
    truth = problem.with_params(**{"c1.r1": 1800.0, "c2.rt": 0.45})
    obs = twin_flux(truth)
    params = {"c1.r1": (100.0, 1e5), "c2.rt": (-0.9, 0.9)}
    gn = tg1d.estimate(problem, obs, params=params, method="gauss_newton", log_scale=True)
    lb = tg1d.estimate(problem, obs, params=params, log_scale=True)
    assert gn.success and lb.success
    assert float(gn.params["c1.r1"]) == pytest.approx(1800.0, rel=1e-8)
    assert float(gn.params["c2.rt"]) == pytest.approx(0.45, rel=1e-8)
    assert gn["nit"] < lb["nit"]
    assert gn["njev"] == 3 * gn["nit"]   # two tangent runs and one adjoint gradient per iteration
    with pytest.raises(tg1d.InputError, match='method.*"newton".*"lbfgs" or "gauss_newton"'):
        tg1d.estimate(problem, obs, params=params, method="newton")
    with pytest.raises(tg1d.InputError, match="restart_every.*L-BFGS"):
        tg1d.estimate(problem, obs, params=params, method="gauss_newton", restart_every=1)
