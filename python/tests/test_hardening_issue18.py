"""Issue #18, defects 4, 5, 7, 8, 9: each test failed on main before the fix (see
docs/validation.md, section 13). Ctrl-C (defect 3) is in test_hardening_interrupt.py."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import tg1d
from conftest import pulse_problem, synthetic_obs

HERE = Path(__file__).resolve().parent
T = np.linspace(0.0, 1e-3, 11)


def raises(cls, *parts):
    """pytest.raises that also checks that the message names every part."""

    class Ctx:
        def __enter__(self):
            self.ctx = pytest.raises(cls)
            self.info = self.ctx.__enter__()
            return self.info

        def __exit__(self, *exc):
            out = self.ctx.__exit__(*exc)
            msg = str(self.info.value)
            for p in parts:
                assert p in msg, f"{p!r} not in {msg!r}"
            return out

    return Ctx()


def vessel(**kw):
    args = dict(length=2.0, n_elements=8, area0=0.7, beta=1.8e5)
    args.update(kw)
    return tg1d.Vessel(**args)


# -- defect 4: out of memory is a MemoryError, not an abort ----------------------------------

OOM_CHILD = textwrap.dedent(
    """
    import json, resource, numpy as np, tg1d
    def vm():
        for line in open("/proc/self/status"):
            if line.startswith("VmSize"):
                return int(line.split()[1]) * 1024
    v = tg1d.Vessel(length=4.0, n_elements=1000, area0=np.pi * 0.25, beta=1.87e5)
    t = np.linspace(0.0, 0.01, 101)
    q = 20.0 * np.sin(np.pi * t / 0.01) ** 2
    # 75 001 states of 1 001 nodes: 0.6 GB per trajectory array, 1.2 GB of snapshots
    p = tg1d.Problem(v, tg1d.Flux(t, q, periodic=True), tg1d.NonReflecting(), dt=1e-6,
                     n_steps=75000, memory_budget=3 << 30)
    obs = tg1d.Observations(z=[1.0], t=[0.01], area=[[0.78]])
    limit = vm() + (512 << 20)
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    out = {}
    for name, f in [("simulate", lambda: p.simulate()),
                    ("gradient", lambda: p.gradient(obs, wrt=["beta"]))]:
        try:
            f()
            out[name] = "no error"
        except MemoryError as e:
            out[name] = [str(e), e.bytes]
    small = tg1d.Problem(tg1d.Vessel(length=1, n_elements=4, area0=1, beta=2e5),
                         tg1d.Flux(t, q), tg1d.NonReflecting(), dt=1e-5, n_steps=10)
    out["usable"] = small.simulate().area.shape == (11, 5)
    print(json.dumps(out))
    """
)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="RLIMIT_AS and /proc are Linux")
def test_d4_out_of_memory_is_a_memory_error_and_the_interpreter_lives_on():
    r = subprocess.run([sys.executable, "-c", OOM_CHILD], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, f"the process died (rc {r.returncode}): {r.stderr[-500:]}"
    out = json.loads(r.stdout.strip().splitlines()[-1])
    msg, nbytes = out["simulate"]
    assert "out of memory" in msg and "trajectory" in msg and "every" in msg and nbytes > 5e8
    msg, nbytes = out["gradient"]
    assert "snapshots" in msg and "memory_budget" in msg and nbytes > 1e9
    assert out["usable"]


# -- defect 5: no silent coercion --------------------------------------------------------------


def test_d5_complex_values_are_refused_naming_the_argument():
    with raises(tg1d.InputError, "`area0`", "complex"):
        vessel(area0=np.full(9, 0.7 + 1j))
    with raises(tg1d.InputError, "`q`", "complex"):
        tg1d.Flux(T, np.ones(11) + 0j)


def test_d5_dates_and_durations_are_refused():
    with raises(tg1d.InputError, "`t`", "timedelta64[ms]", "seconds"):
        tg1d.Flux(np.arange(11).astype("timedelta64[ms]"), np.ones(11))
    with raises(tg1d.InputError, "`t`", "datetime64"):
        tg1d.Flux(np.arange(11).astype("datetime64[s]"), np.ones(11))


def test_d5_text_and_objects_are_refused():
    with raises(tg1d.InputError, "`q`", "text"):
        tg1d.Flux(T, ["1e5"] * 11)
    with raises(tg1d.InputError, "`length`", "text"):
        vessel(length="2.0")
    with raises(tg1d.InputError, "`q`", "objects"):
        tg1d.Flux(T, np.array([1.0] * 11, dtype=object))
    # numbers of every real kind still read
    assert tg1d.Flux(T.astype(np.float32), np.arange(11, dtype=np.int16)).q[3] == 3.0


def test_d5_masked_observations_are_not_measured_and_masks_elsewhere_are_refused():
    p = pulse_problem(n_steps=100)
    obs = synthetic_obs(p)
    mask = np.zeros(obs.area.shape, bool)
    mask[::2, 1] = True
    masked = tg1d.Observations(z=obs.z, t=obs.t, area=np.ma.masked_array(obs.area, mask=mask),
                               flux=obs.flux, weight_flux=0.1)
    nan = obs.area.copy()
    nan[mask] = np.nan
    as_nan = tg1d.Observations(z=obs.z, t=obs.t, area=nan, flux=obs.flux, weight_flux=0.1)
    assert masked.n_measured == as_nan.n_measured == obs.n_measured - mask.sum()
    assert np.array_equal(masked.area, as_nan.area, equal_nan=True)
    assert p.misfit(masked).J == p.misfit(as_nan).J
    with raises(tg1d.InputError, "`q`", "masked", "fill"):
        tg1d.Flux(T, np.ma.masked_array(np.ones(11), mask=[True] + [False] * 10))
    # a mask hiding nothing is the plain array
    assert np.array_equal(tg1d.Flux(T, np.ma.masked_array(np.ones(11))).q, np.ones(11))


# -- defect 7: errors name the argument -----------------------------------------------------


def test_d7_wrong_types_are_type_errors_naming_the_argument():
    """A wrong type is a TypeError (tg1d.InputTypeError) that is also an InputError (so a
    ValueError, as the README promises of every tg1d error)."""
    p = pulse_problem(n_steps=50)
    obs = synthetic_obs(p, every=10)
    cases = [
        ("`periodic`", lambda: tg1d.Flux(T, np.ones(11), periodic="yes")),
        ("`return_stats`", lambda: p.gradient(obs, wrt=["beta"], return_stats="yes")),
        ("`name`", lambda: p.get_param(3)),
        ("`seed`", lambda: tg1d.reference_truth().observations(3, 10, noise=0.01, seed="1")),
        ("`q`", lambda: tg1d.Flux(T, ["1e5"] * 11)),
        ("`n_steps`", lambda: tg1d.Problem(vessel(), tg1d.Flux(T, np.ones(11)), tg1d.NonReflecting(),
                                           dt=1e-5, n_steps="10")),
    ]
    for name, f in cases:
        with raises(TypeError, name) as e:
            f()
        assert isinstance(e.value, tg1d.InputTypeError) and isinstance(e.value, tg1d.InputError)
        assert isinstance(e.value, ValueError) and e.value.name == name.strip("`")


def test_d7_wrong_values_are_input_errors_naming_the_argument(tmp_path):
    p = pulse_problem(n_steps=50)
    obs = synthetic_obs(p, every=10)
    with raises(tg1d.InputError, "`periodic`"):
        tg1d.Flux(T, np.ones(11), periodic="yes")
    with raises(tg1d.InputError, "`return_stats`"):
        p.gradient(obs, wrt=["beta"], return_stats="yes")
    with raises(tg1d.InputError, "`name`", "str"):
        p.get_param(3)
    truth = tg1d.reference_truth()
    with raises(tg1d.InputError, "`seed`", "0..2**64"):
        truth.observations(3, 10, noise=0.01, seed=-1)
    for text in ['{"a": 1}', '{"a":', "\xff\xfe"]:
        (tmp_path / "r.json").write_text(text, encoding="latin-1")
        (tmp_path / "r.npz").write_bytes(b"not a zip")
        with raises(tg1d.InputError, "`path`", "r.json"):
            tg1d.load_result(tmp_path / "r")


# -- defect 8: messages that say what is wrong ------------------------------------------------


def test_d8_underflowing_weights_are_not_called_too_large():
    p = pulse_problem(n_steps=100)
    obs = synthetic_obs(p)
    tiny = tg1d.Observations(z=obs.z, t=obs.t, area=obs.area, weight_area=1e-200)
    with raises(tg1d.InputError, "`observations`", "underflows", "scale the weights up") as e:
        p.misfit(tiny)
    assert "scale the weights down" not in str(e.value)


def test_d8_a_subnormal_area0_is_blamed_on_area0_not_the_inflow():
    with raises(tg1d.InputError, "`area0`", "wave speeds at rest", "node 0"):
        pulse_problem(area0=5e-324, n_steps=10).simulate()


def test_d8_nodes_too_close_are_blamed_on_the_nodes_not_dt():
    v = tg1d.Vessel(nodes=[0.0, 5e-324, 1e-323, 1.0], area0=0.7, beta=1.8e5)
    p = tg1d.Problem(v, tg1d.Flux(T, np.ones(11)), tg1d.NonReflecting(), dt=1e-5, n_steps=10)
    with raises(tg1d.InputError, "`nodes`", "z[0]", "5e-324") as e:
        p.simulate()
    assert "dt <= 0e0" not in str(e.value)


def test_d8_a_negative_count_says_the_minimum_the_core_wants():
    v = vessel()
    with raises(tg1d.InputError, "`n_steps`", ">= 1", "-1"):
        tg1d.Problem(v, tg1d.Flux(T, np.ones(11)), tg1d.NonReflecting(), dt=1e-5, n_steps=-1)
    with raises(tg1d.InputError, "`n_elements`", ">= 2", "-3"):
        vessel(n_elements=-3)


# -- defect 9: the minor ones ----------------------------------------------------------------


def test_d9_pressure_of_a_non_positive_area_is_an_error():
    v = vessel()
    with raises(tg1d.InputError, "`area`", "entry 2", "> 0"):
        v.pressure(np.array([0.7, 0.7, -1.0, 0.7, 0.7, 0.7, 0.7, 0.7, 0.7]))


def test_d9_saving_to_a_directory_is_refused(tmp_path, spec7, obs33):
    res = tg1d.estimate(pulse_problem(n_steps=60), synthetic_obs(pulse_problem(n_steps=60), every=10),
                        params={"beta": (1e5, 4e5)}, max_iter=1)
    d = tmp_path / "out"
    d.mkdir()
    for target in [str(d) + "/", d]:
        with raises(tg1d.InputError, "`path`", "directory"):
            res.save(target)
    assert not (tmp_path / "out.json").exists()
    json_path, _ = res.save(d / "r")
    assert json_path == d / "r.json" and tg1d.load_result(d / "r")["x"] == res["x"]


def test_d9_from_json_refuses_an_invalid_memory_budget():
    p = pulse_problem(n_steps=20)
    doc = json.loads(p.to_json())
    for bad in [-5, "a lot", 1.5, [1]]:
        doc["memory_budget"] = bad
        with raises(tg1d.InputError, "`memory_budget`"):
            tg1d.Problem.from_json(json.dumps(doc))
    doc["memory_budget"] = 1 << 20
    assert tg1d.Problem.from_json(json.dumps(doc)).memory_budget == 1 << 20


def test_d9_an_explicit_regularization_without_a_field_parameter_is_refused():
    p = pulse_problem(n_steps=100)
    obs = synthetic_obs(p.with_params(beta=2e5))
    with raises(tg1d.InputError, "`regularization`", "field", "beta"):
        tg1d.estimate(p, obs, params={"beta": (1e4, 2e6)}, regularization=("smooth", 1.0))
    # "auto" applies where it can: nothing to do here, no error
    tg1d.estimate(p, obs, params={"beta": (1e4, 2e6)}, regularization="auto", max_iter=1)


def test_d9_a_regularization_weight_that_overflows_the_penalty_is_refused():
    p0 = pulse_problem(n_steps=100, n_elements=16)
    v = p0.vessel
    p = tg1d.Problem(tg1d.Vessel(nodes=v.z, area0=v.area0, beta0=v.beta0), p0.inlet, p0.outlet,
                     dt=p0.dt, n_steps=p0.n_steps)
    obs = synthetic_obs(p.with_params(beta0=p.vessel.beta0 * 1.05))
    with raises(tg1d.InputError, "`regularization`", "overflow", "at most"):
        tg1d.estimate(p, obs, params={"beta0": (1e4, 1e7)}, regularization=("identity", 1.7e308))
