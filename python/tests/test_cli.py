"""The command line: `tg1d demo --json --out DIR` and `tg1d run CONFIG.toml`; the config reader."""

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import tg1d
import tg1d.examples
from tg1d import cli, config

ROW_KEYS = {"sections", "instants", "beta_estim", "J_rel", "explained", "J_fine", "nit", "nfev"}


def run_cli(*args, cwd=None):
    # the console script installed beside this interpreter (the same environment), else -m
    exe = Path(sys.executable).parent / ("tg1d.exe" if os.name == "nt" else "tg1d")
    cmd = [str(exe), *args] if exe.exists() else [sys.executable, "-m", "tg1d", *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, timeout=300)


def test_demo_json(tmp_path):
    out = tmp_path / "demo"
    r = run_cli("demo", "--json", "--out", str(out))
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)  # stdout is exactly one JSON object
    assert set(doc) == {"rows", "beta_true"}
    assert doc["beta_true"] == 1.87e5
    assert [(row["sections"], row["instants"]) for row in doc["rows"]] == [tuple(s) for s in tg1d.SAMPLINGS]
    for row in doc["rows"]:
        assert ROW_KEYS <= set(row)
        assert abs(row["beta_estim"] - 1.87e5) < 1e-3 * 1.87e5
        assert row["explained"] == pytest.approx(1 - np.sqrt(row["J_rel"]))
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert len(pngs) == 4, pngs
    assert all((out / p).stat().st_size > 1000 for p in pngs)
    assert "truth" in r.stderr  # progress on stderr


def test_demo_table_in_process(tmp_path, capsys):
    assert cli.main(["demo", "--out", str(tmp_path), "--no-figures"]) == 0
    text = capsys.readouterr().out
    for head in ("sections", "instants", "beta_estim", "J_rel", "1-sqrt(J_rel)", "J_fine", "iterations", "evaluations"):
        assert head in text
    assert (tmp_path / "demo.json").exists() and (tmp_path / "table.txt").exists()


def test_run_shipped_example(tmp_path):
    cfg = tmp_path / "spec7.toml"
    src = tg1d.examples.SPEC7.parent
    for f in ("spec7.toml", "inlet_flux.csv", "outlet_pressure.csv", "observations.csv"):
        shutil.copy(src / f, tmp_path / f)
    r = run_cli("run", str(cfg), "--json", cwd=tmp_path)  # outputs go to the current directory
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    beta = doc["estimate"]["params"]["beta"]
    assert abs(beta - 1.87e5) < 1e-3 * 1.87e5
    out = tmp_path / "tg1d-run-out"
    for f in ("result.json", "result.npz", "simulation.npz", "summary.json", "fit_at_sections.png"):
        assert (out / f).exists(), f
    res = tg1d.load_result(out / "result")
    assert res.problem.vessel.beta == pytest.approx(beta)
    # the progress on stderr: the end of the global scan ("auto": one parameter), then the
    # iterations
    scan = [l for l in r.stderr.splitlines() if l.startswith("tg1d: estimate: global scan: ")]
    # ("auto" on one component: 16 points, tests/test_estimate.py)
    assert len(scan) == 1 and "global scan: 16 points (0 failed) in " in scan[0], r.stderr
    assert r.stderr.index(scan[0]) < r.stderr.index("  iteration 1:")


def test_run_example_in_place(tmp_path, capsys):
    # the shipped file, read where it is installed, output redirected
    assert cli.main(["run", str(tg1d.examples.SPEC7), "--out", str(tmp_path)]) == 0
    assert "beta" in capsys.readouterr().out


def write(tmp_path, text):
    p = tmp_path / "c.toml"
    p.write_text(text)
    return p


BASE = """
[vessel]
length = 2.0
n_elements = 32
area0 = 0.785
beta = 1.87e5
[inlet]
type = "flux"
t = [0.0, 0.01]
values = [0.0, 1.0]
[outlet]
type = "nonreflecting"
[time]
dt = 1e-5
n_steps = 100
"""


def test_config_minimal(tmp_path):
    c = config.load(write(tmp_path, BASE))
    p = c.build_problem()
    assert p.n_steps == 100 and p.vessel.n_elements == 32
    assert c.build_observations() is None and c.estimate_kwargs() is None


