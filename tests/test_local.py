"""The local exact scheme (``numerics.scheme: local``, ``epframework/engine/local.py``).

The tree bound and the candidate list first (hypothesis, worst cases), then whole runs: the stress
equals its exact recomputation after every avalanche, resume after a crash or SIGKILL is bit-identical,
the statistics equal the exact scheme's, no compiled loop of a run goes through numba's compile path
per call, and the loop loads from numba's cache in a fresh process.
"""
from __future__ import annotations

import math
import os

import numpy as np
import pytest
from engine_helpers import cache_probe_twice, eshelby_gq, slow_dispatch_calls, step
from hypothesis import given, settings
from hypothesis import strategies as st

from epframework.engine import Propagator
from epframework.engine import local as lo
from epframework.engine.propagator import pad3, reflect

SHAPES = [(16, 8), (12, 10), (24, 6), (8, 8, 4), (6, 5, 4), (4, 8, 12), (7, 9)]


def case(rng, shape, kind):
    """A kernel (Eshelby of random κ down to 0, symmetrized random, or quenched-random-like: a random
    symmetric G_q ≤ 0), a random K with some sites active, pending strains of random sign and size,
    stresses U(0, 1), thresholds U(0.8, 1.2); the work bundle with K filled in."""
    if kind == "eshelby":
        op = Propagator(eshelby_gq(shape, float(rng.choice([0.0, 1e-6, rng.uniform(0, 1)]))))
    elif kind == "symmetrized":
        u = rng.uniform(0, 1, shape)
        op = Propagator(-(u + reflect(u)) / 2)
    else:  # quenched: a random kernel with a few large values
        u = rng.pareto(1.5, shape)
        op = Propagator(-(u + reflect(u)) / 2)
    n = op.n
    w = lo.make_work(op)
    nk = int(rng.integers(1, min(12, n)))
    ks = rng.choice(n, size=nk, replace=False)
    active = np.zeros(n, np.uint8)
    active[ks[rng.uniform(size=nk) < 0.5]] = 1
    s3 = pad3(op.shape)
    for k, j in enumerate(ks):
        w.klist[k] = j
        w.kpos[j] = k
        w.kc[k] = np.unravel_index(j, s3)
        w.P[k] = rng.choice([0.0, 1.0]) * rng.normal() * 10 ** rng.uniform(-3, 1)
    w.st[0]["nk"] = nk
    w.st[0]["m"] = int(active.sum())
    sigma = rng.uniform(0.0, 1.0, n)
    thr = rng.uniform(0.8, 1.2, n)
    return op, w, ks, active, sigma, thr


def abs_conv(op, w, ks, src):
    """``Σ_k |G(i − k)| src_k`` at every site i, with no self term (site i = k gets 0 from k)."""
    g = np.abs(w.g64).copy()
    g[0, 0, 0] = 0.0
    s3 = pad3(op.shape)
    out = np.zeros(s3)
    for k, j in enumerate(ks):
        out += src[k] * np.roll(g, np.unravel_index(j, s3), axis=(0, 1, 2))
    return out.ravel()


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), shape=st.sampled_from(SHAPES),
       kind=st.sampled_from(["eshelby", "symmetrized", "quenched"]), b=st.floats(0.0, 3.0))
