"""The checks of docs/validation.md that no other Python test triggers, one focused test each.

Every test goes through the public API, asserts the exception class (a tg1d.Tg1dError
subclass), the quantity it names (``err.name`` for InputError / DataError) and the place or fix
the core's message gives. The row of the catalogue is in the test's name (M2, V4, ...).
"""

import json
import re

import numpy as np
import pytest

import tg1d
from conftest import pulse_problem, synthetic_obs

A0 = np.pi * 0.25
T = np.linspace(0.0, 0.01, 11)
NR = tg1d.NonReflecting()


def vessel(**kw):
    base = dict(length=2.0, n_elements=32, area0=A0, beta=1.87e5)
    base.update(kw)
    return tg1d.Vessel(**base)


def beta0_vessel(**kw):
    base = dict(length=2.0, n_elements=4, area0=A0, beta0=3e5)
    base.update(kw)
    return tg1d.Vessel(**base)


def flux_problem(v=None, n_steps=100, **kw):
    return tg1d.Problem(v or vessel(), tg1d.Flux(T, np.zeros(11)), NR, dt=1e-5, n_steps=n_steps, **kw)


def raises(cls, name, *parts):
    """pytest.raises for `cls` whose message names `name` and contains every part (regexes)."""
    class _Check:
        def __enter__(self):
            self.ctx = pytest.raises(cls)
            self.info = self.ctx.__enter__()
            return self.info

        def __exit__(self, *exc):
            out = self.ctx.__exit__(*exc)
            if not out:  # another exception class: let it propagate
                return out
            e = self.info.value
            msg = str(e)
            if name is not None:
                assert e.name == name, msg
                assert f"`{name}`" in msg or msg.startswith(name + ":"), msg
            for p in parts:
                assert re.search(p, msg), f"{p!r} not in {msg!r}"
            return out

    return _Check()


@pytest.fixture(scope="module")
def pulse():
    p = pulse_problem(n_steps=100)
    return p, synthetic_obs(p.with_params(beta=2e5), every=10)


# -- 1. Mesh ------------------------------------------------------------------------------------


def test_m2_start_must_be_finite():
    with raises(tg1d.InputError, "start", r"must be finite \(got NaN\)"):
        vessel(start=float("nan"))


def test_m3_at_least_two_elements():
    with raises(tg1d.InputError, "n_elements", "at least 2 elements", "got 1"):
        vessel(n_elements=1)


def test_m4_at_least_three_nodes():
    with raises(tg1d.InputError, "nodes", r"at least 3 nodes \(2 elements\); got 2"):
        tg1d.Vessel(nodes=[0.0, 1.0], area0=A0, beta=1e5)


def test_m5_nodes_must_be_finite():
    with raises(tg1d.InputError, "nodes", "node 1 is inf", "give finite coordinates"):
        tg1d.Vessel(nodes=[0.0, np.inf, 2.0], area0=A0, beta=1e5)


def test_m7_too_many_elements():
    with raises(tg1d.InputError, "n_elements", "10000001 elements is more than the 10000000", "coarser mesh"):
        vessel(n_elements=10_000_001)


def test_m8_too_many_nodes():
    # 80 MB of nodes: refused before any per-node work
    with raises(tg1d.InputError, "nodes", "10000002 nodes is more than the 10000001", "coarser mesh"):
        tg1d.Vessel(nodes=np.arange(10_000_002, dtype=float), area0=1.0, beta=1e5)


def test_m9_element_size_overflows():
    with raises(tg1d.InputError, "nodes", r"element between z\[0\] = .* and z\[1\] = .* overflows",
                "moderate size"):
        tg1d.Vessel(nodes=[-1e308, 1e308, 1.5e308], area0=A0, beta=1e5)


def test_m10_uniform_nodes_not_representable_blame_the_given_argument():
    with raises(tg1d.InputError, "n_elements", "not representable", "use fewer elements"):
        vessel(start=1e10, length=1e-9, n_elements=1000)
    # the end start + length overflows: the length is blamed
    with raises(tg1d.InputError, "length", "not representable", "shift the vessel closer to 0"):
        vessel(start=1e308, length=1e308, n_elements=4)


# -- 2. Vessel ----------------------------------------------------------------------------------


