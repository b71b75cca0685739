"""``Problem.periodic``: the run to the periodic state (docs/model.md section 9).

A bifurcation with Windkessels converges; its state restarted for one more cycle changes by less
than the tolerance; the per-vessel diagnostics are those computed by hand from the cycles; a
single vessel gives bitwise the cycles run by hand; progress, callback and every misuse.
"""

import doctest
import json

import numpy as np
import pytest

import tg1d
from tg1d.examples.bifurcation import DT, PERIOD, bifurcation, inflow

MMHG = 1333.22


def _vessel(length, n, area0, beta0):
    z = np.linspace(0.0, length, n + 1)
    return tg1d.Vessel(nodes=z, area0=area0, beta0=beta0, friction=0.8)


@pytest.fixture(scope="module")
def bif():
    problem = bifurcation()
    return problem, problem.periodic(tol_mmhg=0.5, max_cycles=40)


def test_a_bifurcation_reaches_the_periodic_state(bif):
    problem, res = bif
    assert res.converged and res.status == "converged"
    assert 3 <= res.cycles < 40
    assert (res.period, res.steps_per_cycle, res.every) == (PERIOD, 8000, 80)
    assert res.tol_mmhg == 0.5 and res.rtol is None
    assert res.names == ["p", "c1", "c2"]
    assert set(res.initial) == {"p", "c1", "c2"}
    for name, (a, q) in res.initial.items():
        assert a.shape == q.shape == (problem.network.vessels[name].z.size,)
    sim = res.simulation
    assert isinstance(sim, tg1d.NetworkSimulation) and sim.t.size == 101
    assert res.changes.shape == res.cycle_seconds.shape == (res.cycles,)
    assert res.seconds == pytest.approx(res.cycle_seconds.sum())
    for name, r in res.report.items():
        assert r["dp_max_mmhg"] < 0.5 and r["ratio"] < 1 and r["met_at"] is not None
        assert r["dp_rms_mid_mmhg"] <= r["dp_max_mmhg"]
        h = r["history"]["dp_max_mmhg"]
        assert h.shape == (res.cycles,) and np.isnan(h[0]) and np.all(np.diff(h[1:]) < 0)
        assert r["rate"] < 1 and r["cycles_to_go"] == 0
    assert res.slowest in res.names and res.limiting in res.names
    assert "periodic after" in res.message and res.slowest in res.message
    assert "vessel" in str(res) and res.slowest in res.table(limit=1)
    assert repr(res).startswith("PeriodicResult(status=\"converged\"")
    res.check_converged()  # no error


def test_the_state_restarted_changes_by_less_than_the_tolerance(bif):
    problem, res = bif
    again = tg1d.Problem(problem.network, dt=problem.dt, n_steps=res.steps_per_cycle,
                         initial=res.initial)
    assert again == res.problem
    nxt = again.simulate(every=res.every)
    for name in res.names:
        d = np.abs(nxt[name].pressure - res.simulation[name].pressure).max()
        assert d < 0.5 * MMHG, (name, d / MMHG)


