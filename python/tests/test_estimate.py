"""Estimation on the SPEC section 7 problem, the result, the callback convention."""

import threading
import time
import _thread

import numpy as np
import pytest

import tg1d


@pytest.mark.parametrize("start", [2.5e5, 4.96e5])
def test_spec7_from_both_starts(truth, obs33, start):
    p = truth.estimation_problem(start)
    res = tg1d.estimate(p, obs33, params={"beta": (1e4, 2e6)})
    assert abs(float(res.params["beta"]) - 1.87e5) < 1e-3 * 1.87e5
    assert res.success and res.status == 0
    assert res.J_rel < 1e-7


@pytest.mark.parametrize("sampling", [(3, 100), (2, 10)])
def test_spec7_hard_samplings_from_the_prior(truth, sampling):
    # from 4.96e5 a plain L-BFGS-B lands in a wrong minimum for these two (SPEC section 7)
    obs = truth.observations(*sampling)
    res = tg1d.estimate(truth.estimation_problem(4.96e5), obs, params={"beta": (1e4, 2e6)})
    assert abs(float(res.params["beta"]) - 1.87e5) < 1e-3 * 1.87e5


def test_result_fields(spec7, obs33):
    res = tg1d.estimate(spec7, obs33, params={"beta": (1e4, 2e6)}, max_iter=50)
    assert isinstance(res, dict) and isinstance(res, tg1d.EstimateResult)
    assert res.x.shape == (1,) and res.x.dtype == np.float64
    assert res.jac.shape == (1,)
    assert isinstance(res.fun, float)
    assert res.params["beta"].shape == () and float(res.params["beta"]) == res.x[0]
    assert isinstance(res.nit, int) and isinstance(res.nfev, int) and isinstance(res.njev, int)
    assert res.nfev >= res.nit and res.njev >= 1
    assert isinstance(res.success, bool) and isinstance(res.message, str)
    assert res.status in (0, 1, 2, 3)
    assert res.explained == pytest.approx(1 - np.sqrt(res.J_rel))
    assert res.history.shape == (res.nit + 1,)
    assert res.history[-1] == pytest.approx(res.fun) and res.history[0] >= res.history[-1]
    assert isinstance(res.problem, tg1d.Problem)
    assert res.problem.vessel.beta == res.x[0]
    assert res.active.dtype == np.int8 and res.active.shape == (1,)
    assert res.x_start.shape == (1,) and res.n_scan > 0
    assert res["fun"] is res.fun or res["fun"] == res.fun
    assert "message" in repr(res)
    # the estimate's problem reproduces the misfit
    assert res.problem.misfit(obs33).J_rel == pytest.approx(res.J_rel, rel=1e-12)


def test_options_and_x0(truth, obs33):
    p = truth.estimation_problem(2.5e5)
    res = tg1d.estimate(p, obs33, params={"beta": (1e4, 2e6)}, x0={"beta": 2.0e5},
                        global_search="off", gtol=1e-10, ftol=1e-12, maxcor=5, maxls=30)
    assert res.n_scan == 0 and res.x_start[0] == 2.0e5
    assert abs(res.x[0] - 1.87e5) < 1e-3 * 1.87e5
    res2 = tg1d.estimate(p, obs33, params={"beta": (1e4, 2e6)}, global_search=5, max_iter=3)
    assert res2.n_scan == 5 and res2.nit <= 3  # the grid's runs (the start's counts in nfev)
    assert res2.nfev >= 1 + 5 + res2.nit
    assert res2.status in (0, 1)


def test_active_bound(spec7, obs33):
    res = tg1d.estimate(spec7, obs33, params={"beta": (2.2e5, 2e6)}, global_search="off")
    assert res.x[0] == pytest.approx(2.2e5) and res.active[0] == -1


def test_field_parameter_regularized(truth):
    p = truth.estimation_problem(1.87e5)
    obs = truth.observations(33, 100)
    a0 = p.vessel.area0
    res = tg1d.estimate(p.with_params(area0=a0 * 1.02), obs,
                        params={"area0": (0.5 * a0, 1.5 * a0)}, max_iter=15)
    assert res.params["area0"].shape == (129,) and res.x.shape == (129,) and res.active.shape == (129,)
    assert res.fun < res.history[0]
    res_none = tg1d.estimate(p.with_params(area0=a0 * 1.02), obs,
                             params={"area0": (0.5 * a0, 1.5 * a0)}, max_iter=2, regularization=None)
    res_smooth = tg1d.estimate(p.with_params(area0=a0 * 1.02), obs,
                               params={"area0": (0.5 * a0, 1.5 * a0)}, max_iter=2, regularization=("smooth", 1e-3))
    assert res_none.params["area0"].shape == res_smooth.params["area0"].shape == (129,)