def test_v1_area0_one_value_per_node_through_from_json():
    # the constructor's own shape check refuses first (test_errors.py::test_field_shape_mismatch);
    # a saved vessel edited by hand reaches the core's check
    doc = json.loads(vessel().to_json())
    doc["a0"] = doc["a0"][:10]
    with raises(tg1d.InputError, "area0", "has 10 values but the mesh has 33 nodes", "one value per node"):
        tg1d.Vessel.from_json(json.dumps(doc))


def test_v3_beta0_one_value_per_node_through_from_json():
    doc = json.loads(beta0_vessel(n_elements=10).to_json())
    doc["beta0"] = doc["beta0"] + [3e5]
    with raises(tg1d.InputError, "beta0", "has 12 values but the mesh has 11 nodes", "one value per node"):
        tg1d.Vessel.from_json(json.dumps(doc))


def test_v4_beta0_finite_and_positive_at_every_node():
    with raises(tg1d.InputError, "beta0", "finite and > 0 at every node; node 3 has -1"):
        beta0_vessel(beta0=[3e5, 3e5, 3e5, -1.0, 3e5])
    with raises(tg1d.InputError, "beta0", "node 0 has NaN"):
        beta0_vessel(beta0=np.nan)


def test_v5_beta1_positive():
    with raises(tg1d.InputError, "beta1", r"finite number > 0 \(got 0\)"):
        beta0_vessel(beta1=0.0)


def test_v6_alpha_positive():
    with raises(tg1d.InputError, "alpha", r"finite number > 0 \(got 0\)"):
        vessel(alpha=0.0)


def test_v7_density_positive_for_beta_and_beta0_vessels():
    with raises(tg1d.InputError, "density", r"finite number > 0 \(got 0\)"):
        vessel(density=0.0)
    with raises(tg1d.InputError, "density", r"finite number > 0 \(got -1\)"):
        beta0_vessel(density=-1.0)


def test_v8_friction_finite_and_nonnegative():
    with raises(tg1d.InputError, "friction", r"finite and >= 0 \(got -0.1\)"):
        vessel(friction=-0.1)


def test_v9_external_pressure_finite():
    with raises(tg1d.InputError, "external_pressure", r"must be finite \(got NaN\)"):
        vessel(external_pressure=float("nan"))


def test_v10_beta_positive():
    with raises(tg1d.InputError, "beta", r"finite number > 0 \(got -1\)"):
        vessel(beta=-1.0)


def test_v11_beta0_from_beta_out_of_range_names_beta():
    with raises(tg1d.InputError, "beta", r"beta0 = 2 rho A0 beta = inf at node 0 is out of range",
                "check the units"):
        vessel(area0=1e300, beta=1e10)


def test_v12_area0_set_through_with_params():
    a = np.full(33, A0)
    a[4] = -0.1
    with raises(tg1d.InputError, "area0", "finite and > 0 at every node; node 4 has -0.1"):
        flux_problem().with_params(area0=a)


# -- 3. Boundary data ---------------------------------------------------------------------------


def test_b3_sample_times_finite():
    with raises(tg1d.DataError, r"Flux(t, q)", "sample time 1 is NaN", "times must be finite"):
        tg1d.Flux([0.0, np.nan], [0.0, 1.0])


def test_b8_windkessel_r2_positive():
    with raises(tg1d.InputError, "windkessel r2", r"finite number > 0 \(got 0\)"):
        tg1d.Windkessel(r1=1.0, c=1e-5, r2=0.0)


def test_b9_windkessel_p_out_finite():
    with raises(tg1d.InputError, "windkessel p_out", r"must be finite \(got inf\)"):
        tg1d.Windkessel(r1=1.0, c=1e-5, r2=1e3, p_out=np.inf)


def test_b10_span_of_sample_times_overflows():
    with raises(tg1d.DataError, "Area(t, a)", "span of the sample times overflows", "moderate size"):
        tg1d.Area([-1e308, 1e308], [1.0, 1.0])


# -- 4. Problem ---------------------------------------------------------------------------------


def test_p4_saved_windkessel_is_validated_again():
    w = tg1d.Windkessel(r1=1e2, c=1e-5, r2=1e3)
    p = tg1d.Problem(vessel(), tg1d.Flux(T, np.zeros(11)), w, dt=1e-5, n_steps=10)
    doc = json.loads(p.to_json())
    doc["problem"]["outlet"]["Windkessel"]["c"] = -1e-5
    with raises(tg1d.InputError, "windkessel c", r"finite number > 0 \(got -0.00001\)"):
        tg1d.Problem.from_json(json.dumps(doc))