def test_per_vessel_diagnostics_are_those_computed_by_hand():
    """Three separate vessels: "slow" drains into a Windkessel of ten cycles, "fast" into one
    of a fraction of a cycle, "still" has no inflow."""
    t = np.linspace(0.0, PERIOD, 81)
    net = tg1d.Network(
        vessels={"fast": _vessel(6.0, 12, 0.5, 1.5e6), "slow": _vessel(6.0, 12, 0.5, 1.5e6),
                 "still": _vessel(5.0, 10, 0.4, 1.5e6)},
        inlets={"fast": inflow(0.5), "slow": inflow(0.5),
                "still": tg1d.Flux(t, np.zeros_like(t), periodic=True)},
        outlets={"fast": tg1d.Windkessel(r1=1500.0, c=2e-6, r2=3e4),
                 "slow": tg1d.Windkessel(r1=1500.0, c=2.7e-4, r2=3e4),
                 "still": tg1d.Windkessel(r1=1500.0, c=1e-5, r2=3e4)},
    )
    problem = tg1d.Problem(net, dt=DT, n_steps=8000)
    res = problem.periodic(tol_mmhg=2.0, max_cycles=4, every=100)
    assert res.status == "max_cycles" and not res.converged and res.cycles == 4
    # the cycles by hand, each from the end of the one before
    sims, p = [], problem
    for _ in range(4):
        s = p.simulate(every=100)
        sims.append(s)
        p = tg1d.Problem(net, dt=DT, n_steps=8000,
                         initial={n: (s[n].area[-1], s[n].flux[-1]) for n in net.names})
    for name in net.names:
        h = res.report[name]["history"]
        for c in range(1, 4):
            d = np.abs(sims[c][name].pressure - sims[c - 1][name].pressure)
            assert h["dp_max_mmhg"][c] == d.max() / MMHG
            mid = sims[c][name].z.size // 2
            assert h["dp_rms_mid_mmhg"][c] == pytest.approx(np.sqrt(np.mean(d[:, mid] ** 2)) / MMHG,
                                                             rel=1e-12)
        r = res.report[name]
        d = np.abs(sims[3][name].pressure - sims[2][name].pressure)
        k, i = np.unravel_index(np.argmax(d), d.shape)
        assert (r["dp_node"], r["dp_z"], r["dp_t"]) == (i, sims[3][name].z[i], sims[3].t[k])
    assert res.report["still"]["met_at"] == 2 and res.report["still"]["dp_max_mmhg"] < 1e-9
    assert res.report["fast"]["met_at"] is not None
    assert res.report["slow"]["met_at"] is None
    assert res.limiting == res.slowest == "slow"
    slow = res.report["slow"]
    assert 0.5 < slow["rate"] < 1
    assert slow["ratio"] * slow["rate"] ** slow["cycles_to_go"] < 1
    assert slow["ratio"] * slow["rate"] ** (slow["cycles_to_go"] - 1) >= 1
    table = res.table()
    assert table.index("\nslow") < table.index("\nfast") < table.index("\nstill")
    assert "... 2 more vessels" in res.table(limit=1)
    with pytest.raises(tg1d.NotPeriodicError, match=r"vessel 'slow'.*max_cycles") as e:
        res.check_converged()
    assert (e.value.vessel, e.value.cycles, e.value.tol) == ("slow", 4, 2.0)
    assert e.value.change == pytest.approx(slow["dp_max_mmhg"])
    with pytest.raises(tg1d.NotPeriodicError, match="more cycles"):
        problem.periodic(tol_mmhg=2.0, max_cycles=4, every=100, require_converged=True)


def _single(n_steps=4000):
    dt = PERIOD / n_steps
    t = np.arange(n_steps + 1) * dt
    s = np.where(t < 0.3, np.sin(np.pi * t / 0.3), 0.0)
    q = 5.0 + 20.0 * s**2
    q[-1] = q[0]
    v = tg1d.Vessel(length=12.0, n_elements=30, area0=0.7, beta0=1.5e6, friction=0.8)
    return tg1d.Problem(v, tg1d.Flux(t, q, periodic=True),
                        tg1d.Windkessel(r1=2000.0, c=4e-5, r2=2.5e4), dt=dt, n_steps=n_steps)


def test_a_single_vessel_is_bitwise_the_cycles_run_by_hand():
    problem = _single()
    res = problem.periodic(tol_mmhg=None, rtol=1e-3, every=40)
    assert res.converged and res.names == ["vessel"]
    # by hand: the relative change of the start state, max(|dA| / A0, |dQ| / max |Q|)
    p, a0 = problem, problem.vessel.area0
    for cycle in range(1, res.cycles + 1):
        s = p.simulate(every=40)
        a_s, q_s = (p.initial if p.initial is not None else (a0, np.zeros_like(a0)))
        qmax = max(np.abs(s.flux).max(), 1e-300)
        ch = max(np.max(np.abs(s.area[-1] - a_s) / a0), np.max(np.abs(s.flux[-1] - q_s) / qmax))
        assert res.changes[cycle - 1] == ch
        p = tg1d.Problem(problem.vessel, problem.inlet, problem.outlet, dt=problem.dt,
                         n_steps=problem.n_steps, initial=(s.area[-1], s.flux[-1]))
    assert isinstance(res.simulation, tg1d.Simulation)
    for x in ("area", "flux", "pressure", "t"):
        assert np.array_equal(getattr(res.simulation, x), getattr(s, x))
    a, q = res.initial
    assert np.array_equal(a, s.area[-1]) and np.array_equal(q, s.flux[-1])
    assert res.problem == p