def test_callback_receives_intermediate_results(spec7, obs33):
    seen = []
    res = tg1d.estimate(spec7, obs33, params={"beta": (1e4, 2e6)}, callback=lambda r: seen.append(r))
    assert len(seen) == res.nit
    r = seen[-1]
    assert isinstance(r, tg1d.EstimateResult)
    assert r.x.shape == (1,) and isinstance(r.fun, float) and r.params["beta"].shape == ()
    assert [s.nit for s in seen] == list(range(1, res.nit + 1))


def test_stop_iteration_ends_cleanly(spec7, obs33):
    calls = []

    def cb(r):
        calls.append(r.nit)
        if r.nit == 2:
            raise StopIteration

    res = tg1d.estimate(spec7, obs33, params={"beta": (1e4, 2e6)}, callback=cb, global_search="off")
    assert res.status == 3 and not res.success and calls == [1, 2]
    assert res.nit == 2 and "stop" in res.message and res.termination == "stopped"


def test_callback_exception_propagates(spec7, obs33):
    def cb(r):
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        tg1d.estimate(spec7, obs33, params={"beta": (1e4, 2e6)}, callback=cb)


def test_ctrl_c_interrupts_a_long_estimation(truth):
    # a field estimation long enough to interrupt; no Python callback: the binding checks signals
    p = truth.estimation_problem(1.87e5)
    obs = truth.observations(33, 100)
    a0 = p.vessel.area0
    start = p.with_params(area0=a0 * 1.05)
    timer = threading.Timer(0.1, _thread.interrupt_main)
    t0 = time.perf_counter()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            tg1d.estimate(start, obs, params={"area0": (0.5 * a0, 1.5 * a0)}, max_iter=100000,
                          gtol=1e-300, ftol=1e-300)
    finally:
        timer.cancel()
    assert time.perf_counter() - t0 < 20


def test_memory_budget_option(truth, obs33):
    p = truth.estimation_problem(2.5e5)
    tight = tg1d.Problem(p.vessel, p.inlet, p.outlet, dt=p.dt, n_steps=p.n_steps, memory_budget=100)
    with pytest.raises(tg1d.InputError, match="memory_budget"):
        tg1d.estimate(tight, obs33, params={"beta": (1e4, 2e6)})  # the problem's budget is the default
    res = tg1d.estimate(tight, obs33, params={"beta": (1e4, 2e6)}, memory_budget=None)  # no limit
    assert abs(res.x[0] - 1.87e5) < 1e-3 * 1.87e5
    res2 = tg1d.estimate(tight, obs33, params={"beta": (1e4, 2e6)}, memory_budget=400_000)
    assert res2.x[0] == pytest.approx(res.x[0], rel=1e-12)
    assert res.problem.memory_budget == 100


BETA = {"beta": (1e4, 2e6)}


def test_params_are_required_and_options_keyword_only(spec7, obs33):
    with pytest.raises(TypeError, match="params"):
        tg1d.estimate(spec7, obs33)
    with pytest.raises(TypeError):
        tg1d.estimate(spec7, obs33, BETA, None, 100, None, 1e-8)  # gtol only by keyword
    import inspect

    sig = inspect.signature(tg1d.estimate)
    for name in ("gtol", "ftol", "maxcor", "maxls", "global_search", "regularization", "memory_budget"):
        assert sig.parameters[name].kind is inspect.Parameter.KEYWORD_ONLY, name
    assert sig.parameters["params"].default is inspect.Parameter.empty
    sig = inspect.signature(tg1d.estimate_batch)
    for name in ("max_iter", "gtol", "ftol", "maxcor", "maxls", "global_search", "regularization", "memory_budget"):
        assert sig.parameters[name].kind is inspect.Parameter.KEYWORD_ONLY, name


def test_termination_is_typed_and_the_message_derived(spec7, obs33):
    res = tg1d.estimate(spec7, obs33, params=BETA)
    assert res.termination in ("gtol", "ftol") and res.success and res.status == 0
    assert res.message.startswith("converged")
    res = tg1d.estimate(spec7, obs33, params=BETA, max_iter=1, global_search="off")
    assert res.termination == "max_iter" and res.status == 1 and not res.success
    assert "max_iter = 1" in res.message


def test_callback_and_trace_report_the_projected_gradient_at_an_active_bound(spec7, obs33):
    # the optimum of [2.2e5, 3e5] is its lower bound: the raw gradient is not 0 there, the
    # projected one (the solver's test) is
    seen = []
    res = tg1d.estimate(spec7, obs33, params={"beta": (2.2e5, 3e5)}, callback=seen.append)
    assert res.active[0] == -1 and res.jac[0] > 0 and res.success
    tr = res.trace
    assert len(tr["pg_norm"]) == res.nit == len(seen)
    assert tr["pg_norm"][-1] == 0.0 and tr["n_active"][-1] == 1
    assert seen[-1].pg_norm == 0.0 and seen[-1].n_active == 1
    for r in seen:
        assert r.ls_trials >= 1 and r.step > 0 and r.step_norm > 0 and r.nfev <= res.nfev
    assert [r.pg_norm for r in seen] == list(tr["pg_norm"])
    assert list(tr["nit"]) == list(range(1, res.nit + 1))


