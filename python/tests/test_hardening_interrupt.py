"""Issue #18 defect 3: Ctrl-C stops every long call within about 0.1 s, raises
KeyboardInterrupt, and leaves the interpreter usable.

Each case runs in a subprocess: the child builds a long piece of work, says "ready", and runs
it; the parent sends SIGINT 0.4 s later. The child reports when it caught KeyboardInterrupt
(wall-clock time, compared with the parent's time of sending) and then runs a short call to
show the interpreter still works. The latency limit asserted here is looser than the 0.1 s
measured on an idle machine (docs/validation.md, section 13), as the test machines are shared.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent

CHILD = r"""
import json, sys, time
import numpy as np
import tg1d
sys.path.insert(0, {here!r})
from conftest import pulse_problem, synthetic_obs

def tube(n_steps, n_elements=128):
    v = tg1d.Vessel(length=4.0, n_elements=n_elements, area0=np.pi * 0.25, beta=1.87e5)
    t = np.linspace(0.0, 0.01, 101)
    q = 20.0 * np.sin(np.pi * t / 0.01) ** 2
    return tg1d.Problem(v, tg1d.Flux(t, q, periodic=True), tg1d.NonReflecting(), dt=1e-5, n_steps=n_steps)

def net(n_steps):
    z = np.linspace(0.0, 1.0, 41)
    v = lambda a: tg1d.Vessel(nodes=z, area0=a, beta0=3e5, beta1=0.5)
    t = np.linspace(0.0, 0.01, 101)
    q = 10.0 * np.sin(np.pi * t / 0.01) ** 2
    nw = tg1d.Network(vessels={{"p": v(0.8), "c1": v(0.45), "c2": v(0.4)}},
                      junctions=[tg1d.Junction(parents=["p"], children=["c1", "c2"])],
                      inlets={{"p": tg1d.Flux(t, q, periodic=True)}},
                      outlets={{"c1": tg1d.NonReflecting(), "c2": tg1d.NonReflecting()}})
    return tg1d.Problem(nw, dt=1e-5, n_steps=n_steps)

obs = tg1d.Observations(z=[1.0, 2.0], t=np.linspace(0, 0.4, 50), area=np.full((50, 2), np.pi * 0.25))
nobs = tg1d.Observations(z=[0.5], t=np.linspace(0, 0.1, 20), area=np.full((20, 1), 0.8), vessel="p")
case = {case!r}
if case == "simulate":
    p = tube(2_000_000); work = lambda: p.simulate(every=100000)
elif case == "misfit":
    p = tube(2_000_000); work = lambda: p.misfit(obs)
elif case == "gradient":
    p = tube(400_000); work = lambda: p.gradient(obs, wrt=["beta"])
elif case == "scan":
    p = tube(200_000)
    work = lambda: tg1d.estimate(p, obs, params={{"beta": (1e5, 4e5)}}, global_search=64)
elif case == "batch":
    p = tube(200_000)
    items = [(p, obs, {{"beta": (1e5, 4e5)}}, None)] * 8
    work = lambda: tg1d.estimate_batch(items, global_search="off")
elif case == "network simulate":
    p = net(2_000_000); work = lambda: p.simulate(every=100000)
elif case == "network gradient":
    p = net(400_000); work = lambda: p.gradient([nobs], wrt=["p.beta0"])
print("ready", flush=True)
t0 = time.time()
try:
    work()
    out = {{"finished": time.time() - t0}}
except KeyboardInterrupt:
    out = {{"caught": time.time()}}
# the interpreter is usable: a short run gives the usual answer
small = pulse_problem(n_steps=50)
out["usable"] = bool(np.isfinite(small.simulate().area).all())
print(json.dumps(out), flush=True)
"""

CASES = ["simulate", "misfit", "gradient", "scan", "batch", "network simulate", "network gradient"]


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to a subprocess is POSIX")
@pytest.mark.parametrize("case", CASES)
def test_ctrl_c_interrupts_long_calls_quickly(case):
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD.format(here=str(HERE), case=case)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        assert child.stdout.readline().strip() == "ready", child.stderr.read()
        time.sleep(0.4)
        sent = time.time()
        child.send_signal(signal.SIGINT)
        out, err = child.communicate(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == 0, err
    res = json.loads(out.strip().splitlines()[-1])
    assert "caught" in res, f"{case}: not interrupted, finished after {res.get('finished')} s"
    latency = res["caught"] - sent
    print(f"{case}: KeyboardInterrupt {latency * 1e3:.0f} ms after SIGINT")
    assert latency < 0.5, f"{case}: {latency:.3f} s"
    assert res["usable"]
