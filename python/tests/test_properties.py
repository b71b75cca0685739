"""Property tests (hypothesis) of the conversions."""

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import tg1d

finite = st.floats(min_value=0.1, max_value=10.0, allow_nan=False)


@settings(max_examples=30, deadline=None, database=None)
@given(st.lists(st.floats(min_value=-100, max_value=100, allow_nan=False), min_size=3, max_size=40, unique=True),
       finite)
def test_nodes_round_trip(nodes, a0):
    z = np.sort(np.asarray(nodes))
    assume(np.min(np.diff(z)) > 1e-9)
    v = tg1d.Vessel(nodes=z, area0=a0, beta=1e5)
    np.testing.assert_array_equal(v.z, z)
    np.testing.assert_array_equal(v.area0, np.full(z.size, a0))


@settings(max_examples=30, deadline=None, database=None)
@given(st.integers(1, 6), st.integers(1, 6), st.integers(0, 2**31 - 1))
def test_observations_round_trip(nz, nt, seed):
    rng = np.random.default_rng(seed)
    a = rng.uniform(0.5, 1.0, (nt, nz))
    a[rng.uniform(size=(nt, nz)) < 0.3] = np.nan
    q = rng.standard_normal((nt, nz))
    w = rng.uniform(0, 2, (nt, nz))
    o = tg1d.Observations(z=rng.uniform(0, 1, nz), t=rng.uniform(0, 1, nt), area=a, flux=q, weight_area=w)
    np.testing.assert_array_equal(o.area, a)
    np.testing.assert_array_equal(o.flux, q)
    np.testing.assert_array_equal(o.weight_area, w)
    assert o.n_measured == np.count_nonzero(~np.isnan(a)) + nt * nz