def test_p8_initial_flux_finite():
    q = np.zeros(33)
    q[5] = np.inf
    with raises(tg1d.InputError, "initial flux", "must be finite; node 5 has inf"):
        flux_problem(initial=(np.full(33, A0), q))


def test_p9_n_steps_at_most_max_steps():
    with raises(tg1d.InputError, "n_steps", "1000000001 steps is more than the 1000000000", "larger dt"):
        tg1d.Problem(vessel(), NR, NR, dt=1e-5, n_steps=1_000_000_001)


def test_p10_end_time_overflows():
    with raises(tg1d.InputError, "dt / n_steps", r"end time dt \* n_steps = inf overflows"):
        tg1d.Problem(vessel(), NR, NR, dt=1e300, n_steps=1_000_000_000)


# -- 5. At the start of every run ---------------------------------------------------------------


def test_s1_every_entry_point_validates_the_problem_again(pulse):
    # beta = 1.5e308 makes beta0 = 2 rho A0 beta overflow: refused where it is set, naming beta
    # (from Python no invalid problem reaches the entry points; their re-validation is tested
    # from Rust, tests/tests/hardening.rs)
    p, obs = pulse
    with raises(tg1d.InputError, "beta", "beta0 = 2 rho A0 beta = inf at node 0 is out of range"):
        p.with_params(beta=1.5e308)
    assert np.isfinite(p.misfit(obs).J)


def test_s5_trajectory_kept_by_simulate_is_limited():
    v = tg1d.Vessel(length=1.0, n_elements=10_000, area0=A0, beta=1.87e5)
    p = tg1d.Problem(v, NR, NR, dt=1e-9, n_steps=60_000)
    with raises(tg1d.InputError, "every", "keeping 60001 states of 10001 nodes needs 8.9 GiB",
                r"a larger `every`"):
        p.simulate()


# -- 6. The state during a run ------------------------------------------------------------------


def test_r1_area_not_finite():
    # a finite pressure so large that the wall law gives an infinite area at the inlet
    p = tg1d.Problem(vessel(), tg1d.Pressure(T, np.full(11, 1e300)), NR, dt=1e-5, n_steps=5)
    with pytest.raises(tg1d.NonFiniteError, match=r"area = inf at node 0 at step 1 .*check the boundary data") as e:
        p.simulate()
    assert (e.value.quantity, e.value.node, e.value.step) == ("area", 0, 1)


def test_r3_flux_not_finite():
    p = tg1d.Problem(vessel(), tg1d.Flux(T, np.full(11, 1e308)), NR, dt=1e-5, n_steps=5)
    with pytest.raises(tg1d.NonFiniteError, match=r"flux = inf at node 0 at step 1 .*check the boundary data") as e:
        p.simulate()
    assert (e.value.quantity, e.value.node, e.value.step) == ("flux", 0, 1)


# -- 7. Observations ----------------------------------------------------------------------------


def test_o1_at_least_one_section_and_one_instant():
    with raises(tg1d.InputError, "observations", r"got 0 sections, 1 instants"):
        tg1d.Observations(z=[], t=[0.0], area=np.ones((1, 0)))
    with raises(tg1d.InputError, "observations", r"got 1 sections, 0 instants"):
        tg1d.Observations(z=[0.5], t=[], area=np.ones((0, 1)))


def test_o2_sections_finite():
    with raises(tg1d.InputError, "observations z", "section 1 is NaN", "finite positions"):
        tg1d.Observations(z=[0.5, np.nan], t=[0.0], area=[[A0, A0]])


def test_o3_instants_finite():
    with raises(tg1d.InputError, "observations t", "instant 2 is inf", "finite times"):
        tg1d.Observations(z=[0.5], t=[0.0, 1e-4, np.inf], area=[[A0], [A0], [A0]])


def test_o9_no_infinite_pressure_datum():
    with raises(tg1d.InputError, "observations pressure", "instant 1, section 0 is infinite",
                "use NaN for a missing value"):
        tg1d.Observations(z=[0.5, 1.0], t=[0.0, 1e-4], pressure=[[0.0, 0.0], [np.inf, 0.0]])