def test_box_bound_is_at_least_every_sites_bound_and_the_list_holds_every_site_that_can_pass(seed, shape, kind, b):
    """1. For every box of every level and every site i of it outside K, ``Σ_k |G_ik| P̄_k`` is at most
    the box's bound ``Σ_k P̄_k T_ℓ[Δ_k]`` (the tables and the tiling are right, odd axes included).
    2. After a listing with strain budget b, every site that some strain path with |P_k(t) − P_k| ≤ b
    on the active sites of K can put above its threshold is listed: for i outside K the worst case is
    ``σ_i + Σ_k G_ik P_k + b Σ_{k active} |G_ik|``, for an inactive j of K the same with its own term
    ``G_jj P_j`` exact (active sites are never listed)."""
    rng = np.random.default_rng(seed)
    op, w, ks, active, sigma, thr = case(rng, shape, kind)
    nk = len(ks)
    lo.build_tree(sigma, thr, w)
    nc = lo.relist(sigma, thr, active, w, b)
    pbar = w.pbar[:nk].copy()
    assert np.array_equal(pbar, np.abs(w.P[:nk]) + b * active[ks])
    site_b = abs_conv(op, w, ks, pbar)
    groups = lo.group_sources(w, nk)
    s3 = pad3(op.shape)
    coords = np.indices(s3).reshape(3, -1)
    out_k = w.kpos[: op.n] < 0
    lvl = w.lvl
    for ell in range(1, lvl.shape[0]):
        n, s = lvl[ell, :3], lvl[ell, 3:6]
        box = ((coords[0] >> s[0]) * n[1] + (coords[1] >> s[1])) * n[2] + (coords[2] >> s[2])
        bb = np.array([lo.box_bound(w.lvl, w.tab, ell, *np.unravel_index(bx, tuple(n)), *groups)
                       for bx in range(int(np.prod(n)))])
        assert np.all(site_b[out_k] <= bb[box[out_k]] * (1 + 1e-12)), ell
        gaps = np.full(int(np.prod(n)), np.inf)
        np.minimum.at(gaps, box, thr - sigma)
        assert np.array_equal(w.tree[lvl[ell, 6]: lvl[ell, 6] + gaps.size], gaps)
    moved = sigma + op.convolve_exact(np.bincount(ks, weights=w.P[:nk], minlength=op.n))
    worst = moved + abs_conv(op, w, ks, b * active[ks].astype(float))
    can_pass = set(np.flatnonzero((worst > thr) & (active == 0)).tolist())
    listed = set(w.cand[:nc].tolist())
    assert can_pass <= listed, can_pass - listed
    assert len(listed) == nc and all(w.cpos[w.cand[c]] == c for c in range(nc))
    assert not any(active[list(listed)]) if listed else True


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**31), shape=st.sampled_from(SHAPES),
       kind=st.sampled_from(["eshelby", "symmetrized", "quenched"]), b=st.floats(0.0, 3.0), radius=st.integers(0, 6),
       nf=st.integers(1, 30))
def test_the_list_holds_every_site_that_can_pass_with_a_far_field_pending(seed, shape, kind, b, radius, nf):
    """With a pending far list F (engine/farfield.py: sources whose near columns are in σ and whose far columns are
    not), the box-wise far bound (level lc and above, added in two batches) holds at every site and every box above,
    and the listing keeps the claim: every site that some strain path within the budget can put above its
    threshold, with the exact far field added, is listed; the boxes it opened are watched (their σ made exact, to
    round-off) and no other site's σ changed."""
    from epframework.engine import farfield as ff

    rng = np.random.default_rng(seed)
    op, w, ks, active, sigma, thr = case(rng, shape, kind)
    nk = len(ks)
    s3 = pad3(op.shape)
    w, _ = lo.deferring_work(w, radius, 64)
    sites = rng.integers(0, op.n, nf)
    amps = rng.normal(size=nf) * 10 ** rng.uniform(-3, 0, nf)
    w.fsites[:nf], w.famps[:nf] = sites, amps
    far = w.far[0]
    half = nf // 2
    far["nf"] = half
    lo.far_add_bounds(w, 0, half)
    far["nf"] = nf
    lo.far_add_bounds(w, half, nf)
    far["bfar"] = far["gfar"] * np.abs(amps).sum()
    gfar = ff.far_kernel(w.g64, w.radii)
    far_exact = np.zeros(s3)
    for j, a in zip(sites, amps, strict=True):
        far_exact += a * np.roll(gfar, np.unravel_index(j, s3), axis=(0, 1, 2))
    far_exact = far_exact.ravel()
    summed = np.array([ff.far_sum(i, w.g64, w.fsites, w.famps, nf, w.radii) for i in range(op.n)])
    assert np.allclose(summed, far_exact, rtol=0, atol=1e-12 * (1 + np.abs(amps).sum()))
    assert np.all(np.abs(far_exact) <= far["bfar"] * (1 + 1e-12) + 1e-300)
    coords = np.indices(s3).reshape(3, -1)
    lvl, lc = w.lvl, int(far["lc"])
    for ell in range(lc, lvl.shape[0]):  # every box's far bound holds its sites' far sums
        n, sh = lvl[ell, :3], lvl[ell, 3:6]
        box = ((coords[0] >> sh[0]) * n[1] + (coords[1] >> sh[1])) * n[2] + (coords[2] >> sh[2])
        assert np.all(np.abs(far_exact) <= w.ftree[lvl[ell, 7] + box] * (1 + 1e-9) + 1e-300), ell
    before = sigma.copy()
    lo.build_tree(sigma, thr, w)
    nc = lo.relist(sigma, thr, active, w, b)
    watched = np.zeros(op.n, bool)
    watched[lo.watched_sites(w)] = True
    assert np.allclose(sigma[watched], before[watched] + far_exact[watched], rtol=0, atol=1e-12 * (1 + np.abs(amps).sum()))
    assert np.array_equal(sigma[~watched], before[~watched])
    moved = before + op.convolve_exact(np.bincount(ks, weights=w.P[:nk], minlength=op.n)) + far_exact
    worst = moved + abs_conv(op, w, ks, b * active[ks].astype(float))
    can_pass = set(np.flatnonzero((worst > thr) & (active == 0)).tolist())
    listed = set(w.cand[:nc].tolist())
    assert can_pass <= listed, can_pass - listed
    assert len(listed) == nc and not any(active[list(listed)]) if listed else True


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), shape=st.sampled_from(SHAPES + [(1, 1), (2, 2, 2), (5, 1, 3), (33, 32)]),
       dtype=st.sampled_from([np.float32, np.float64]), scalar=st.booleans())