@pytest.mark.parametrize("text,key,fix", [
    (BASE.replace("length = 2.0", "lenght = 2.0"), "vessel.lenght", "did you mean `length`"),
    (BASE + "\n[outptu]\n", "outptu", "did you mean [output]"),
    (BASE.replace("n_steps = 100", ""), "time.n_steps", "add n_steps"),
    (BASE.replace('type = "flux"', 'type = "flow"'), "inlet.type", "use one of"),
    (BASE.replace("dt = 1e-5", "dt = -1e-5"), "time.dt", "> 0"),
    (BASE.replace("dt = 1e-5", 'dt = "fast"'), "time.dt", "number"),
    (BASE.replace("beta = 1.87e5", "beta = 1.87e5\nbeta0 = 3e5"), "vessel.beta", "exactly one"),
    (BASE + "\n[estimate]\n[estimate.params]\nbeta = [1e4, 2e6]\n", "estimate", "needs observations"),
    (BASE.replace('values = [0.0, 1.0]', 'values = [0.0, 1.0]\nfile = "x.csv"'), "inlet.file", "either"),
])
def test_config_errors_name_the_key(tmp_path, text, key, fix):
    with pytest.raises(config.ConfigError) as e:
        config.load(write(tmp_path, text))
    msg = str(e.value)
    assert f"`{key}`" in msg and fix in msg, msg
    assert isinstance(e.value, tg1d.InputError) and isinstance(e.value, ValueError)


def test_config_bad_files(tmp_path):
    text = BASE + '\n[observations]\nfile = "nope.csv"\n'
    with pytest.raises(config.ConfigError, match=r"`observations.file`.*does not exist"):
        config.load(write(tmp_path, text))
    (tmp_path / "obs.csv").write_text("t,z,area,flux\n0,0.5,0.785,0\n0,0.5,0.785,0\n")
    with pytest.raises(config.ConfigError, match="appears twice"):
        config.load(write(tmp_path, BASE + '\n[observations]\nfile = "obs.csv"\n'))
    with pytest.raises(config.ConfigError, match="not valid TOML"):
        config.load(write(tmp_path, "[vessel\n"))
    text = BASE + '\n[observations]\nfile = "obs.csv"\n[estimate]\n[estimate.params]\nbetta = [1, 2]\n'
    (tmp_path / "obs.csv").write_text("t,z,area,flux\n0,0.5,0.785,0\n")
    with pytest.raises(config.ConfigError, match=r"`estimate.params.betta`.*did you mean `beta`"):
        config.load(write(tmp_path, text))


def test_cli_reports_errors(tmp_path):
    r = run_cli("run", str(write(tmp_path, BASE.replace("n_elements = 32", "n_elements = 1"))))
    assert r.returncode == 1 and "n_elements" in r.stderr


def test_demo_without_matplotlib(tmp_path, capsys, monkeypatch):
    from tg1d import plots

    monkeypatch.setattr(plots, "available", lambda: False)
    assert cli.main(["demo", "--json", "--out", str(tmp_path)]) == 0
    cap = capsys.readouterr()
    assert "matplotlib is not installed" in cap.err
    assert set(json.loads(cap.out)) == {"rows", "beta_true"}
    assert not list(tmp_path.glob("*.png"))


def test_run_an_openbf_network(tmp_path):
    """``tg1d run MODEL.yaml``: an openBF model simulated, per-vessel arrays and a summary."""
    model = Path(__file__).resolve().parents[2] / "tests" / "data" / "openbf" / "ibif.yaml"
    from tg1d.cli import main

    out = tmp_path / "net"
    assert main(["run", str(model), "--cycles", "1", "--out", str(out), "--json"]) == 0
    data = np.load(out / "simulation.npz")
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["vessels"]) == 3
    for name in summary["vessels"]:
        area = data[f"{name}.area"]
        assert area.shape == (data["t"].size, data[f"{name}.z"].size) and np.all(area > 0)
    assert main(["run", str(model), "--cycles", "1", "--out", str(out), "--sites", "nope"]) == 1