def test_o14_nothing_measured_is_refused_at_use(pulse):
    p, _ = pulse
    zero_weight = tg1d.Observations(z=[0.5], t=[0.0], area=[[A0]], weight_area=0.0)
    all_nan = tg1d.Observations(z=[0.5], t=[0.0], area=[[np.nan]], flux=[[np.nan]])
    for obs in (zero_weight, all_nan):  # the constructor accepts both (pressure may come later)
        for run in (lambda: p.misfit(obs), lambda: p.gradient(obs, wrt=["beta"]),
                    lambda: tg1d.estimate(p, obs, params={"beta": (1e4, 2e6)}, max_iter=1)):
            with raises(tg1d.InputError, "observations", "nothing is measured",
                        "at least one measurement with a positive weight"):
                run()


def test_o15_misfit_overflow_is_an_error(pulse):
    p, _ = pulse
    heavy = tg1d.Observations(z=[0.5], t=[0.0], area=[[A0]], weight_area=1e200)
    huge = tg1d.Observations(z=[0.5], t=[0.0], area=[[1e200]])
    for obs in (heavy, huge):
        for run in (lambda: p.misfit(obs), lambda: p.gradient(obs, wrt=["beta"]),
                    lambda: tg1d.estimate(p, obs, params={"beta": (1e4, 2e6)}, max_iter=1)):
            with raises(tg1d.InputError, "observations", "the misfit overflows", "scale the weights down"):
                run()


# -- 8. Adjoint and memory ----------------------------------------------------------------------


def test_a6_the_default_budget_applies_when_none_is_given():
    # 22.5 million steps of a 3-node vessel: the schedule alone (96 bytes a step) exceeds the
    # default 2 GiB (the observation operator keeps only the measured instants).
    v = tg1d.Vessel(length=1.0, n_elements=2, area0=A0, beta=1.87e5)
    p = tg1d.Problem(v, NR, NR, dt=1e-9, n_steps=22_500_000)
    assert p.memory_budget is None
    obs = tg1d.Observations(z=[0.5], t=[0.0], area=[[A0]])
    with raises(tg1d.InputError, "memory_budget", r"2147483648 bytes \(the default budget\) cannot hold",
                "give at least 2160000320 bytes"):
        p.gradient(obs, wrt=["beta"])


# -- 9. Parameters ------------------------------------------------------------------------------


def test_n11_values_set_by_with_params_are_in_the_model_domain():
    p = flux_problem()
    with raises(tg1d.InputError, "alpha", r"finite and > 0 \(got 0\)"):
        p.with_params(alpha=0.0)
    with raises(tg1d.InputError, "beta", r"finite and > 0 \(got NaN\)"):
        p.with_params(beta=np.nan)
    with raises(tg1d.InputError, "friction", r"finite and >= 0 \(got NaN\)"):
        p.with_params(friction=np.nan)
    q = np.zeros(11)
    q[3] = np.inf
    with raises(tg1d.InputError, "inlet", "sample 3 is inf"):
        p.with_params(inlet=q)
    w = tg1d.Problem(vessel(), tg1d.Flux(T, np.zeros(11)), tg1d.Windkessel(r1=1e2, c=1e-5, r2=1e3),
                     dt=1e-5, n_steps=10)
    with raises(tg1d.InputError, "windkessel r1", r"finite and >= 0 \(got -1\)"):
        w.with_params(r1=-1.0)


# -- 10. Estimation -----------------------------------------------------------------------------


def test_e4a_start_must_be_finite(pulse):
    p, obs = pulse
    with raises(tg1d.InputError, "start of beta", "component 0 is inf", "give a finite start"):
        tg1d.estimate(p, obs, params={"beta": (1e4, None)}, x0={"beta": np.inf})
    with raises(tg1d.InputError, "start of beta", "component 0 is NaN", "give a finite start"):
        tg1d.estimate(p, obs, params={"beta": (1e4, 2e6)}, x0={"beta": np.nan})


def test_e6_scan_needs_at_most_two_components_with_finite_bounds(pulse):
    p, obs = pulse
    with raises(tg1d.InputError, "global_search", "at most 2 parameter components with finite bounds"):
        tg1d.estimate(p, obs, params={"beta": (1e4, None)}, global_search=5)
    with raises(tg1d.InputError, "global_search", "at most 2 parameter components with finite bounds"):
        tg1d.estimate(p, obs, params={"beta": (1e4, 2e6), "alpha": (0.5, 2.0), "friction": (0.0, 10.0)},
                      global_search=5)