def test_progress_line_and_callback(capsys):
    problem = bifurcation()
    seen = []
    res = problem.periodic(tol_mmhg=0.5, progress=True, callback=seen.append)
    err = capsys.readouterr().err
    assert "tg1d: periodic: cycle 1/50: max |dP| -- (first cycle)" in err
    assert f"cycle {res.cycles}/50: max |dP| " in err
    assert [s["cycle"] for s in seen] == list(range(1, res.cycles + 1))
    assert np.isnan(seen[0]["dp_max_mmhg"]) and seen[-1]["converged"]
    assert seen[-1]["dp_max_mmhg"] == pytest.approx(max(r["dp_max_mmhg"] for r in res.report.values()))
    assert set(seen[0]) == {"cycle", "max_cycles", "vessel", "dp_max_mmhg", "rel", "ratio",
                            "converged", "accelerated", "seconds", "elapsed"}

    def stop(info):
        if info["cycle"] == 2:
            raise StopIteration

    res = problem.periodic(tol_mmhg=0.5, callback=stop)
    assert (res.status, res.cycles, res.converged) == ("stopped", 2, False)
    assert "stopped" in res.message

    def boom(info):
        raise RuntimeError("from the callback")

    with pytest.raises(RuntimeError, match="from the callback"):
        problem.periodic(callback=boom)


def test_anderson_gives_a_better_periodic_state_in_fewer_cycles(bif):
    problem, plain = bif
    infos = []
    res = problem.periodic(tol_mmhg=0.5, max_cycles=40, anderson=3, callback=infos.append)
    assert res.converged and res.anderson == 3 and res.fallbacks == 0 and plain.anderson == 0
    assert res.cycles <= plain.cycles
    acc = [i["accelerated"] for i in infos]
    assert any(acc) and not acc[-1]
    for name in res.names:
        h = res.report[name]["history"]["accelerated"]
        assert h.dtype == bool and h.tolist() == acc
    # each state restarted for one more cycle: Anderson's changes far less than the plain one's
    # (0.032 against 0.217 mmHg when written)
    def one_more(r):
        nxt = r.problem.simulate(every=r.every)
        return max(np.abs(nxt[n].pressure - r.simulation[n].pressure).max() for n in r.names)
    assert 5 * one_more(res) < one_more(plain) < 0.5 * MMHG
    # a tight tolerance: far fewer cycles
    tight = [problem.periodic(tol_mmhg=1e-4, max_cycles=200, anderson=m, every=800) for m in (0, 3)]
    assert all(r.converged for r in tight)
    assert 2 * tight[1].cycles <= tight[0].cycles, [r.cycles for r in tight]


def test_misuse_and_failures_are_typed_errors():
    problem = bifurcation()
    assert issubclass(tg1d.NotPeriodicError, tg1d.Tg1dError)
    assert issubclass(tg1d.NotPeriodicError, ValueError)
    for kw, match in [
        ({"tol": 1.0}, r"no keyword 'tol'.*tol_mmhg"),
        ({"max_cycles": 0}, "max_cycles.*at least 1"),
        ({"max_cycles": None}, "max_cycles"),
        ({"tol_mmhg": None}, "both None"),
        ({"tol_mmhg": -1.0}, "tol_mmhg.*> 0"),
        ({"rtol": float("nan")}, "rtol.*> 0"),
        ({"every": 0}, "every.*at least 1"),
        ({"callback": 3}, "callback.*callable"),
        ({"progress": "yes"}, "progress"),
        ({"anderson": -1}, "anderson.*non-negative"),
        ({"anderson": 21}, "anderson.*at most 20"),
    ]:
        with pytest.raises(tg1d.InputError, match=match):
            problem.periodic(**kw)
    net = problem.network
    t = np.linspace(0.0, PERIOD, 81)
    # a non-periodic inlet; two conditions of different periods; a cycle that is no whole
    # number of steps
    vs, js, outs = net.vessels, net.junctions, net.outlets
    q = net.inlets["p"]
    bad = tg1d.Network(vessels=vs, junctions=js, inlets={"p": tg1d.Flux(q.t, q.q)}, outlets=outs)
    with pytest.raises(tg1d.InputError, match=r"vessel 'p' start \(z = 0\) flux.*not periodic"):
        tg1d.Problem(bad, dt=DT, n_steps=8000).periodic()
    outs2 = dict(outs)
    outs2["c2"] = tg1d.Pressure([0.0, 0.5, 1.0], [0.0, 100.0, 0.0], periodic=True)
    bad = tg1d.Network(vessels=vs, junctions=js, inlets=net.inlets, outlets=outs2)
    with pytest.raises(tg1d.InputError, match=r"c2.*period 1 s.*0.8 s"):
        tg1d.Problem(bad, dt=DT, n_steps=8000).periodic()
    with pytest.raises(tg1d.InputError, match=r"dt.*not a whole number.*T/2667"):
        tg1d.Problem(net, dt=3e-4, n_steps=100).periodic()
    # a state error in a cycle keeps its class and says which cycle
    big = tg1d.Network(vessels=vs, junctions=js, inlets={"p": tg1d.Flux(t, 200 * q.q, periodic=True)},
                       outlets=outs)
    done = []
    with pytest.raises(tg1d.Tg1dError, match="cycle [0-9]+ of the run to the periodic state") as e:
        tg1d.Problem(big, dt=DT, n_steps=8000).periodic(callback=done.append)
    # the cycle that failed: the one after the last completed
    assert type(e.value) is not tg1d.Tg1dError and e.value.cycle == len(done) + 1
    assert f"cycle {len(done) + 1} of the run" in str(e.value)
    with pytest.raises(tg1d.InputError, match="inlet flux.*not periodic"):
        v = tg1d.Vessel(length=5.0, n_elements=10, area0=0.5, beta0=1e6)
        tg1d.Problem(v, tg1d.Flux(t, 1 + 0 * t), tg1d.NonReflecting(), dt=1e-4, n_steps=10).periodic()