def test_the_tree_holds_every_boxs_minimum_gap(seed, shape, dtype, scalar):
    """``build_tree`` (level-1 boxes written once, sides 1 or 2 per axis, then the levels above) against numpy's
    minimum of ``Σth_i − σ_i`` (float64) over each box's sites, at every level: float32 and float64 stresses,
    a uniform threshold (a scalar, as the loop passes it) or an array, odd and one-site axes; a stale tree is
    overwritten."""
    rng = np.random.default_rng(seed)
    op = Propagator(eshelby_gq(shape, 1.0))
    w = lo.make_work(op)
    sigma = rng.uniform(-1.0, 1.0, op.n).astype(dtype)
    thr = 0.9 if scalar else rng.uniform(0.5, 1.5, op.n)
    w.tree[:] = rng.uniform(-5.0, 5.0, w.tree.size)  # stale values must not survive
    lo.build_tree(sigma, thr, w)
    gaps_sites = np.asarray(thr, np.float64) - sigma.astype(np.float64)
    coords = np.indices(pad3(op.shape)).reshape(3, -1)
    lvl = w.lvl
    for ell in range(1, lvl.shape[0]):
        n, s = lvl[ell, :3], lvl[ell, 3:6]
        box = ((coords[0] >> s[0]) * n[1] + (coords[1] >> s[1])) * n[2] + (coords[2] >> s[2])
        gaps = np.full(int(np.prod(n)), np.inf)
        np.minimum.at(gaps, box, np.broadcast_to(gaps_sites, (op.n,)))
        assert np.array_equal(w.tree[lvl[ell, 6]: lvl[ell, 6] + gaps.size], gaps), ell


def test_levels_tile_every_axis_exactly():
    for shape3, top in [((1, 48, 32), 5), ((1, 33, 33), 1), ((128, 128, 4), 7), ((1, 1, 1), 1)]:
        lvl = lo.levels(shape3)
        assert lvl.shape[0] == top + 1
        for row in lvl:
            assert all(int(row[a]) << int(row[3 + a]) == shape3[a] for a in range(3))


@pytest.mark.parametrize("shape,radius,dtype", [((32, 32), 4, np.float64), ((24, 16), 2, np.float32),
                                                 ((8, 8, 6), 1, np.float64)])