def test_the_fit_does_not_depend_on_the_scale_of_the_weights(truth, spec7):
    # #18 defect 1: weights x 1e-6 used to return the scan point (beta 1.6689e5, J_rel 3e-2)
    # after 0 iterations with success=True
    base = truth.observations(3, 100)
    ref = tg1d.estimate(spec7, base, params=BETA)
    for w in (1e-8, 1e-6, 1e6, 1e8):
        obs = tg1d.Observations(z=base.z, t=base.t, area=base.area, flux=base.flux,
                                weight_area=w * base.weight_area, weight_flux=w * base.weight_flux)
        res = tg1d.estimate(spec7, obs, params=BETA)
        assert res.success and res.nit >= 1, (w, res.message)
        assert res.x[0] == pytest.approx(ref.x[0], rel=1e-6), w
        assert res.J_rel == pytest.approx(ref.J_rel, rel=1e-5), w


def test_a_scan_too_large_is_an_error_naming_the_limit(spec7, obs33):
    # #18 defect 2: the grid was allocated whole (10**9 points aborted the process)
    with pytest.raises(tg1d.InputError, match=r"global_search.*10000"):
        tg1d.estimate(spec7, obs33, params=BETA, global_search=10**9)
    with pytest.raises(tg1d.InputError, match=r"global_search.*10000.*at most 100"):
        tg1d.estimate(spec7, obs33, params={"beta": (1e4, 2e6), "friction": (0.1, 10.0)},
                      global_search=20_000)


def test_none_options_are_the_cores_rules(spec7, obs33):
    res = tg1d.estimate(spec7, obs33, params=BETA, global_search=None, gtol=None, ftol=None,
                        maxcor=None, maxls=None, regularization=None)
    assert res.n_scan == 0 and res.success
    assert tg1d.estimate(spec7, obs33, params=BETA).n_scan == 16  # "auto" when not given


def test_progress_prints_one_line_per_iteration_and_keeps_the_callback(truth, obs33, capsys):
    p = truth.estimation_problem(2.5e5)
    seen = []
    res = tg1d.estimate(p, obs33, params={"beta": (1e4, 2e6)}, global_search="off", max_iter=4,
                        progress=True, callback=lambda r: seen.append(r.nit))
    lines = [l for l in capsys.readouterr().err.splitlines() if l.startswith("estimate: iteration")]
    assert len(lines) == res.nit == len(seen) and seen == list(range(1, res.nit + 1))
    assert "J = " in lines[-1] and "forward runs" in lines[-1]
    quiet = tg1d.estimate(p, obs33, params={"beta": (1e4, 2e6)}, global_search="off", max_iter=4)
    assert "estimate: iteration" not in capsys.readouterr().err
    assert quiet.x[0] == res.x[0]
    with pytest.raises(TypeError, match="progress"):
        tg1d.estimate(p, obs33, params={"beta": (1e4, 2e6)}, progress="yes")


def test_progress_reports_the_end_of_the_global_scan(truth, obs33, capsys):
    p = truth.estimation_problem(2.5e5)
    res = tg1d.estimate(p, obs33, params={"beta": (1e4, 2e6)}, global_search=8, max_iter=2,
                        progress=True)
    err = capsys.readouterr().err.splitlines()
    scan = [l for l in err if l.startswith("tg1d: estimate: global scan:")]
    assert res.n_scan == 8 and len(scan) == 1, err
    assert scan[0].startswith("tg1d: estimate: global scan: 8 points (0 failed) in ")
    assert "best J = " in scan[0] and "start J = " in scan[0]
    # the scan's line comes before the iterations' lines
    first_iteration = next(i for i, l in enumerate(err) if l.startswith("estimate: iteration"))
    assert err.index(scan[0]) < first_iteration
    # the scan's line alone, and none without a scan or without progress
    tg1d.estimate(p, obs33, params={"beta": (1e4, 2e6)}, global_search=8, max_iter=1, scan_progress=True)
    err = capsys.readouterr().err
    assert "global scan: 8 points" in err and "estimate: iteration" not in err
    tg1d.estimate(p, obs33, params={"beta": (1e4, 2e6)}, global_search="off", max_iter=1, progress=True)
    tg1d.estimate(p, obs33, params={"beta": (1e4, 2e6)}, global_search=8, max_iter=1)
    assert "global scan" not in capsys.readouterr().err
    with pytest.raises(TypeError, match="scan_progress"):
        tg1d.estimate(p, obs33, params={"beta": (1e4, 2e6)}, scan_progress="yes")