def test_the_docstring_example_runs():
    # the example of Problem.periodic (its docstring; the stub repeats it)
    finder = doctest.DocTestFinder()
    tests = finder.find(tg1d.Problem.periodic, "Problem.periodic", globs={"tg1d": tg1d})
    assert tests and tests[0].examples
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    for t in tests:
        runner.run(t)
    assert runner.failures == 0


def test_cli_periodic(tmp_path, capsys):
    from pathlib import Path

    from tg1d.cli import main

    model = Path(__file__).resolve().parents[2] / "tests" / "data" / "openbf" / "ibif.yaml"
    out = tmp_path / "per"
    rc = main(["run", str(model), "--periodic", "--tol-mmhg", "50", "--out", str(out), "--json"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "tg1d: periodic: cycle 1/50" in cap.err
    summary = json.loads(cap.out)
    per = summary["periodic"]
    assert per["converged"] and per["cycles"] >= 2
    assert {r["vessel"] for r in per["vessels"]} == set(summary["vessels"])
    state = np.load(out / "periodic_state.npz")
    assert set(state.files) == {f"{n}.{x}" for n in summary["vessels"] for x in ("area", "flux")}
    # restart from it: no longer far from periodic
    rc = main(["run", str(model), "--periodic", "--tol-mmhg", "50", "--initial",
               str(out / "periodic_state.npz"), "--out", str(tmp_path / "again"), "--json"])
    again = json.loads(capsys.readouterr().out)["periodic"]
    assert rc == 0 and again["cycles"] == 2
    assert max(r["dp_max_mmhg"] for r in again["vessels"]) < 50
    # the cap: exit status 3, outputs written, the table on stdout
    rc = main(["run", str(model), "--periodic", "--tol-mmhg", "1e-6", "--max-cycles", "2",
               "--out", str(tmp_path / "cap")])
    cap = capsys.readouterr()
    assert rc == 3 and "no periodic state" in cap.err and "not periodic after 2 cycles" in cap.out
    assert (tmp_path / "cap" / "periodic_state.npz").exists()
    assert main(["run", str(model), "--periodic", "--cycles", "3", "--out", str(out)]) == 1
    assert "--max-cycles" in capsys.readouterr().err


def test_estimation_on_the_periodic_state_recovers_a_resistance(tmp_path):
    """``estimate(..., periodic=True)``: data of the truth's periodic cycle, a start 30 % off from
    rest; every run from the periodic state of its own parameters, the gradient through it
    (docs/model.md section 9); the counts, the result saved and loaded; misuses named."""
    problem = bifurcation()
    one = tg1d.Problem(problem.network, dt=problem.dt, n_steps=8000)
    truth = one.periodic(tol_mmhg=None, rtol=1e-10, anderson=5, max_cycles=200)
    assert truth.converged
    sim = truth.simulation
    obs = []
    for name in sim.names:
        s = sim[name]
        i = s.z.size // 2
        obs.append(tg1d.Observations(z=[s.z[i]], t=sim.t[1:], flux=s.flux[1:, i:i + 1], vessel=name))
    r2 = float(one.get_param("c1.r2"))
    start = one.with_params(**{"c1.r2": 1.3 * r2})
    res = tg1d.estimate(start, obs, params={"c1.r2": (0.3 * r2, 3 * r2)}, periodic=True)
    assert res.success, res.message
    assert float(res.params["c1.r2"]) == pytest.approx(r2, rel=1e-6)
    assert res.periodic_cycles >= res.nfev and res.periodic_sweeps >= res.njev
    path = tmp_path / "fit.json"
    res.save(path)
    back = tg1d.load_result(path)
    assert back.periodic_cycles == res.periodic_cycles and back.periodic_sweeps == res.periodic_sweeps
    with pytest.raises(tg1d.InputError, match="restart_every.*periodic"):
        tg1d.estimate(start, obs, params={"c1.r2": (0.3 * r2, 3 * r2)}, periodic=True, restart_every=1)
    with pytest.raises(tg1d.InputError, match="n_steps.*8000"):
        two = tg1d.Problem(problem.network, dt=problem.dt, n_steps=16000)
        tg1d.estimate(two, obs, params={"c1.r2": (0.3 * r2, 3 * r2)}, periodic=True)
    with pytest.raises(tg1d.InputError, match="periodic_rtol"):
        tg1d.estimate(start, obs, params={"c1.r2": (0.3 * r2, 3 * r2)}, periodic=True, periodic_rtol=0.5)


def test_standard_errors_through_the_periodic_state_match_the_spread_of_periodic_fits():
    """``identifiability(..., periodic=True)``: the analysis at the cycle from the periodic state,
    its tangents through that state. Its standard errors match the spread over seeds of noisy
    ``estimate(..., periodic=True)`` fits. (Here they are within 2.3 % of the one-cycle analysis
    at a fixed start, which describes another estimation, the start held: the columns through the
    periodic state differ little at this data, unlike the gradients of misfits far from their
    minimum, tests/tests/periodic.rs.)"""
    problem = bifurcation()
    one = tg1d.Problem(problem.network, dt=problem.dt, n_steps=8000)
    truth = one.periodic(tol_mmhg=None, rtol=1e-10, anderson=5, max_cycles=200)
    sim = truth.simulation
    names = ["c1.r2", "c2.c"]
    true = np.array([float(one.get_param(n)) for n in names])
    qmax = max(np.abs(sim[n].flux).max() for n in sim.names)
    sd = 0.01 * qmax

    def data(seed=None):
        rng = np.random.default_rng(seed)
        obs = []
        for name in sim.names:
            s = sim[name]
            i = s.z.size // 2
            q = s.flux[1:, i:i + 1].copy()
            if seed is not None:
                q += sd * rng.standard_normal(q.shape)
            obs.append(tg1d.Observations(z=[s.z[i]], t=sim.t[1:], flux=q, vessel=name))
        return obs

    per = tg1d.identifiability(one, data(), names, noise={"flux": sd}, periodic=True)
    fixed = tg1d.identifiability(truth.problem, data(), names, noise={"flux": sd})
    assert per["periodic"] and not fixed["periodic"] and isinstance(per["problem"], tg1d.Problem)
    se = per["std_errors"]
    print("SE through the periodic state", se, "at a fixed start", fixed["std_errors"])
    bounds = {n: (0.3 * t, 3.0 * t) for n, t in zip(names, true)}
    est = []
    for seed in range(40):
        res = tg1d.estimate(truth.problem, data(seed), params=bounds, periodic=True, log_scale=True)
        est.append([float(res.params[n]) for n in names])
    est = np.array(est)
    spread = est.std(axis=0, ddof=1)
    z = (est - true) / se
    print("spread over seeds", spread, "z", z)
    # the spread of 40 estimates estimates the standard error within about +-22 % (chi^2, 39
    # dof; measured 0.87 and 1.02, and over 100 seeds the linear estimates -H^-1 S^T eps, with S
    # by central differences of the periodic cycles, give 1.02 and 1.03: the first 10 seeds
    # alone give 0.46 for c1.r2, a draw of probability below 1 %); about 95 % within 2 SE
    assert np.all(spread / se < 1.33) and np.all(se / spread < 1.33)
    assert np.mean(np.abs(z) < 2.0) >= 0.85
    with pytest.raises(tg1d.InputError, match="n_steps.*8000"):
        two = tg1d.Problem(problem.network, dt=problem.dt, n_steps=16000)
        tg1d.identifiability(two, data(), names, noise={"flux": sd}, periodic=True)