@pytest.mark.parametrize("option,value,text", [
    ("maxcor", 0, "maxcor must be at least 1"),
    ("maxls", 0, "maxls must be at least 1"),
    ("gtol", float("nan"), "gtol = NaN is invalid; it must be >= 0"),
    ("ftol", -1.0, "ftol = -1 is invalid; it must be >= 0"),
])
def test_e7_solver_options(pulse, option, value, text):
    p, obs = pulse
    with raises(tg1d.EstimationError, None, r"^estimation: Invalid parameter: .*ProjectedLbfgs: " + re.escape(text)):
        tg1d.estimate(p, obs, params={"beta": (1e4, 2e6)}, **{option: value})


def test_e9_an_unstable_or_non_finite_start_is_an_error(pulse):
    p, obs = pulse
    unstable = pulse_problem(n_steps=100, dt=1e-4)  # over the CFL limit at the start
    with pytest.raises(tg1d.CflError, match=r"CFL number .* at node 0 at step 0 .*use dt <=") as e:
        tg1d.estimate(unstable, obs, params={"beta": (1e4, 2e6)}, global_search="off")
    assert 0 < e.value.dt_max < 1e-4
    # a finite weight so large that the Tikhonov gradient at the start was NaN is now refused
    # as what it is (issue #18, docs/validation.md H9e)
    with raises(tg1d.InputError, "regularization", "makes the penalty overflow"):
        tg1d.estimate(p, obs, params={"area0": (0.5 * A0, 2 * A0)}, regularization=("identity", 1.7e308),
                      max_iter=3)


def test_e10_unstable_scan_points_are_skipped_not_fatal():
    # dt = 3e-5 is over the CFL limit for beta >= ~5e5: part of the scan of [1e4, 2e6] is unstable
    p = pulse_problem(n_steps=300, dt=3e-5)
    obs = synthetic_obs(p.with_params(beta=1.6e5), every=10)
    with pytest.raises(tg1d.CflError):
        p.with_params(beta=1e6).misfit(obs)
    res = tg1d.estimate(p, obs, params={"beta": (1e4, 2e6)})
    assert res.success and res.n_scan == 16  # the grid (the start is counted in nfev)
    assert float(res.params["beta"]) == pytest.approx(1.6e5, rel=1e-6)


def test_binding_checks_refuse_first(pulse):
    """Rows whose core check the binding's own check pre-empts (E1, E3, E5, N10, O6): the Python
    message names the argument as given."""
    p, obs = pulse
    with raises(tg1d.InputError, 'params["area0"] lo', r"has shape \(3,\); give a float or an array of shape \(65,\)"):
        tg1d.estimate(p, obs, params={"area0": (np.ones(3), 2.0)})
    with raises(tg1d.InputError, "x0", "has 2 values; the parameters have 1 in all"):
        tg1d.estimate(p, obs, params={"alpha": (1.0, 2.0)}, x0=[1.0, 1.0])
    with raises(tg1d.InputError, "regularization", r"with gamma >= 0"):
        tg1d.estimate(p, obs, params={"area0": (0.5 * A0, 2 * A0)}, regularization=("smooth", -1.0))
    with raises(tg1d.InputError, "regularization gamma", r"must be finite \(got inf\)"):
        tg1d.estimate(p, obs, params={"area0": (0.5 * A0, 2 * A0)}, regularization=("identity", np.inf))
    with raises(tg1d.InputError, "inlet", r"has shape \(2,\); give a float or an array of shape \(201,\)"):
        p.with_params(inlet=[1.0, 2.0])
    with raises(tg1d.InputError, "weight_area", r"has shape \(2,\); give a float or an array of shape \(1, 1\)"):
        tg1d.Observations(z=[0.5], t=[0.0], area=[[1.0]], weight_area=[1.0, 2.0])


# -- 11. Defects of the hardening campaign, fixed -----------------------------------------------


def test_d13_bounds_wider_than_the_f64_range(pulse):
    p, obs = pulse
    res = tg1d.estimate(p, obs, params={"alpha": (-1e308, 1e308)}, global_search="off", max_iter=3)
    assert np.all(np.isfinite(res.x)) and np.isfinite(res.fun)


def test_d15_scan_stays_inside_bounds_whose_ratio_overflows(pulse):
    p, obs = pulse
    res = tg1d.estimate(p.with_params(friction=1.0), obs, params={"friction": (1e-309, 10.0)}, max_iter=1)
    assert res.n_scan == 16  # the grid (the start is counted in nfev)
    assert 1e-309 <= res.x_start[0] <= 10.0 and 1e-309 <= res.x[0] <= 10.0
