"""The command line: `tg1d demo --json --out DIR` and `tg1d run CONFIG.toml`; the config reader."""

import json
import os
import shutil
import subprocess
import sys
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
    r = run_cli("run", str(cfg), "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    beta = doc["estimate"]["params"]["beta"]
    assert abs(beta - 1.87e5) < 1e-3 * 1.87e5
    out = tmp_path / "tg1d-run-out"
    for f in ("result.json", "result.npz", "simulation.npz", "summary.json", "fit_at_sections.png"):
        assert (out / f).exists(), f
    res = tg1d.load_result(out / "result")
    assert res.problem.vessel.beta == pytest.approx(beta)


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
    r = run_cli("demo", "--bifurcation", "--json", "--out", str(out))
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
    assert doc["seconds"] < 30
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
    assert d["t"].size == 1000 and d["t_ref"].size == 1100
    assert np.mean(d["q"]) == pytest.approx(7.9853, abs=1e-3)   # params.json: mean inflow
    assert set(d["ref"]) == set(bifurcation.SITES)
    size = sum(f.stat().st_size for f in bifurcation.DATA.iterdir())
    assert size < 100_000
