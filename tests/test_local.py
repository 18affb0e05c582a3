"""The local exact scheme (``numerics.scheme: local``, ``epframework/engine/local.py``).

The tree bound and the candidate list first (hypothesis, worst cases), then whole runs: the stress
equals its exact recomputation after every avalanche, resume after a crash or SIGKILL is bit-identical,
the statistics equal the exact scheme's, no compiled loop of a run goes through numba's compile path
per call, and the loop loads from numba's cache in a fresh process.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from epframework.engine import Propagator
from epframework.engine import local as lo
from epframework.engine.propagator import pad3, reflect
from epframework.lattice import lattice_q2


def eshelby_gq(shape, kappa=1.0):
    q2s = lattice_q2(shape)
    if len(shape) == 2:
        qx2, qy2 = q2s
        num, q2 = 4.0 * qx2 * qy2, qx2 + qy2
    else:
        qx2, qy2, qz2 = q2s
        q2 = qx2 + qy2 + qz2
        num = 4.0 * qx2 * qy2 + qz2 * q2
    with np.errstate(invalid="ignore", divide="ignore"):
        g = -num / (q2 * q2)
    g.flat[0] = -kappa
    return g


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


def worst_case_list(op, w, sigma, thr, active):
    """The sites that some strain path with ``|P_k(t)| ≤ R_k`` on every source of K (each site's own worst
    signs) can put above threshold: for i outside K, ``Σth_i − σ_i < Σ_k |G_ik| R_k``; for an inactive j of K
    the same with its own term ``G_jj P_j`` exact (its P_j is frozen while it is inactive); never an
    active site. Returns the set and the bounds ``Σ_{k≠i} |G_ik| R_k`` at every site."""
    st_ = w.st[0]
    nk = int(st_["nk"])
    ks = w.klist[:nk].copy()
    bound = abs_conv(op, w, ks, w.pbar[:nk])
    gap = thr - sigma
    gap[ks] -= w.g64[0, 0, 0] * w.P[:nk]
    return set(np.flatnonzero((gap < bound) & (active == 0)).tolist()), bound


def check_epoch(op, w, sigma, thr, active):
    """The invariants of an epoch (docs/architecture.md, The local scheme): the list holds every site that
    can pass; every unwatched site lies in exactly one frontier box, whose bound is at least every such
    site's bound and whose stored minimum gap is the tree's; every watched entry's bound is at least its
    site's; the lookups agree with the lists."""
    st_ = w.st[0]
    n = op.n
    can_pass, bound = worst_case_list(op, w, sigma, thr, active)
    nc, nw, nf = int(st_["nc"]), int(st_["nw"]), int(st_["nf"])
    listed = set(w.cand[:nc].tolist())
    assert can_pass <= listed, can_pass - listed
    assert len(listed) == nc and all(w.cpos[w.cand[c]] == c for c in range(nc))
    assert not any(active[list(listed)]) if listed else True
    assert np.count_nonzero(w.cpos[:n] >= 0) == nc
    watched = np.zeros(n, bool)
    watched[w.wsite[:nw]] = True
    assert np.array_equal(w.wpos[:n] >= 0, watched) and all(w.wpos[w.wsite[x]] == x for x in range(nw))
    assert all(watched[w.klist[: int(st_["nk"])]])
    assert np.all(w.wbeta[:nw] >= bound[w.wsite[:nw]] * (1 - 1e-12))
    s3 = pad3(op.shape)
    cover = np.zeros(s3, np.int64)
    gap = (thr - sigma).reshape(s3)
    for f in range(nf):
        ell, b0, b1, b2 = w.fbox[f]
        s = w.lvl[ell, 3:6]
        sl = tuple(slice(int(b) << int(sa), (int(b) + 1) << int(sa)) for b, sa in zip((b0, b1, b2), s, strict=True))
        cover[sl] += 1
        box_sites = np.zeros(s3, bool)
        box_sites[sl] = True
        box_sites = box_sites.ravel() & ~watched
        lv = w.lvl[ell]
        assert w.fgap[f] == w.tree[lv[6] + (b0 * lv[1] + b1) * lv[2] + b2]
        if box_sites.any():  # its unwatched sites' σ and thresholds are those of the tree's build
            assert w.fgap[f] <= gap.ravel()[box_sites].min()
            assert w.fbeta[f] >= bound[box_sites].max() * (1 - 1e-12), (f, ell)
        assert w.fgap[f] >= w.fbeta[f]
    cover = cover.ravel()
    assert np.all(cover[~watched] == 1) and np.all(cover[watched] <= 1)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), shape=st.sampled_from(SHAPES),
       kind=st.sampled_from(["eshelby", "symmetrized", "quenched"]), b=st.floats(1e-3, 3.0), steps=st.integers(0, 8))
