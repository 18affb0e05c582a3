"""The optimized engine against frozen references: bit-identical trajectories, both exact
propagation methods, any dimension."""
import numpy as np
import pytest
from engine_helpers import eshelby_gq
from frozen_rules import FrozenPicard
from hypothesis import given, settings
from hypothesis import strategies as st
from reference_picard import reference_avalanche

from ep_plugins.kernels import QuenchedRandom
from epframework.engine import Propagator, add_column, add_columns_scan, scan_unstable
from epframework.simulation import Simulation


def run_state(scene, rule_class=None):
    sim = Simulation(scene)
    if rule_class is not None:
        sim.rule = rule_class(sim.rule.config)
    sim.run()
    return sim


def reference_wrapper(sigma, thr, active, eps, deps, alist, aold, amt, cand, touched, tflag, greal3,
                      dt, p_on, p_off, rng, fft_threshold, max_steps, entry, ints, acc):
    thr_arr = np.full(sigma.size, thr, dtype=sigma.dtype) if np.ndim(thr) == 0 else thr
    return reference_avalanche(sigma, thr_arr, active, eps, deps, alist, amt, touched, tflag, greal3,
                               dt, p_on, p_off, rng, fft_threshold, max_steps, entry, ints, acc)


CASES = [
    dict(shape=(24, 20)),  # 2D, non-square, columns (auto threshold)
    dict(shape=(24, 20), fft_threshold=2),  # the FFT path and its re-entry
    dict(shape=(10, 8, 6)),  # 3D
    dict(shape=(300,), kernel={"name": "quenched_random", "kappa": 1.0}),  # 1D
]


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c['shape']}-{c.get('fft_threshold', 'auto')}")
@pytest.mark.slow
def test_bit_identical_to_the_reference_loop(make_scene, tmp_path, monkeypatch, case):
    """Candidate tracking, fused column passes and the scalar threshold change no bit of the run:
    same additions per site in the same order, same random draws in the same order."""
    case = dict(case)
    kw = dict(avalanches=300, transient=0.5, observables=[{"name": "xmin"}, {"name": "avalanches"}], scheme="euler")
    kw.update(case)
    fast = run_state(make_scene(path=tmp_path / "fast.h5", **kw))
    ref_rule = type("ReferencePicard", (FrozenPicard,), {"loop": staticmethod(reference_wrapper)})
    ref = run_state(make_scene(path=tmp_path / "ref.h5", **kw), ref_rule)
    for name in ("sigma", "eps", "active"):
        assert np.array_equal(fast.state[name], ref.state[name]), name
    assert fast.state.counters == ref.state.counters
    if case.get("fft_threshold") == 2:
        assert fast.op.fft_calls > 0 and fast.rule.fft_steps == fast.op.fft_calls


@pytest.mark.parametrize("shape", [(17, 9), (6, 7, 5), (40,)])
def test_fused_pass_equals_successive_columns(shape):
    rng = np.random.default_rng(3)
    gq = QuenchedRandom(kappa=0.7).fourier(shape, rng)
    op = Propagator(gq)
    n = op.n
    sigma = rng.normal(0.9, 0.2, n)
    sites = np.sort(rng.choice(n, size=5, replace=False))
    amounts = rng.normal(0.0, 0.3, 5)
    ref = sigma.copy()
    for j, a in zip(sites, amounts, strict=True):
        add_column(ref, op.greal3, int(j), float(a))
    cand = np.zeros(n, np.int64)
    for thr in (1.0, np.full(n, 1.0), rng.uniform(0.8, 1.2, n)):
        s = sigma.copy()
        nc = add_columns_scan(s, op.greal3, sites, amounts, 5, thr, cand)
        assert np.array_equal(s, ref)
        t = np.broadcast_to(thr, (n,))
        assert np.array_equal(cand[:nc], np.flatnonzero(ref > t))
        c2 = np.zeros(n, np.int64)
        assert scan_unstable(s, thr, c2) == nc and np.array_equal(c2[:nc], cand[:nc])


