"""CPU feature levels (docs/performance.md, "CPU feature levels"): tg1d.cpu_level() names the
level, TG1D_CPU=baseline forces the baseline (read once per process, so each level runs in a
child interpreter), each level is deterministic and the two agree to rounding."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import tg1d

# the SPEC section 7 problem's J and gradient of area0, printed as JSON (hex floats: every bit)
CHILD = """
import json, sys, tg1d
truth = tg1d.reference_truth()
p = truth.estimation_problem(2.5e5)
j, g = p.gradient(truth.observations(3, 100), wrt="area0")
print(json.dumps({"level": tg1d.cpu_level(), "j": float(j).hex(), "g": [float(x).hex() for x in g["area0"]]}))
"""


def run_child(value):
    env = dict(os.environ)
    env["TG1D_CPU"] = value
    out = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True,
                         env=env, timeout=300)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout.strip().splitlines()[-1])
    return d["level"], float.fromhex(d["j"]), np.array([float.fromhex(x) for x in d["g"]])


def test_cpu_level_names_a_level():
    assert tg1d.cpu_level() in ("baseline", "x86-64-v3")


def test_baseline_is_forced_deterministic_and_agrees_with_the_detected_level():
    lb, jb, gb = run_child("baseline")
    lb2, jb2, gb2 = run_child("baseline")
    ld, jd, gd = run_child("auto")
    assert lb == lb2 == "baseline"
    assert ld in ("baseline", "x86-64-v3")
    # deterministic per level: the same bits on a repeat
    assert jb == jb2 and np.array_equal(gb, gb2)
    # the levels differ by rounding only
    assert abs(jb - jd) <= 1e-12 * abs(jd)
    assert np.max(np.abs(gb - gd)) <= 1e-12 * np.max(np.abs(gd))
    if ld == "x86-64-v3":
        # fused multiply-adds: not the same computation
        assert not (jb == jd and np.array_equal(gb, gd))


def test_an_unknown_level_is_an_input_error():
    env = dict(os.environ)
    env["TG1D_CPU"] = "avx512"
    code = "import tg1d\ntry:\n    tg1d.cpu_level()\nexcept tg1d.InputError as e:\n    print('InputError', e)\n"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("InputError") and "TG1D_CPU" in out.stdout


@pytest.mark.skipif(os.environ.get("TG1D_CPU", "auto") not in ("", "auto"),
                    reason="this process's level is forced")
def test_this_process_runs_the_detected_level():
    ld, jd, gd = run_child("auto")
    assert tg1d.cpu_level() == ld
