"""Visco-elastic (Kelvin-Voigt) walls from Python (docs/model.md section 14): the coefficient as
a Vessel argument and a parameter, its gradient against central differences on a single vessel
and on a network, saving and reloading, errors, and openBF's visco-elastic keys."""

from __future__ import annotations

import pickle
import sys
from pathlib import Path

import numpy as np
import pytest

import tg1d

sys.path.insert(0, str(Path(__file__).resolve().parent))
import test_network as tn  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


def viscous(v: tg1d.Vessel, gamma) -> tg1d.Vessel:
    kw = dict(nodes=v.z, area0=v.area0, alpha=v.alpha, friction=v.friction, density=v.density,
              external_pressure=v.external_pressure, wall_viscosity=gamma)
    if v.beta is not None:
        kw["beta"] = v.beta
    else:
        kw.update(beta0=v.beta0, beta1=v.beta1)
    return tg1d.Vessel(**kw)


def test_the_coefficient_is_a_vessel_argument_saved_and_reloaded():
    v = tg1d.Vessel(length=4.0, n_elements=20, area0=1.0, beta=1e5, wall_viscosity=300.0)
    assert v.wall_viscosity.shape == (21,) and np.all(v.wall_viscosity == 300.0)
    assert "wall_viscosity=300" in repr(v)
    field = np.linspace(100.0, 200.0, 21)
    w = tg1d.Vessel(length=4.0, n_elements=20, area0=1.0, beta=1e5, wall_viscosity=field)
    assert np.array_equal(w.wall_viscosity, field)
    for x in (v, w):
        assert tg1d.Vessel.from_json(x.to_json()) == x
        assert pickle.loads(pickle.dumps(x)) == x
    e = tg1d.Vessel(length=4.0, n_elements=20, area0=1.0, beta=1e5)
    assert e.wall_viscosity is None and e != tg1d.Vessel(length=4.0, n_elements=20, area0=1.0, beta=1e5,
                                                         wall_viscosity=0.0)


@pytest.mark.parametrize("bad, words", [(-1.0, "must be finite and >= 0"), (np.nan, "must be finite and >= 0"),
                                        (np.ones(5), r"has shape \(5,\) but the mesh has 21 nodes")])
def test_bad_coefficients_are_refused_naming_it(bad, words):
    with pytest.raises(tg1d.InputError, match=words) as err:
        tg1d.Vessel(length=4.0, n_elements=20, area0=1.0, beta=1e5, wall_viscosity=bad)
    assert "wall_viscosity" in str(err.value)


def test_single_vessel_gradient_matches_central_differences(spec7, obs33):
    p = spec7.with_params()  # a copy
    v = viscous(p.vessel, 40.0 * (1.0 + 0.3 * np.sin(p.vessel.z)))
    pv = tg1d.Problem(v, p.inlet, p.outlet, dt=p.dt, n_steps=p.n_steps)
    # the coefficient acts
    assert abs(pv.misfit(obs33).J - p.misfit(obs33).J) > 1e-3 * p.misfit(obs33).J
    J, g = pv.gradient(obs33, wrt=["wall_viscosity", "beta"])
    assert g["wall_viscosity"].shape == (v.n_nodes,)
    g0 = v.wall_viscosity
    d = np.exp(-((v.z - 2.5) / 0.6) ** 2) * g0  # a smooth bump of the field
    h = 1e-3

    def J_at(s):
        return pv.with_params(wall_viscosity=g0 + s * d).misfit(obs33).J

    fd = (8 * (J_at(h) - J_at(-h)) - (J_at(2 * h) - J_at(-2 * h))) / (12 * h)
    assert float(g["wall_viscosity"] @ d) == pytest.approx(fd, rel=1e-6)
    # an elastic vessel has no coefficient: the error says how to get one
    with pytest.raises(tg1d.InputError, match=r"elastic.*wall_viscosity="):
        p.gradient(obs33, wrt=["wall_viscosity"])


def test_network_gradient_by_name_matches_central_differences():
    net = tn.bifurcation("static")
    vessels = {name: net.vessels[name] for name in net.names}
    vessels["p"] = viscous(vessels["p"], 3.0)
    vessels["c1"] = viscous(vessels["c1"], np.linspace(1.0, 4.0, vessels["c1"].n_nodes))
    vnet = tg1d.Network(vessels=vessels, junctions=net.junctions, inlets=net.inlets, outlets=net.outlets)
    problem = tg1d.Problem(vnet, dt=tn.DT, n_steps=tn.N_STEPS)
    obs = tn.obs_for(problem)
    _, every = problem.gradient(obs)
    assert {"p.wall_viscosity", "c1.wall_viscosity"} <= set(every) and "c2.wall_viscosity" not in every
    _, g = problem.gradient(obs, wrt=["c1.wall_viscosity"])
    x0 = np.array(problem.get_param("c1.wall_viscosity"), dtype=float)
    for idx in (3, 6):
        h = 1e-3 * np.max(x0)

        def J_at(s):
            x = x0.copy()
            x[idx] += s * h
            return problem.with_params(**{"c1.wall_viscosity": x}).misfit(obs).J

        fd = (8 * (J_at(1) - J_at(-1)) - (J_at(2) - J_at(-2))) / (12 * h)
        assert g["c1.wall_viscosity"][idx] == pytest.approx(fd, rel=1e-6)


def test_openbf_visco_elastic_keys_are_read(tmp_path):
    src = REPO / "tests" / "data" / "openbf"
    text = (src / "ibif.yaml").read_text()
    assert "    h0: 0.9e-3" in text
    for f in src.iterdir():
        if f.is_file() and f.name != "ibif.yaml":
            (tmp_path / f.name).write_bytes(f.read_bytes())
    (tmp_path / "ibif.yaml").write_text(text.replace("    h0: 0.9e-3", "    h0: 0.9e-3\n    visco-elastic: true"))
    p = tg1d.load_openbf(tmp_path / "ibif.yaml", n_cycles=1)
    viscous_names = [n for n in p.network.names if p.network.vessels[n].wall_viscosity is not None]
    assert viscous_names == ["parent"]
    r_si = np.sqrt(p.network.vessels["parent"].area0 / np.pi) / 100.0
    assert p.network.vessels["parent"].wall_viscosity == pytest.approx((0.6 + 0.00075 / r_si) * 1e3, rel=1e-12)
    (tmp_path / "ibif.yaml").write_text(text.replace("    h0: 0.9e-3", "    h0: 0.9e-3\n    phi: 1.0\n    Cv: 1.0"))
    with pytest.raises(tg1d.InputError, match="one of them"):
        tg1d.load_openbf(tmp_path / "ibif.yaml", n_cycles=1)
