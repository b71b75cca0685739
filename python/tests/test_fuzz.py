"""Fuzzing (hypothesis) of the config-file reader and of the Python-facing constructors:
whatever the input, the outcome is a value or a tg1d error (a ValueError subclass) -- never
another exception, never a crash, never NaN in a result.

The numbers of examples are kept moderate for the test suite; `TG1D_FUZZ_EXAMPLES=20000`
runs a longer campaign (see docs/validation.md)."""

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import tg1d  # noqa: E402
from tg1d import config  # noqa: E402

N = int(os.environ.get("TG1D_FUZZ_EXAMPLES", "150"))
EXAMPLE = Path(tg1d.__file__).parent / "examples" / "spec7.toml"

weird_floats = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-320, -1.0, 1e308, float("nan"), float("inf")]),
)
values = st.one_of(
    weird_floats,
    st.integers(min_value=-(10**20), max_value=10**20),
    st.text(max_size=8),
    st.booleans(),
    st.lists(weird_floats, max_size=5),
)


def _mutate(doc, data):
    """Delete, replace or add keys in a parsed config."""
    for _ in range(data.draw(st.integers(0, 4))):
        section = data.draw(st.sampled_from(sorted(doc)))
        table = doc[section]
        if not isinstance(table, dict) or not table:
            doc[section] = data.draw(values)
            continue
        key = data.draw(st.sampled_from(sorted(table)))
        action = data.draw(st.sampled_from(["delete", "replace", "add"]))
        if action == "delete":
            del table[key]
        elif action == "replace":
            table[key] = data.draw(values)
        else:
            table[data.draw(st.text(min_size=1, max_size=6))] = data.draw(values)
    return doc


@settings(max_examples=N, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.data())
def test_config_reader_never_fails_badly(tmp_path_factory, data):
    import tomllib

    d = tmp_path_factory.mktemp("cfg")
    for f in EXAMPLE.parent.glob("*.csv"):
        shutil.copy(f, d / f.name)
    doc = tomllib.loads(EXAMPLE.read_text())
    doc = _mutate(doc, data)
    try:
        cfg = config.parse(doc, d / "fuzz.toml")
        cfg.build_problem()
        cfg.build_observations()
        cfg.estimate_kwargs()
    except tg1d.Tg1dError:
        pass  # a clear error (a ValueError subclass)


arrays = st.one_of(
    weird_floats,
    st.lists(weird_floats, min_size=0, max_size=12),
    st.lists(st.floats(0.1, 2.0), min_size=3, max_size=12),
    st.text(max_size=3),
    st.none(),
)


@settings(max_examples=N, deadline=None, suppress_health_check=list(HealthCheck))
@given(
    length=weird_floats,
    n=st.one_of(st.integers(-3, 40), weird_floats),
    area0=arrays,
    beta=st.one_of(st.none(), weird_floats),
    beta0=st.one_of(st.none(), arrays),
    beta1=weird_floats,
)
def test_vessel_constructor_never_fails_badly(length, n, area0, beta, beta0, beta1):
    try:
        v = tg1d.Vessel(length=length, n_elements=n, area0=area0, beta=beta, beta0=beta0, beta1=beta1)
    except tg1d.Tg1dError:
        return
    assert np.all(np.isfinite(v.z)) and np.all(v.beta0 > 0)


@settings(max_examples=N, deadline=None, suppress_health_check=list(HealthCheck))
@given(t=arrays, q=arrays, dt=weird_floats, n_steps=st.one_of(st.integers(-2, 300), weird_floats),
       kind=st.sampled_from(["Flux", "Pressure", "Area"]))
def test_problem_constructor_never_fails_badly(t, q, dt, n_steps, kind):
    v = tg1d.Vessel(length=1.0, n_elements=8, area0=0.7, beta=2e5)
    try:
        inlet = getattr(tg1d, kind)(t, q)
        p = tg1d.Problem(v, inlet, tg1d.NonReflecting(), dt=dt, n_steps=n_steps)
        sim = p.simulate()
    except tg1d.Tg1dError:
        return
    assert np.all(np.isfinite(sim.area)) and np.all(np.isfinite(sim.flux))


@settings(max_examples=N, deadline=None, suppress_health_check=list(HealthCheck))
@given(z=arrays, t=arrays, area=arrays, flux=arrays, wa=st.one_of(weird_floats, arrays), wq=weird_floats)
def test_observations_constructor_never_fails_badly(z, t, area, flux, wa, wq):
    try:
        o = tg1d.Observations(z=z, t=t, area=area, flux=flux, weight_area=wa, weight_flux=wq)
    except tg1d.Tg1dError:
        return
    assert o.area.shape == o.flux.shape


NET_EXAMPLE = Path(tg1d.__file__).parent / "examples" / "bifurcation.toml"


def _tables(doc, prefix=()):
    """Every (path, table) of a parsed TOML document, arrays of tables included."""
    out = []
    for k, v in doc.items():
        if isinstance(v, dict):
            out.append((prefix + (k,), v))
            out += _tables(v, prefix + (k,))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for i, x in enumerate(v):
                out.append((prefix + (k, i), x))
                out += _tables(x, prefix + (k, i))
    return out


@settings(max_examples=N, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.data())
def test_network_config_reader_never_fails_badly(tmp_path_factory, data):
    """The network form (tg1d.netconfig): keys deleted, replaced or added at every depth give a
    problem or a clear error (a Tg1dError, i.e. a ValueError), never another exception."""
    import tomllib

    d = tmp_path_factory.mktemp("netcfg")
    for f in NET_EXAMPLE.parent.glob("bifurcation_obs_*.csv"):
        shutil.copy(f, d / f.name)
    shutil.copytree(NET_EXAMPLE.parent / "boileau_bifurcation", d / "boileau_bifurcation")
    doc = tomllib.loads(NET_EXAMPLE.read_text())
    for _ in range(data.draw(st.integers(1, 4))):
        tables = _tables(doc)
        _, table = data.draw(st.sampled_from(tables))
        action = data.draw(st.sampled_from(["delete", "replace", "add"]))
        if table and action != "add":
            key = data.draw(st.sampled_from(sorted(table)))
            if action == "delete":
                del table[key]
            else:
                table[key] = data.draw(st.one_of(values, st.lists(st.text(max_size=8), max_size=3)))
        else:
            table[data.draw(st.text(min_size=1, max_size=6))] = data.draw(values)
    try:
        cfg = config.parse(doc, d / "fuzz.toml")
        cfg.build_problem()
        cfg.build_observations()
        cfg.estimate_kwargs()
    except tg1d.Tg1dError:
        pass
