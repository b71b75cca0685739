"""Batch estimation on all cores: results bitwise equal to the serial ones, errors kept."""

import numpy as np
import pytest

import tg1d


def _items(truth, n):
    items = []
    for k in range(n):
        obs = truth.observations(33, 100, noise=0.01, seed=10 + 2 * k)
        items.append((truth.estimation_problem(2.5e5), obs, {"beta": (1e4, 2e6)}))
    return items


def test_parallel_batch_is_bitwise_the_serial_batch(truth):
    items = _items(truth, 4)
    serial = tg1d.estimate_batch(items, threads=1)
    parallel = tg1d.estimate_batch(items, threads=2)
    assert len(serial) == len(parallel) == 4
    for s, p in zip(serial, parallel):
        assert s.x.tobytes() == p.x.tobytes()
        assert np.array_equal(s.history, p.history)
        assert abs(s.x[0] / 1.87e5 - 1) < 1e-2


def test_batch_errors_are_typed_and_name_the_item(truth):
    items = _items(truth, 2)
    bad = (items[1][0], items[1][1], {"beta": (3e5, 2e5)})
    with pytest.raises(tg1d.InputError, match=r"items\[1\].*lo = 300000 > hi = 200000"):
        tg1d.estimate_batch([items[0], bad])
    out = tg1d.estimate_batch([items[0], bad], return_errors=True)
    assert isinstance(out[0], tg1d.EstimateResult)
    assert isinstance(out[1], tg1d.InputError)


def test_batch_takes_the_estimate_options_and_caps_threads(truth):
    items = _items(truth, 2)
    out = tg1d.estimate_batch(items, threads=1, maxcor=3, maxls=5, gtol=None, global_search=None)
    assert all(r.n_scan == 0 for r in out)
    one = tg1d.estimate(items[0][0], items[0][1], params=items[0][2], maxcor=3, maxls=5, global_search="off")
    assert out[0].x.tobytes() == one.x.tobytes()
    # #18 defect 2: threads=100000 started 6 500 OS threads
    with pytest.raises(tg1d.InputError, match=r"`threads`.*100000.*256"):
        tg1d.estimate_batch(items, threads=100_000)
    with pytest.raises(tg1d.InputError, match="`threads`"):
        tg1d.estimate_batch(items, threads=0)


def test_batch_errors_keep_their_attributes(truth):
    items = _items(truth, 2)
    p = items[1][0]
    # beta = 1e9 breaks the CFL limit at the start: a located error
    bad = (p, items[1][1], {"beta": (1e4, 1e10)}, {"beta": 1e9})
    with pytest.raises(tg1d.CflError, match=r"items\[1\]: CFL") as e:
        tg1d.estimate_batch([items[0], bad], global_search="off")
    assert isinstance(e.value.node, int) and isinstance(e.value.step, int) and e.value.dt_max > 0
    out = tg1d.estimate_batch([items[0], bad], global_search="off", return_errors=True)
    assert isinstance(out[1], tg1d.CflError) and out[1].step == e.value.step


def test_batch_progress_prints_a_line_per_finished_item(truth, capsys):
    items = _items(truth, 2)
    bad = (items[1][0], items[1][1], {"beta": (1e4, 1e10)}, {"beta": 1e9})
    out = tg1d.estimate_batch([items[0], bad, items[1]], threads=2, max_iter=3,
                              global_search="off", return_errors=True, progress=True)
    err = capsys.readouterr().err
    lines = [l for l in err.splitlines() if l.startswith("tg1d: estimate_batch: item ")]
    assert len(lines) == 3, err
    by_item = {int(l.split()[3]): l for l in lines}
    assert sorted(by_item) == [0, 1, 2]
    # every line names its item, how many have finished, its J and iterations, its time
    assert sorted(l.split("(")[1].split(")")[0] for l in lines) == ["1/3", "2/3", "3/3"]
    for k in (0, 2):
        r = out[k]
        j_text = by_item[k].split("J = ")[1].split(",")[0]
        assert abs(float(j_text) / r.fun - 1) < 1e-6 and f", {r.nit} iterations, " in by_item[k]
        assert by_item[k].endswith(" s")
    assert "failed: CFL" in by_item[1] and isinstance(out[1], tg1d.CflError)
    # without progress: nothing
    tg1d.estimate_batch(items[:1], max_iter=1, global_search="off")
    assert "estimate_batch" not in capsys.readouterr().err
    with pytest.raises(tg1d.InputTypeError, match="`progress`"):
        tg1d.estimate_batch(items[:1], progress="yes")