def test_columns_and_fft_give_the_same_run_to_round_off(make_scene, tmp_path):
    """Whole runs, columns only (threshold huge) against FFT only (threshold 0): the switching
    decisions compare stresses with thresholds, so round-off could in principle flip one; on this
    run none does and the stresses agree to round-off."""
    kw = dict(shape=(32, 32), avalanches=150, transient=0.3, observables=[], scheme="euler")
    cols = run_state(make_scene(path=tmp_path / "c.h5", fft_threshold=10**9, **kw))
    ffts = run_state(make_scene(path=tmp_path / "f.h5", fft_threshold=0, **kw))
    assert cols.op.fft_calls == 0 and cols.rule.columns > 0
    assert ffts.rule.columns == 0 and ffts.op.fft_calls > 0
    assert cols.state.counters["steps"] == ffts.state.counters["steps"]
    assert np.array_equal(cols.state["active"], ffts.state["active"])
    assert np.max(np.abs(cols.state["sigma"] - ffts.state["sigma"])) < 1e-12
    assert np.max(np.abs(cols.state["eps"] - ffts.state["eps"])) < 1e-12


CACHE_PROBE = """
import os, sys, json
os.environ['EPFRAMEWORK_DISABLE_PLUGIN_AUTOLOAD'] = '1'
from epframework.config import validate_scene
from epframework.simulation import Simulation
scene = validate_scene({'lattice': {'shape': [12, 10]}, 'kernel': {'name': 'eshelby'}, 'rule': {'name': 'picard'},
                        'driver': {'name': 'quasistatic', 'avalanches': 20, 'transient_strain': 0.0},
                        'numerics': {'fft_threshold': 3}, 'output': {'path': sys.argv[1]}})
sim = Simulation(scene)
sim.run(force=True)
from epframework.engine import propagator
out = {}
for name, d in [('picard_avalanche', sim.rule.loop.avalanche), ('add_columns_scan', propagator.add_columns_scan),
                ('scan_unstable', propagator.scan_unstable)]:
    out[name] = [sum(d.stats.cache_hits.values()), sum(d.stats.cache_misses.values())]
print(json.dumps(out))
"""


@pytest.mark.slow
def test_a_second_process_loads_the_compiled_engine_from_cache(tmp_path):
    """numba cache=True: the first process may compile (and writes the cache), the second must not.
    (The foundation defined the loop inside a function; its closure made every process miss the cache.)"""
    import json
    import os
    import subprocess
    import sys

    env = dict(os.environ)
    for i in range(2):
        r = subprocess.run([sys.executable, "-c", CACHE_PROBE, str(tmp_path / f"c{i}.h5")], capture_output=True,
                           text=True, env=env)
        assert r.returncode == 0, r.stderr
    stats = json.loads(r.stdout.strip().splitlines()[-1])
    for name, (hits, misses) in stats.items():  # engine functions called from compiled code count 0/0
        assert misses == 0, (name, hits, misses)
    assert stats["picard_avalanche"][0] >= 1


def test_fft_threshold_auto_and_measured_are_recorded(make_scene, tmp_path):
    import h5py

    for thr in ("auto", "measured"):
        sim = Simulation(make_scene(shape=(16, 16), avalanches=20, transient=0.0, observables=[], fft_threshold=thr,
                                    path=tmp_path / f"{thr}.h5"))
        path = sim.run()
        with h5py.File(path) as f:
            used = int(f["numerics"].attrs["fft_threshold"])
        assert used == sim.rule.fft_threshold >= 1
        if thr == "auto":
            assert used == sim.op.auto_fft_threshold()  # deterministic: the calibrated model


IMPORT_PROBE = """
import os, sys, json
os.environ['EPFRAMEWORK_DISABLE_PLUGIN_AUTOLOAD'] = '1'
from epframework.config import validate_scene
from epframework.simulation import Simulation
scene = validate_scene({'lattice': {'shape': [12, 10]}, 'kernel': {'name': 'eshelby'}, 'rule': {'name': 'picard'},
                        'driver': {'name': 'quasistatic', 'avalanches': 30, 'transient_strain': 0.0},
                        'numerics': {'scheme': 'euler', 'dt': 0.05, 'fft_threshold': int(sys.argv[2]),
                                     'fft_backend': sys.argv[3]},
                        'output': {'path': sys.argv[1]}})
sim = Simulation(scene)
sim.run(force=True)
print(json.dumps({'pyfftw': 'pyfftw' in sys.modules, 'dask': 'dask.array' in sys.modules,
                  'fft_calls': sim.op.fft_calls, 'backend': sim.op.backend}))
"""