def test_avalanches_with_the_far_field_deferred_keep_every_site_stable_and_the_stress_exact_after_a_flush(
        shape, radius, dtype):
    """The local avalanche with syncs that add near columns and defer far columns (engine/farfield.py), driven
    quasistatically with the weakest site of the exact gaps (σ + the far sum; best first over the tree): after
    every avalanche every site is stable counting the pending far field (0 at the watched sites, whose σ holds it),
    the weakest site is numpy's argmin of those gaps, and after each flush (every 7th avalanche) σ equals Σ(0) + γ +
    G ∗ ε to round-off; with the deferral off the same loop adds full columns."""
    from epframework.state import Streams

    op = Propagator(eshelby_gq(shape, 1.0), dtype=dtype)
    av = lo.LocalAvalanche(op, 1.0, 1.0, Streams(3).compiled("rule"), 10**9, 10**6)
    av.defer_far_field(radius=radius)
    w = av.w
    assert w.far[0]["gfar"] > 0.0
    rng = np.random.default_rng(1)
    sigma0 = (rng.normal(0.0, 0.1, op.n) - 0.3).astype(dtype)
    sigma = sigma0.copy()
    thr = np.ones(op.n, dtype)
    eps = np.zeros(op.n, np.float64)
    active = np.zeros(op.n, np.uint8)
    gamma = 0.0
    tol = 1e-9 if dtype == np.float64 else 2e-4
    near = updated = 0
    for k in range(120):
        j, x = av.weakest(sigma, thr, 1e-9 if dtype == np.float64 else 1e-6)
        gaps = thr - (sigma.astype(np.float64) + av.pending_far())
        assert j == int(np.argmin(gaps)) and x == gaps[j], k
        amount = max(x, 0.0)
        sigma += dtype(amount)
        gamma += float(dtype(amount))
        status, *_ = av.run(sigma, thr, active, eps, int(j))
        assert status == lo.DONE and not active.any()
        if w.far[0]["tree_ok"]:  # built at the end (the far bound off the unwatched boxes), for the driver's search
            updated += 1
        assert np.all(sigma.astype(np.float64) + av.pending_far() <= thr + tol), k
        if k % 7 == 6:
            av.flush_far(sigma)
            exact = sigma0.astype(np.float64) + gamma + op.convolve_exact(eps)
            assert np.max(np.abs(exact - sigma)) < tol * 10, k
    near = av.counts["near_columns"]
    assert near > 100 and av.counts["columns"] == 0  # every sync deferred its far columns
    assert updated > 60
    av.flush_far(sigma)
    av.defer_far_field(False)
    before = av.counts["columns"]
    lo.build_tree(sigma, thr, w)
    x = thr - sigma
    j = int(np.argmin(x))
    sigma += dtype(max(float(x[j]), 0.0))
    av.run(sigma, thr, active, eps, j)
    assert av.counts["near_columns"] == near and av.counts["columns"] > before


# --------------------------------------------------------------------------- whole runs
def scene(path, shape=(16, 16), avalanches=300, scheme="local", **numerics):
    return {
        "lattice": {"shape": list(shape)},
        "kernel": {"name": "eshelby", "kappa": 1.0},
        "rule": {"name": "picard"},
        "driver": {"name": "quasistatic", "avalanches": avalanches, "transient_strain": 1.0},
        "observables": [{"name": "xmin"}, {"name": "avalanches"}, {"name": "stress"}],
        "numerics": {"scheme": scheme, **numerics},
        "output": {"path": str(path)},
        "seed": 1,
    }


def driven(d, registry=None):
    from epframework.config import scene_model, validate_scene
    from epframework.simulation import Simulation

    sim = Simulation(validate_scene(d) if registry is None else scene_model(registry).model_validate(d),
                     registry=registry) if registry is not None else Simulation(validate_scene(d))
    sim.build()
    return sim


@pytest.mark.parametrize("shape,dtype,fft", [((16, 16), "float64", "auto"), ((24, 20), "float32", 3),
                                             ((8, 8, 4), "float64", 2)])
def test_stress_equals_its_exact_recomputation_after_every_avalanche(tmp_path, shape, dtype, fft):
    """σ = Σ(0) + γ + G ∗ ε after every avalanche (columns and FFT syncs, 2D and 3D), and the state
    is stable at its end; every work array is at rest."""
    sim = driven(scene(tmp_path / "r.h5", shape=shape, dtype=dtype, fft_threshold=fft))
    av = sim.rule.scheme.av
    tol = 1e-10 if dtype == "float64" else 1e-4
    for _ in range(150):
        step(sim)
        assert sim.rule.resync(sim.state, sim.op, apply=False) < tol
        assert np.all(sim.rule.distances(sim.state) >= -tol)
        assert np.all(av.w.kpos == -1) and np.all(av.w.cpos == -1) and not av.w.tflag.any()
        assert not sim.state["active"].any()
    assert av.counts["syncs"] > 150 and av.counts["activations"] > 150


