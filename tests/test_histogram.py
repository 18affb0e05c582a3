"""The compiled pass of the distance_histogram observable against the bins' definition (numpy's searchsorted on the
stored edges, floor on the linear bins), at the edges' neighbours, outside the range, on non-finite values and in
float32 and float64."""
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from ep_plugins._histogram_loops import histogram_pass, log_table

_UINT = {4: np.uint32, 8: np.uint64}


def _reference(x, edges, lin_scale, nlin):
    xd = x.astype(np.float64)
    ok = (xd >= edges[0]) & (xd < edges[-1])
    log = np.bincount(np.searchsorted(edges, xd[ok], side="right") - 1, minlength=edges.size - 1)
    with np.errstate(invalid="ignore", over="ignore"):
        u = xd * lin_scale
    ok = (u >= 0) & (u < nlin)
    lin = np.bincount(np.floor(u[ok]).astype(np.int64), minlength=nlin)
    return log, lin


def _run(x, edges, lin_scale, nlin):
    tab, key0, shift = log_table(edges, x.dtype)
    log = np.zeros(edges.size - 1, np.int64)
    lin = np.zeros(nlin, np.int64)
    histogram_pass(x, x.view(_UINT[x.itemsize]), edges, tab, key0, shift, log, lin_scale, lin)
    return log, lin, tab


@settings(max_examples=60, deadline=None)
@given(lo=st.floats(-320, 300), decades=st.floats(0.01, 30), per=st.integers(1, 400), lin_max=st.floats(1e-3, 1e3),
       nlin=st.integers(1, 500), f32=st.booleans(), seed=st.integers(0, 2**32 - 1))
def test_histogram_pass_counts_every_value_in_the_bin_its_edges_define(lo, decades, per, lin_max, nlin, f32, seed):
    hi = min(lo + decades, 308.0)
    nlog = max(1, int(round((hi - lo) * per)))
    edges = np.logspace(lo, hi, nlog + 1)
    edges = edges[np.isfinite(edges) & (edges > 0)]
    if edges.size < 2 or not np.all(np.diff(edges) > 0):
        return
    rng = np.random.default_rng(seed)
    dtype = np.float32 if f32 else np.float64
    x = np.concatenate([10.0 ** rng.uniform(max(lo - 1, -323), min(hi + 1, 308), 5000), rng.uniform(-1, lin_max, 500),
                        edges, np.nextafter(edges, 0), np.nextafter(edges, np.inf),
                        [0.0, -0.0, -1.0, lin_max, np.inf, -np.inf, np.nan]])
    with np.errstate(over="ignore", under="ignore"):
        x = x.astype(dtype)
    log, lin, tab = _run(x, edges, nlin / lin_max, nlin)
    ref_log, ref_lin = _reference(x, edges, nlin / lin_max, nlin)
    assert np.array_equal(log, ref_log)
    assert np.array_equal(lin, ref_lin)
    assert tab.size <= 1 << 17  # stays in cache


def test_histogram_pass_on_the_default_bins_matches_the_former_numpy_form_away_from_the_edges():
    """The former form (floor of log10) put a value in the same bin unless it lay within round-off of an edge."""
    edges = np.logspace(-6, 1, 141)
    rng = np.random.default_rng(3)
    x = rng.uniform(0, 2.0, 200_000) ** 4
    log, lin, _ = _run(x, edges, 100.0, 250)
    with np.errstate(divide="ignore"):
        li = np.floor((np.log10(x) + 6) * 20)
    ok = (li >= 0) & (li < 140)
    assert np.array_equal(log, np.bincount(li[ok].astype(np.int64), minlength=140))
    assert lin.sum() == np.count_nonzero(x < 2.5)


def test_geometric_centres_are_finite_and_inside_their_bins_at_the_extremes_of_the_floats():
    """Edges near 1e±300 (a product of two overflows or underflows): every centre finite and strictly inside its bin;
    in the ordinary range the same numbers as sqrt(e_k e_k+1), so the files written before are unchanged."""
    from ep_plugins.observables import geometric_centres

    for lo, hi, n in ((-300, 300, 1800), (-320, -300, 40), (290, 308, 36), (-6, 1, 140)):
        e = np.logspace(lo, hi, n + 1)
        e = e[np.isfinite(e) & (e > 0)]
        c = geometric_centres(e)
        assert np.all(np.isfinite(c)) and np.all(c > e[:-1]) and np.all(c < e[1:])
    e = np.logspace(-6, 1, 141)
    assert np.array_equal(geometric_centres(e), np.sqrt(e[1:] * e[:-1]))


def test_a_scene_with_bins_over_the_whole_float_range_runs_and_writes_its_histogram(tmp_path):
    """P(x) on log bins from 1e-300 to 1e300 (and linear bins narrower than any distance) in float32 and float64:
    the run completes (the bin centres once overflowed at the end of the run and lost it) and every sample lands in
    a log bin."""
    import epframework as ep

    for dtype in ("float32", "float64"):
        scene = {"lattice": {"shape": [16, 16]}, "kernel": {"name": "eshelby", "kappa": 1.0}, "rule": {"name": "picard"},
                 "driver": {"name": "quasistatic", "avalanches": 30, "transient_strain": 0.2},
                 "observables": [{"name": "distance_histogram", "log_min": 1e-300, "log_max": 1e300, "bins_per_decade": 3,
                                  "lin_max": 1e-300, "lin_bins": 3}],
                 "numerics": {"dtype": dtype}, "seed": 2}
        r = ep.run(scene, output=tmp_path / f"{dtype}.h5")
        g = r.observables["distance_histogram"]
        assert r.complete and np.all(np.isfinite(g["log_bin"]))
        assert int(np.sum(g["log_counts"])) == int(g["samples"][0]) == 30 * 256
