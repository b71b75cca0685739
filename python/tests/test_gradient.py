"""The adjoint gradient against central differences computed through Python."""

import numpy as np
import pytest

import tg1d


def cd(f, h):
    return (f(h) - f(-h)) / (2 * h)


def test_beta(spec7, obs33):
    J, g = spec7.gradient(obs33, wrt=["beta"])
    b = spec7.vessel.beta
    h = 1e-6 * b
    fd = cd(lambda s: spec7.with_params(beta=b + s).misfit(obs33).J, h)
    assert float(g["beta"]) == pytest.approx(fd, rel=1e-6)


def test_area0_direction(spec7, obs33):
    _, g = spec7.gradient(obs33, wrt=["area0"])
    z = spec7.vessel.z
    a0 = spec7.vessel.area0
    d = np.exp(-((z - 2.0) / 0.4) ** 2) * a0  # a smooth bump
    h = 1e-7
    fd = cd(lambda s: spec7.with_params(area0=a0 + s * d).misfit(obs33).J, h)
    assert float(g["area0"] @ d) == pytest.approx(fd, rel=1e-5)


def test_area0_direction_beta0_vessel(truth, obs33):
    # on a vessel built with beta0, area0 moves alone (beta0 fixed)
    p = truth.estimation_problem(2.5e5)
    v = p.vessel
    v0 = tg1d.Vessel(nodes=v.z, area0=v.area0, beta0=v.beta0, beta1=0.5, friction=v.friction)
    p0 = tg1d.Problem(v0, p.inlet, p.outlet, dt=p.dt, n_steps=p.n_steps)
    _, g = p0.gradient(obs33, wrt=["area0", "beta0"])
    rng = np.random.default_rng(1)
    d = rng.standard_normal(v.z.size) * 1e-3
    h = 1e-4

    def J_area(s):
        vv = tg1d.Vessel(nodes=v.z, area0=v.area0 + s * d, beta0=v.beta0, beta1=0.5, friction=v.friction)
        return tg1d.Problem(vv, p.inlet, p.outlet, dt=p.dt, n_steps=p.n_steps).misfit(obs33).J

    assert float(g["area0"] @ d) == pytest.approx(cd(J_area, h), rel=1e-5)
    db = rng.standard_normal(v.z.size) * v.beta0 * 1e-3

    def J_beta0(s):
        vv = tg1d.Vessel(nodes=v.z, area0=v.area0, beta0=v.beta0 + s * db, beta1=0.5, friction=v.friction)
        return tg1d.Problem(vv, p.inlet, p.outlet, dt=p.dt, n_steps=p.n_steps).misfit(obs33).J

    assert float(g["beta0"] @ db) == pytest.approx(cd(J_beta0, 1e-3), rel=1e-5)


def test_inlet_samples(spec7, obs33):
    _, g = spec7.gradient(obs33, wrt=["inlet"])
    t, q = spec7.inlet.t, spec7.inlet.q
    rng = np.random.default_rng(7)
    d = rng.standard_normal(q.size)
    h = 1e-4

    def J(s):
        inlet = tg1d.Flux(t, q + s * d)
        return tg1d.Problem(spec7.vessel, inlet, spec7.outlet, dt=spec7.dt, n_steps=spec7.n_steps).misfit(obs33).J

    assert float(g["inlet"] @ d) == pytest.approx(cd(J, h), rel=1e-6)
    # with_params does the same through the core
    fd2 = cd(lambda s: spec7.with_params(inlet=q + s * d).misfit(obs33).J, h)
    assert float(g["inlet"] @ d) == pytest.approx(fd2, rel=1e-6)


@pytest.mark.parametrize("name,rel", [("alpha", 1e-6), ("friction", 1e-4)])
def test_scalars(spec7, obs33, name, rel):
    _, g = spec7.gradient(obs33, wrt=[name])
    x = float(spec7.get_param(name))
    h = 1e-5 * x
    fd = cd(lambda s: spec7.with_params(**{name: x + s}).misfit(obs33).J, h)
    assert float(g[name]) == pytest.approx(fd, rel=rel)


def test_snapshot_buffer_reuse_and_release_change_nothing(spec7, truth, obs33):
    # the thread keeps its last gradient's snapshot buffer for the next one: a buffer holding
    # another problem's states, or a fresh one after a release, gives the same bits
    other = truth.estimation_problem(3.1e5)
    J0, g0 = spec7.gradient(obs33, wrt=["beta", "area0"])
    _, g_other = other.gradient(obs33, wrt=["beta", "area0"])
    assert float(g_other["beta"]) != float(g0["beta"])
    J1, g1 = spec7.gradient(obs33, wrt=["beta", "area0"])
    assert tg1d.release_snapshot_buffer() is None
    J2, g2 = spec7.gradient(obs33, wrt=["beta", "area0"])
    tg1d.release_snapshot_buffer()
    tg1d.release_snapshot_buffer()  # nothing held: a no-op
    for J, g in [(J1, g1), (J2, g2)]:
        assert J == J0
        assert float(g["beta"]) == float(g0["beta"])
        assert np.array_equal(g["area0"], g0["area0"])