@pytest.mark.parametrize("case", ["lattice_law_redrawn", "lattice_law_residual_noise"])
def test_renewals_with_redraws_and_kicks_keep_the_stress_exact(tmp_path, case):
    from lattice_laws import law_scene, registry

    reg = registry()
    rule = {"name": "lattice_law", "renewal": "redrawn", "threshold_std": 0.4} if case.endswith("redrawn") else \
        {"name": "lattice_law", "renewal": "residual_noise", "noise_std": 0.05}
    d = law_scene("picard", tmp_path / "r.h5", avalanches=100, rule=rule)
    d["numerics"].update(scheme="local")
    sim = driven(d, reg)
    for _ in range(100):
        step(sim)
        assert sim.rule.resync(sim.state, sim.op, apply=False) < 1e-10
        assert np.all(sim.rule.distances(sim.state) >= -1e-10)


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_resume_after_a_crash_is_bit_identical(tmp_path, dtype):
    from reliability_helpers import assert_identical, datasets, small_scene

    from epframework.config import validate_scene
    from epframework.simulation import Simulation, resume_run

    class Stop(BaseException):
        pass

    def stop(sim):
        if sim.state.counters["avalanches"] == 137:
            raise Stop

    ref = tmp_path / "ref.h5"
    Simulation(validate_scene(small_scene(ref, scheme="local", dtype=dtype, fft_threshold=3))).run()
    p = tmp_path / "crash.h5"
    with pytest.raises(Stop):
        Simulation(validate_scene(small_scene(p, scheme="local", dtype=dtype, fft_threshold=3))).run(progress=stop)
    resume_run(p)
    assert_identical(p, datasets(ref))


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork and POSIX signals")
def test_sigkill_then_resume_is_bit_identical(tmp_path):
    import random
    import signal
    import time

    from reliability_helpers import assert_identical, datasets, small_scene

    from epframework.config import validate_scene
    from epframework.simulation import Simulation, resume_run

    sc = validate_scene(small_scene(tmp_path / "ref.h5", shape=(24, 24), avalanches=300, every=20, scheme="local",
                                    dtype="float32"))
    Simulation(sc).run()
    ref = datasets(tmp_path / "ref.h5")
    rng = random.Random(7)
    t0 = time.perf_counter()
    Simulation(sc).run(output=str(tmp_path / "t.h5"))
    duration = time.perf_counter() - t0
    killed = 0
    for i in range(8):
        out = tmp_path / f"k{i}.h5"
        pid = os.fork()
        if pid == 0:
            code = 0
            try:
                Simulation(sc).run(output=str(out), force=True)
            except BaseException:
                code = 3
            os._exit(code)
        time.sleep(rng.uniform(0.2, 0.9) * duration)
        os.kill(pid, signal.SIGKILL)
        _, status = os.waitpid(pid, 0)
        if os.WIFSIGNALED(status):
            killed += 1
            if out.exists():
                resume_run(out)
            else:
                Simulation(sc).run(output=str(out))
        assert_identical(out, ref)
    assert killed >= 4


def _run_stats(path, scheme, shape, n):
    import h5py

    from epframework.config import validate_scene
    from epframework.simulation import Simulation

    d = scene(path, shape=shape, avalanches=n, scheme=scheme)
    d["driver"]["transient_strain"] = 2.0
    Simulation(validate_scene(d)).run()
    with h5py.File(path) as f:
        o = f["observables"]
        steady = o["stress/steady"][()].astype(bool)
        return {"x_min": o["xmin/x_min"][()], "stress": o["stress/stress"][()][steady], "size": o["avalanches/size"][()]}


def test_statistics_equal_the_exact_schemes(tmp_path):
    """L = 32, 4000 avalanches each from different streams of the same law: <x_min>, the flow stress
    and the mean avalanche size agree within 3.5 combined block error bars (each a test at ~5e-4 for
    a correct scheme; the two schemes use their random numbers differently, so runs are independent)."""
    from epframework.analysis import block_sem

    a = _run_stats(tmp_path / "a.h5", "exact", (32, 32), 4000)
    b = _run_stats(tmp_path / "b.h5", "local", (32, 32), 4000)
    for k in ("x_min", "stress", "size"):
        err = math.hypot(block_sem(a[k]), block_sem(b[k]))
        print(f"\n{k}: exact {a[k].mean():.6g}, local {b[k].mean():.6g} ± {err:.2g}")
        assert abs(a[k].mean() - b[k].mean()) < 3.5 * err, k