def test_the_frontier_and_the_list_hold_every_site_that_can_pass_after_any_charges(seed, shape, kind, b, steps):
    """An epoch from a random K (some active, random pending strains), then a random sequence of what the
    loop does: a reservation raised (a budget round, a kick), a watched site entering K (an activation,
    charged b), an active site turning off (its threshold redrawn, retested). After each, the invariants
    of :func:`check_epoch` hold, on random 2D/3D lattices with odd axes, κ → 0, symmetrized and
    heavy-tailed random kernels; the reservations are |P_k| + b (active) or |P_k| at the epoch's start."""
    from epframework.engine.schemes.local_template import _enter_k

    rng = np.random.default_rng(seed)
    op, w, ks, active, sigma, thr = case(rng, shape, kind)
    nk = len(ks)
    lo.build_tree(sigma, thr, w)
    lo.start_epoch(sigma, thr, active, w, b)
    assert np.array_equal(w.pbar[:nk], np.abs(w.P[:nk]) + b * active[ks])
    check_epoch(op, w, sigma, thr, active)
    st_ = w.st[0]
    for _ in range(steps):
        what = rng.integers(3)
        nk = int(st_["nk"])
        if what == 0:  # raise some reservations
            srcs = rng.choice(nk, size=int(rng.integers(1, nk + 1)), replace=False).astype(np.int64)
            dels = 10 ** rng.uniform(-4, 0.5, srcs.size)
            lo.charge(sigma, thr, active, w, srcs, dels, srcs.size)
        elif what == 1:  # a watched site outside K (a candidate if any) turns on and enters K
            nc, nw = int(st_["nc"]), int(st_["nw"])
            pool = w.cand[:nc] if nc else w.wsite[:nw][w.kpos[w.wsite[:nw]] < 0]
            if pool.size == 0 or nk >= op.n:
                continue
            j = int(rng.choice(pool))
            if w.cpos[j] >= 0:  # leave the list, as an activation does
                p, last = w.cpos[j], w.cand[nc - 1]
                w.cand[p], w.cpos[last], w.cpos[j] = last, p, -1
                st_["nc"] = nc - 1
            active[j] = 1
            w.wskip[w.wpos[j]] = 1
            _enter_k(w, j)
            lo.reserve(sigma, thr, active, w, nk, b)
        else:  # an active site turns off with a new threshold
            on = np.flatnonzero(active)
            if on.size == 0:
                continue
            j = int(rng.choice(on))
            active[j] = 0
            thr[j] = rng.uniform(0.8, 1.2)
            lo.retest(sigma, thr, w, j)
        check_epoch(op, w, sigma, thr, active)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), shape=st.sampled_from(SHAPES), kind=st.sampled_from(["eshelby", "quenched"]))