def test_demo_bifurcation_json(tmp_path):
    """``tg1d demo --bifurcation``: Boileau 2015 test 4 to its periodic state, against 3-D, with
    the numbers of docs/junction-gap.md (its *base* run) and the benchmark's FV scores beside."""
    out = tmp_path / "bif"
    t0 = time.perf_counter()
    r = run_cli("demo", "--bifurcation", "--json", "--out", str(out))
    seconds = time.perf_counter() - t0
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["case"] == "boileau2015_aortic_bifurcation" and doc["converged"] and doc["last_change"] < 1e-6
    assert doc["n_elements"] == {"aorta": 42, "iliac_L": 42, "iliac_R": 42}  # as junction_gap.py
    base = {"aorta_mid": (0.453, 0.914), "junction": (0.472, 1.156), "iliac_mid": (0.479, 0.573)}
    fv = {"aorta_mid": (0.454, 0.912), "junction": (0.483, 1.107), "iliac_mid": (0.509, 0.542)}
    for site, (p, q) in base.items():
        e = doc["sites"][site]
        assert e["tg1d"]["P_rms"] == pytest.approx(p, abs=1.5e-3), site
        assert e["tg1d"]["Q_rms"] == pytest.approx(q, abs=1.5e-3), site
        assert (e["fv"]["P_rms"], e["fv"]["Q_rms"]) == fv[site]
        assert e["tg1d"]["P_max"] > e["tg1d"]["P_rms"] and e["tg1d"]["Q_max"] > e["tg1d"]["Q_rms"]
    assert seconds < 40  # the whole command, figure included (about 5 s; the run itself 0.6 s)
    assert (out / "bifurcation.png").stat().st_size > 1000
    assert json.loads((out / "bifurcation.json").read_text())["sites"] == doc["sites"]
    cyc = np.load(out / "bifurcation_cycle.npz")
    assert cyc["t"].shape == (1100,) and cyc["junction.Q_ml_s"].shape == (1100,)
    assert not (out / "demo.json").exists()  # the SPEC 7 demo did not run