@pytest.mark.parametrize("scheme", ["local", "exact", "euler"])
def test_the_loop_never_goes_through_the_compile_path_per_call(tmp_path, scheme):
    """After warm-up, 50 avalanches of a tiny run call numba's ``Dispatcher._compile_for_args`` (the slow
    path taken when the fast type match fails, ~1 ms a call) at most twice."""
    sim = driven(scene(tmp_path / "r.h5", shape=(12, 12), scheme=scheme))
    calls = slow_dispatch_calls(sim)
    assert len(calls) <= 2, calls[:5]


CACHE_PROBE = """
import os, sys, json
os.environ['EPFRAMEWORK_DISABLE_PLUGIN_AUTOLOAD'] = '1'
from epframework.config import validate_scene
from epframework.simulation import Simulation
scene = validate_scene({'lattice': {'shape': [10, 8]}, 'kernel': {'name': 'eshelby'}, 'rule': {'name': 'picard'},
                        'driver': {'name': 'quasistatic', 'avalanches': 20, 'transient_strain': 0.0},
                        'numerics': {'scheme': 'local'}, 'output': {'path': os.path.join(sys.argv[1], 'r.h5')}})
sim = Simulation(scene)
sim.run(force=True)
import epframework.engine.local as lo
out = {}
for name, d in [('avalanche', sim.rule.loop.avalanche), ('relist', lo.relist), ('flush', lo.flush)]:
    out[name] = [sum(d.stats.cache_hits.values()), sum(d.stats.cache_misses.values())]
print(json.dumps(out))
"""


def test_the_loop_loads_from_cache_in_a_fresh_process(tmp_path):
    """Two fresh processes with an empty scheme cache: the second compiles nothing (the work bundle, a
    namedtuple of arrays, is a type numba's cache keys)."""
    stats = cache_probe_twice(CACHE_PROBE, tmp_path)
    first, second = stats
    assert first["avalanche"][1] >= 1
    for name, (hits, misses) in second.items():  # relist and flush are compiled into the loop
        assert misses == 0, (name, hits, misses)
    assert second["avalanche"][0] >= 1


def test_local_is_refused_under_a_time_driven_driver(tmp_path):
    from epframework.config import validate_scene
    from epframework.errors import SceneError
    from epframework.simulation import Simulation

    d = scene(tmp_path / "r.h5")
    d["driver"] = {"name": "strain_rate", "rate": 0.05, "strain": 0.3, "transient_strain": 0.1, "sample_strain": 0.05}
    d["observables"] = [{"name": "flow"}]
    with pytest.raises((SceneError, ValueError), match="local"):
        Simulation(validate_scene(d)).build()


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), shape=st.sampled_from(SHAPES + [(5, 3), (3, 3, 3)]), n=st.integers(0, 13),
       dtype=st.sampled_from(["float64", "float32"]))
@pytest.mark.slow
def test_column_pass_is_bit_identical_to_one_column_at_a_time(seed, shape, n, dtype):
    """The sync's column pass adds four columns per sweep of a row (one load and store per element):
    every element must get the same additions in the same order as from one :func:`add_column` per
    source, bit for bit, with repeated sources and sources on a row's wrap-around points."""
    from epframework.engine.propagator import add_column

    rng = np.random.default_rng(seed)
    op = Propagator(eshelby_gq(shape, float(rng.uniform(0, 1))), dtype=np.dtype(dtype))
    w = lo.make_work(op, np.dtype(dtype))
    sites = rng.integers(0, op.n, max(n, 1)).astype(np.int64)
    if n > 2:
        sites[1] = sites[0]  # a site twice
    amt = (rng.normal(size=max(n, 1)) * 10.0 ** rng.uniform(-3, 1, max(n, 1))).astype(dtype)
    sigma = rng.uniform(0.0, 1.0, op.n).astype(dtype)
    ref = sigma.copy()
    for k in range(n):
        add_column(ref, w.greal3, int(sites[k]), amt[k])
    lo.add_columns(sigma, w, sites, amt, n)
    assert sigma.dtype == ref.dtype and np.array_equal(sigma, ref)