def test_pair_bound_bounds_every_pair_of_sites_of_the_two_boxes(seed, shape, kind):
    """``pair_bound(ℓ, a, k)`` is at least ``|G_ik|`` for every site i of the level-ℓ box of a and every
    k' ≠ i of the level-ℓ box of k (the coarsened tables included), and the tree's boxes hold their sites'
    minimum gaps."""
    rng = np.random.default_rng(seed)
    op, w, ks, active, sigma, thr = case(rng, shape, kind)
    s3 = pad3(op.shape)
    g = np.abs(w.g64)
    coords = np.indices(s3).reshape(3, -1).T
    for _ in range(30):
        ell = int(rng.integers(0, w.lvl.shape[0]))
        s = w.lvl[ell, 3:6] if ell else np.zeros(3, np.int64)
        a = coords[rng.integers(op.n)] >> s << s
        k = coords[rng.integers(op.n)]
        kb = k >> s << s
        pb = lo.pair_bound(w, ell, *(int(x) for x in a), *(int(x) for x in k))
        side = 1 << s
        worst = 0.0
        for i in np.ndindex(*side):
            for kk in np.ndindex(*side):
                d = tuple((int(a[x] + i[x]) - int(kb[x] + kk[x])) % s3[x] for x in range(3))
                if any(d):
                    worst = max(worst, g[d])
        assert pb >= worst, (ell, a, k, pb, worst)
    lo.build_tree(sigma, thr, w)
    lvl = w.lvl
    for ell in range(1, lvl.shape[0]):
        n, s = lvl[ell, :3], lvl[ell, 3:6]
        box = ((coords[:, 0] >> s[0]) * n[1] + (coords[:, 1] >> s[1])) * n[2] + (coords[:, 2] >> s[2])
        gaps = np.full(int(np.prod(n)), np.inf)
        np.minimum.at(gaps, box, thr - sigma)
        assert np.array_equal(w.tree[lvl[ell, 6]: lvl[ell, 6] + gaps.size], gaps)


def test_levels_tile_every_axis_exactly():
    for shape3, top in [((1, 48, 32), 5), ((1, 33, 33), 1), ((128, 128, 4), 7), ((1, 1, 1), 1)]:
        lvl = lo.levels(shape3)
        assert lvl.shape[0] == top + 1
        for row in lvl:
            assert all(int(row[a]) << int(row[3 + a]) == shape3[a] for a in range(3))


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


def step(sim):
    load = sim.driver.load(sim.state, sim.rule)
    ev = sim.rule.relax(sim.state, sim.op, load)
    sim.state.counters["avalanches"] += 1
    return ev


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
    from numba.core.dispatcher import Dispatcher

    sim = driven(scene(tmp_path / "r.h5", shape=(12, 12), scheme=scheme))
    for _ in range(30):
        step(sim)
    calls = []
    orig = Dispatcher._compile_for_args

    def counting(self, *a, **kw):
        calls.append(self.py_func.__name__)
        return orig(self, *a, **kw)

    Dispatcher._compile_for_args = counting
    try:
        for _ in range(50):
            step(sim)
    finally:
        Dispatcher._compile_for_args = orig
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
for name, d in [('avalanche', sim.rule.loop.avalanche), ('charge', lo.charge), ('flush', lo.flush)]:
    out[name] = [sum(d.stats.cache_hits.values()), sum(d.stats.cache_misses.values())]
print(json.dumps(out))
"""


def test_the_loop_loads_from_cache_in_a_fresh_process(tmp_path):
    """Two fresh processes with an empty scheme cache: the second compiles nothing (the work bundle, a
    namedtuple of arrays, is a type numba's cache keys)."""
    env = dict(os.environ, EPFRAMEWORK_CACHE_DIR=str(tmp_path / "cache"))
    stats = []
    for i in range(2):
        (tmp_path / f"run{i}").mkdir()
        r = subprocess.run([sys.executable, "-c", CACHE_PROBE, str(tmp_path / f"run{i}")], capture_output=True,
                           text=True, env=env)
        assert r.returncode == 0, r.stderr
        stats.append(json.loads(r.stdout.strip().splitlines()[-1]))
    first, second = stats
    assert first["avalanche"][1] >= 1
    for name, (hits, misses) in second.items():  # charge and flush are compiled into the loop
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