@pytest.mark.slow
def test_pyfftw_is_imported_only_when_a_pyfftw_plan_is_made(tmp_path):
    """Importing pyfftw imports scipy.fftpack and dask.array (about half a second, most of the start of a small
    run): a run whose avalanches all propagate by columns must not import it, nor a small one (``auto``: scipy.fft
    up to 4096 sites) whose steps propagate by FFT; one that asks for pyfftw does, when it is installed."""
    import json
    import subprocess
    import sys

    from epframework.engine.propagator import HAVE_PYFFTW

    out = {}
    for threshold, backend in ((10**6, "auto"), (1, "auto"), (1, "pyfftw" if HAVE_PYFFTW else "scipy")):
        r = subprocess.run([sys.executable, "-c", IMPORT_PROBE, str(tmp_path / f"t{threshold}{backend}.h5"),
                            str(threshold), backend], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        out[threshold, backend] = json.loads(r.stdout.strip().splitlines()[-1])
    cols, small, asked = out.values()
    assert cols["fft_calls"] == 0 and not cols["pyfftw"] and not cols["dask"], cols
    assert small["fft_calls"] > 0 and small["backend"] == "scipy" and not small["pyfftw"], small
    assert asked["fft_calls"] > 0 and asked["pyfftw"] == HAVE_PYFFTW, asked


def test_auto_fft_backend_is_scipy_up_to_4096_sites_and_pyfftw_above_when_installed():
    from epframework.engine.propagator import HAVE_PYFFTW, Propagator

    for shape, big in (((64, 64), False), ((16, 16, 16), False), ((65, 64), True), ((128, 128), True)):
        op = Propagator(eshelby_gq(shape), dtype=np.dtype("float64"))
        assert op.backend == ("pyfftw" if big and HAVE_PYFFTW else "scipy"), (shape, op.backend)
        assert Propagator(eshelby_gq(shape), dtype=np.dtype("float64"), backend="scipy").backend == "scipy"



class _Counters(dict):
    """A state stand-in: the arrays, and the counters weakest() reads."""
    counters = {"avalanches": 0}


@settings(max_examples=80, deadline=None)
@given(n=st.integers(1, 300), f32=st.booleans(), ties=st.booleans(), uniform=st.booleans(), pinned=st.booleans(),
       seed=st.integers(0, 2**32 - 1))
def test_weakest_is_numpys_argmin_of_the_distances(n, f32, ties, uniform, pinned, seed):
    """The quasistatic driver's weakest site: numpy's argmin of ``thr − σ`` (the first minimum), its distance in
    the arrays' dtype, and the uniform-threshold note that distances() makes, whatever the buffer held before."""
    from epframework.engine.lattice import LatticeRule

    class Rule:  # LatticeRule's distances and weakest, without a built run
        distances = LatticeRule.distances
        weakest = LatticeRule.weakest
        thresholds_uniform = LatticeRule.thresholds_uniform
        _xbuf = None

    rng = np.random.default_rng(seed)
    dt = np.float32 if f32 else np.float64
    rule = Rule()
    for _ in range(2):  # the second call reuses the buffer (or remakes it for another size or dtype)
        sigma = (rng.integers(0, 3, n) * 0.25 if ties else rng.normal(size=n)).astype(dt)
        thr = np.full(n, 1.0, dt) if uniform else rng.uniform(0.5, 1.5, n).astype(dt)
        if pinned:
            thr[int(rng.integers(n))] = np.inf
        state = _Counters(threshold=thr, sigma=sigma)
        k, xm = rule.weakest(state)
        x = thr - sigma
        assert k == int(np.argmin(x)) and xm == float(x[k])
        assert rule.thresholds_uniform(state) == bool(np.all(thr == thr[0]))
        n = max(1, n + int(rng.integers(-2, 3)))
        dt = np.float64 if rng.random() < 0.5 else dt