def test_demo_bifurcation_table_and_option_errors(tmp_path, capsys):
    assert cli.main(["demo", "--bifurcation", "--no-figures", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "aortic bifurcation" in text and "junction" in text and "Q RMS % of max" in text
    assert (tmp_path / "bifurcation.txt").read_text().strip() in text
    assert cli.main(["demo", "--bifurcation", "--noise", "0.01", "--out", str(tmp_path)]) == 1
    assert "--noise" in capsys.readouterr().err


def test_the_bifurcation_data_ship_with_the_package():
    from tg1d import bifurcation

    d = bifurcation.load_data()
    assert d["t"].size == 1001 and d["t"][-1] == 1.1 and d["q"][-1] == d["q"][0] and d["t_ref"].size == 1100
    assert np.mean(d["q"][:-1]) == pytest.approx(7.9853, abs=1e-3)   # params.json: mean inflow
    assert set(d["ref"]) == set(bifurcation.SITES)
    size = sum(f.stat().st_size for f in bifurcation.DATA.iterdir())
    assert size < 100_000


def test_the_bifurcation_run_is_deterministic():
    from tg1d import bifurcation

    a, b = bifurcation.run(), bifurcation.run()
    assert a["errors"] == b["errors"] and a["changes"] == b["changes"] and a["cycles"] == b["cycles"] == 11
    for s in bifurcation.SITES:
        assert a["model"][s][1].tobytes() == b["model"][s][1].tobytes()
    with pytest.raises(tg1d.InputError, match="`dt`.*does not divide 1 ms"):
        bifurcation.run(dt=3e-4)


# -- network configurations (tg1d.netconfig) ----------------------------------------------------

NET = """
[vessels.a]
length = 1.0
n_elements = 10
area0 = 0.8
beta0 = 3e5
[vessels.b]
length = 0.8
n_elements = 8
area0 = 0.5
beta0 = 4e5
[vessels.c]
length = 0.7
n_elements = 7
area0 = 0.4
beta0 = 4.5e5
[[junctions]]
parents = ["a"]
children = ["b", "c"]
pressure = "static"
[inlets.a]
type = "flux"
t = [0.0, 0.002, 0.004, 0.006, 0.01]
values = [0.0, 10.0, 4.0, 0.0, 0.0]
[outlets.b]
type = "windkessel"
r1 = 1500.0
c = 3e-5
r2 = 2e4
[outlets.c]
type = "reflection"
rt = 0.3
[time]
dt = 2e-5
n_steps = 400
"""

OBS_B = "t,z,area,flux\n0.002,0.4,,1.0\n0.004,0.4,,2.0\n0.006,0.4,,1.5\n"


def test_network_config_builds_the_network_of_the_python_api(tmp_path):
    c = config.load(write(tmp_path, NET))
    assert c.is_network and c.sites == ["a", "b", "c"]
    p = c.build_problem()
    v = lambda length, n, a0, b0: tg1d.Vessel(length=length, n_elements=n, area0=a0, beta0=b0)
    net = tg1d.Network(
        vessels={"a": v(1.0, 10, 0.8, 3e5), "b": v(0.8, 8, 0.5, 4e5), "c": v(0.7, 7, 0.4, 4.5e5)},
        junctions=[tg1d.Junction(parents=["a"], children=["b", "c"], pressure="static")],
        inlets={"a": tg1d.Flux([0.0, 0.002, 0.004, 0.006, 0.01], [0.0, 10.0, 4.0, 0.0, 0.0])},
        outlets={"b": tg1d.Windkessel(r1=1500.0, c=3e-5, r2=2e4), "c": tg1d.Reflection(rt=0.3)},
    )
    assert p == tg1d.Problem(net, dt=2e-5, n_steps=400)
    assert c.build_observations() is None and c.estimate_kwargs() is None
    # observations per vessel (pressure in the fifth column), dotted and quoted parameter names
    (tmp_path / "b.csv").write_text(OBS_B)
    (tmp_path / "a.csv").write_text("t,z,area,flux,pressure\n0.003,0.5,,,2000\n0.005,0.5,,,1500\n")
    text = NET + """
[[observations]]
vessel = "b"
file = "b.csv"
[[observations]]
vessel = "a"
file = "a.csv"
weight_pressure = 1e-6
[estimate]
max_iter = 5
[estimate.params]
"b.r1" = [100.0, 5000.0]
c.rt = [-0.9, 0.9]
[estimate.x0]
c.rt = 0.1
"""
    c = config.load(write(tmp_path, text))
    obs = c.build_observations()
    assert [o.vessel for o in obs] == ["b", "a"]
    assert obs[1].pressure is not None and np.all(np.isnan(obs[1].flux))
    kw = c.estimate_kwargs()
    assert set(kw["params"]) == {"b.r1", "c.rt"} and kw["x0"] == {"c.rt": 0.1} and kw["max_iter"] == 5
    res = tg1d.estimate(p, obs, **kw)
    assert res.nit >= 1 and set(res.params) == {"b.r1", "c.rt"}


OBS = '\n[[observations]]\nvessel = "b"\nfile = "b.csv"\n'
EST = '\n[estimate]\n[estimate.params]\n'


@pytest.mark.parametrize("text,key,fix", [
    (NET.replace("length = 1.0", "lenght = 1.0"), "vessels.a.lenght", "did you mean `length`"),
    (NET.replace('children = ["b", "c"]', 'children = ["b", "cc"]'), "junctions[0].children[1]", "did you mean 'c'"),
    (NET.replace('children = ["b", "c"]', 'children = "b"'), "junctions[0].children", "list of vessel names"),
    (NET.replace('pressure = "static"', 'pressure = "dynamic"'), "junctions[0].pressure", "\"total\" or \"static\""),
    (NET.replace("[outlets.c]\ntype = \"reflection\"\nrt = 0.3\n", ""), "network", "no condition and no junction"),
    (NET.replace("[outlets.c]", "[outlets.d]"), "outlets.d", "is no vessel"),
    (NET.replace("rt = 0.3", "rt = 1.5"), "outlets.c.rt", "[-1, 1]"),
    (NET.replace("[inlets.a]\ntype = \"flux\"", "[inlets.a]\ntype = \"reflection\""), "inlets.a.type", "outlet condition"),
    (NET + "\n[vessel]\nlength = 1.0\n", "vessel", "single vessel"),
    (NET.replace("[time]\ndt = 2e-5\n", "[time]\n"), "time.dt", "add dt"),
    (NET.replace("[vessels.c]", "[vessels.\"c.1\"]"), "vessels.c.1", "no '.'"),
    (NET + OBS.replace('vessel = "b"\n', ""), "observations[0].vessel", "is missing"),
    (NET + OBS.replace('vessel = "b"', 'vessel = "q"'), "observations[0].vessel", "is no vessel"),
    (NET + OBS.replace('b.csv', 'far.csv'), "observations[0].file", "lie outside vessel 'b'"),
    (NET + OBS.replace('b.csv', 'late.csv'), "observations[0].file", "lie outside the run"),
    (NET + OBS + "weight_pressure = 1.0\n", "observations[0].weight_pressure", "no pressure column"),
    (NET + EST + '"b.r1" = [1.0, 2.0]\n', "estimate", "needs observations"),
    (NET + OBS + EST + '"zz.r1" = [1.0, 2.0]\n', "estimate.params.zz.r1", "is no vessel"),
    (NET + OBS + EST + '"b.rr1" = [1.0, 2.0]\n', "estimate.params.b.rr1", "did you mean `b.r1`"),
    (NET + OBS + EST + '"c.r1" = [1.0, 2.0]\n', "estimate.params.c.r1", "Windkessel"),
    (NET + OBS + EST + 'r1 = [1.0, 2.0]\n', "estimate.params.r1", "\"<vessel>.<name>\""),
    (NET + OBS + EST + '"b.r1" = [1.0, 2.0]\n[estimate.x0]\n"c.rt" = 0.1\n', "estimate.x0.c.rt", "not estimated"),
    (NET + "\n[output]\nsites = [\"a\", \"x\"]\n", "output.sites[1]", "is no vessel"),
])
def test_network_config_errors_name_the_file_and_the_key(tmp_path, text, key, fix):
    (tmp_path / "b.csv").write_text(OBS_B)
    (tmp_path / "far.csv").write_text("t,z,area,flux\n0.002,0.9,,1.0\n")
    (tmp_path / "late.csv").write_text("t,z,area,flux\n0.02,0.4,,1.0\n")
    with pytest.raises(config.ConfigError) as e:
        config.load(write(tmp_path, text))
    msg = str(e.value)
    assert f"`{key}`" in msg and fix in msg and str(tmp_path / "c.toml") in msg, msg
    assert isinstance(e.value, tg1d.InputError)


def test_run_the_shipped_network_example(tmp_path, capsys):
    """``tg1d run bifurcation.toml``: the Boileau bifurcation's iliac resistances r1 recovered
    from their twin's data (flux at the iliac midpoints, pressure at the aorta midpoint)."""
    cfg = tg1d.examples.BIFURCATION
    assert cli.main(["run", str(cfg), "--out", str(tmp_path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    est = doc["estimate"]
    assert est["success"], est["message"]
    assert est["params"]["iliac_L.r1"] == pytest.approx(1000.0, rel=1e-5)
    assert est["params"]["iliac_R.r1"] == pytest.approx(450.0, rel=1e-5)
    assert doc["vessels"] == ["aorta", "iliac_L", "iliac_R"] and doc["start"]["J_rel"] > 1e-3
    for f in ("result.json", "result.npz", "simulation.npz", "sites.png", "summary.json"):
        assert (tmp_path / f).exists(), f
    res = tg1d.load_result(tmp_path / "result")
    assert res.problem.network is not None and res.problem.get_param("iliac_R.r1") == pytest.approx(450.0, rel=1e-5)
    sim = np.load(tmp_path / "simulation.npz")
    assert sim["iliac_L.flux"].shape == (sim["t"].size, 43)
    # the openBF-only options are refused for a TOML network
    assert cli.main(["run", str(cfg), "--out", str(tmp_path), "--dt", "1e-4"]) == 1
    assert "--dt" in capsys.readouterr().err


def test_single_vessel_config_takes_a_reflection_outlet_and_pressure_data(tmp_path):
    text = BASE.replace('[outlet]\ntype = "nonreflecting"', '[outlet]\ntype = "reflection"\nrt = -0.4')
    (tmp_path / "obs.csv").write_text("t,z,area,flux,pressure\n0.0005,1.0,,,120.0\n0.0008,1.0,,0.3,\n")
    text += '\n[observations]\nfile = "obs.csv"\nweight_pressure = 0.5\n'
    c = config.load(write(tmp_path, text))
    p = c.build_problem()
    assert isinstance(p.outlet, tg1d.Reflection) and p.outlet.rt == -0.4
    o = c.build_observations()
    assert o.pressure.shape == (2, 1) and o.pressure[0, 0] == 120.0 and np.isnan(o.pressure[1, 0])
    assert o.flux[1, 0] == 0.3 and np.isnan(o.flux[0, 0])
    assert p.misfit(o).J > 0
    with pytest.raises(config.ConfigError, match=r"`outlet.rt`.*\[-1, 1\]"):
        config.load(write(tmp_path, text.replace("rt = -0.4", "rt = 2")))
    with pytest.raises(config.ConfigError, match=r"`inlet.rt`.*unknown key"):
        config.load(write(tmp_path, BASE.replace('values = [0.0, 1.0]', 'values = [0.0, 1.0]\nrt = 0.1')))
