"""Event-driven instantaneous yielding (docs/physics.md, section 2, docs/event_driven.md): the rescaled Eshelby
kernel, the `event_driven` rule and its three relaxation orders, the quasistatic driving with a
failures-per-site transient, checkpoint/resume."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from engine_helpers import slow_dispatch_calls, step
from hypothesis import given, settings
from hypothesis import strategies as st
from reliability_helpers import assert_identical, datasets, scratch_files

from epframework import analysis
from epframework.api import Load
from epframework.config import validate_scene
from epframework.simulation import Simulation, resume_run

ORDERS = ["random", "extremal", "synchronous"]


def ed_scene(path="ed.h5", shape=(16, 16), order="random", mode="strain", avalanches=300, seed=1,
             transient=1.0, observables=None, **rule):
    return {
        "lattice": {"shape": list(shape), "initial_stress": "compatible", "initial_std": 0.1},
        "kernel": {"name": "eshelby_normalized", "mode": mode},
        "rule": {"name": "event_driven", "order": order, **rule},
        "driver": {"name": "quasistatic", "avalanches": avalanches, "transient_strain": 0.0,
                   "transient_failures_per_site": transient},
        "observables": observables if observables is not None
        else [{"name": "xmin"}, {"name": "distance_histogram"}, {"name": "avalanches"}, {"name": "stress"}],
        "output": {"path": str(path)},
        "seed": seed,
    }


def built(**kw):
    sim = Simulation(validate_scene(ed_scene(**kw)))
    sim.build()
    return sim


def stable(state):
    return bool(np.all(np.abs(state["sigma"]) < state["threshold"]))


# --------------------------------------------------------------------------- kernel
@pytest.mark.parametrize("shape", [(16, 16), (8, 12), (6, 6, 4)])
@pytest.mark.parametrize("mode", ["strain", "stress"])
def test_normalized_kernel(shape, mode):
    from ep_plugins.event_driven import EshelbyNormalized
    from epframework.engine import Propagator

    gq = EshelbyNormalized(mode=mode).fourier(shape, np.random.default_rng(0))
    op = Propagator(gq)  # accepts G_0 = 0 (κ = 0)
    g0 = -1.0 if mode == "strain" else 0.0
    assert gq.flat[0] == g0 and np.all(gq <= 0.0)
    assert op.kappa == -g0
    assert abs(op.greal.flat[0] + 1.0) < 1e-12  # G_ii = −1
    assert abs(op.greal.sum() - g0) < 1e-10  # Σ_j G_ij = G_{q=0}
    # the q ≠ 0 part is the Eshelby kernel times a positive constant
    from ep_plugins.kernels import Eshelby

    ge = Eshelby(kappa=0.0).fourier(shape, None)
    ratio = gq.reshape(-1)[1:][ge.reshape(-1)[1:] < 0] / ge.reshape(-1)[1:][ge.reshape(-1)[1:] < 0]
    assert np.ptp(ratio) < 1e-12 * ratio.max() and ratio.min() > 0


@pytest.mark.parametrize("kappa", [0.0, 0.5, 1.0, 3.0])
def test_normalized_kernel_with_kappa(kappa):
    from ep_plugins.event_driven import EshelbyNormalized
    from epframework.engine import Propagator

    gq = EshelbyNormalized(kappa=kappa, mode="stress").fourier((10, 14), None)
    op = Propagator(gq)
    assert op.kappa == kappa and abs(op.g0 - 1.0) < 1e-12
    if kappa in (0.0, 1.0):  # the two modes
        mode = "stress" if kappa == 0.0 else "strain"
        assert np.array_equal(gq, EshelbyNormalized(mode=mode).fourier((10, 14), None))


# --------------------------------------------------------------------------- avalanches
@settings(max_examples=12, deadline=None)
@given(order=st.sampled_from(ORDERS), seed=st.integers(0, 10_000), lx=st.integers(4, 12), ly=st.integers(4, 12))
def test_avalanches_end_stable_with_exact_bookkeeping(order, seed, lx, ly):
    sim = built(shape=(lx, ly), order=order, seed=seed)
    s, rule, op = sim.state, sim.rule, sim.op
    failures = 0
    for _ in range(60):
        thr_before, eps_before = s["threshold"].copy(), s["eps"].copy()
        load, ev = step(sim)
        assert stable(s)
        failed = s["eps"] != eps_before
        # thresholds are redrawn for the failing sites only (and for each of them)
        assert np.array_equal(s["threshold"] != thr_before, failed)
        assert ev.n_sites == int(failed.sum()) <= ev.size
        if order == "synchronous":
            assert ev.steps <= ev.size
        else:
            assert ev.steps == ev.size
        assert abs(ev.extra["plastic_strain"] - float((s["eps"] - eps_before).sum())) < 1e-9
        failures += int(ev.size)
    assert s.counters["failures"] == failures
    assert rule.resync(s, op, apply=False) < 1e-12  # Σ = Σ(0) + γ + G ∗ ε to round-off


def one_failure(mode, seed=3, k=5):
    """A stable state, every threshold huge but the trigger's: exactly one failure."""
    sim = built(shape=(8, 8), mode=mode, seed=seed)
    s = sim.state
    s["threshold"][:] = 1e9
    before = s["sigma"].copy()
    thr = s["threshold"].copy()
    ev = sim.rule.relax(s, sim.op, Load(amount=0.0, trigger=k, steady=True, x_min=0.0))
    assert ev.size == 1 and ev.n_sites == 1 and ev.steps == 1
    changed = np.flatnonzero(s["threshold"] != thr)
    assert list(changed) == [k]
    return sim, before, ev


def test_imposed_stress_conserves_the_total_stress_in_one_failure():
    sim, before, ev = one_failure("stress")
    s = sim.state
    ds = ev.extra["plastic_strain"]
    assert abs(ds - before[5]) < 0.1  # dσ = Σ_i + Normal(0, 0.01)
    assert abs(s["sigma"].sum() - before.sum()) < 1e-13 * s["sigma"].size
    assert abs(s["sigma"][5] - (before[5] - ds)) < 1e-14  # G_ii = −1: the site lands at −noise
    assert abs(s["sigma"][5]) < 0.1


def test_imposed_strain_drops_the_mean_by_dsigma_over_n():
    sim, before, ev = one_failure("strain")
    s = sim.state
    n = s["sigma"].size
    ds = ev.extra["plastic_strain"]
    assert abs((s["sigma"].mean() - before.mean()) - (-ds / n)) < 1e-15
    assert abs(s["sigma"][5] - (before[5] - ds)) < 1e-14


def test_the_three_orders_agree_when_one_site_is_unstable():
    states = []
    for order in ORDERS:
        sim = built(shape=(6, 6), order=order, seed=7)
        s = sim.state
        s["threshold"][:] = 1e9
        s["threshold"][4] = 0.05
        s["sigma"][4] = 0.3  # the only unstable site, no trigger: the loop must find it
        ev = sim.rule.relax(s, sim.op, Load(amount=0.0, trigger=-1, steady=True, x_min=0.0))
        assert ev.size == 1 and stable(s)
        states.append((s["sigma"].copy(), s["eps"].copy(), s["threshold"].copy()))
    for other in states[1:]:
        for a, b in zip(states[0], other, strict=True):
            assert np.array_equal(a, b)


def test_transient_is_two_failures_per_site_and_steady_identity():
    """Imposed strain: load added = stress relaxed, <x_min> = <Σ dσ>/N (κ = 1) in the steady state."""
    sim = built(shape=(16, 16), transient=2.0, seed=2)
    s = sim.state
    n = s["sigma"].size
    xmin, ps = [], []
    mean0 = None
    while len(xmin) < 3000:
        steady_expected = s.counters["failures"] >= 2.0 * n
        load, ev = step(sim)
        assert load.steady == steady_expected
        if load.steady:
            if mean0 is None:
                mean0 = float(np.mean(s["sigma"])) + ev.extra["plastic_strain"] / n - load.amount
            xmin.append(load.x_min)
            ps.append(ev.extra["plastic_strain"] / n)
    xmin, ps = np.array(xmin), np.array(ps)
    assert np.all(xmin > 0)
    # exact: the mean stress changed by the loads minus the relaxed stress over N
    assert abs((float(np.mean(s["sigma"])) - mean0) - (xmin.sum() - ps.sum())) < 1e-9
    d = xmin - ps
    err = analysis.block_sem(d)
    assert abs(d.mean()) < 5 * err + 1e-12, (d.mean(), err)
    assert abs(xmin.mean() - ps.mean()) < 0.05 * xmin.mean()


def test_imposed_stress_avalanches_conserve_the_mean_below_the_flow_stress():
    """Under imposed stress the loading raises the mean stress and avalanches conserve it (past the
    flow stress, ~0.6 here, an avalanche never ends: the run stops at numerics.max_steps)."""
    sim = built(shape=(16, 16), mode="stress", seed=4)
    s = sim.state
    for _ in range(8):
        load = sim.driver.load(s, sim.rule)
        m = float(s["sigma"].sum())
        sim.rule.relax(s, sim.op, load)
        s.counters["avalanches"] += 1
        assert stable(s)
        assert abs(float(s["sigma"].sum()) - m) < 1e-11
    assert float(s["sigma"].mean()) < 0.5
    assert sim.rule.resync(s, sim.op, apply=False) < 1e-12


# --------------------------------------------------------------------------- runs, reproducibility, resume
def test_same_seed_is_bit_identical_and_the_scene_runs(tmp_path):
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    for p in (a, b):
        Simulation(validate_scene(ed_scene(p, avalanches=200, order="synchronous"))).run()
    assert_identical(a, datasets(b))
    c = tmp_path / "c.h5"
    Simulation(validate_scene(ed_scene(c, avalanches=200, order="synchronous", seed=2))).run()
    assert datasets(c)["observables/xmin/x_min"] != datasets(a)["observables/xmin/x_min"]


class Stop(BaseException):
    pass


def stop_at(n):
    def progress(sim):
        if sim.state.counters["avalanches"] == n:
            raise Stop

    return progress


def ckpt_scene(path, order):
    d = ed_scene(path, avalanches=300, order=order)
    d["output"].update(flush_every=7, checkpoint_every_avalanches=25, checkpoint_every_s=0)
    return d


@pytest.mark.parametrize("order,at", [("random", 37), ("extremal", 160), ("synchronous", 299)])
@pytest.mark.slow
def test_resume_is_bit_identical(tmp_path, order, at):
    ref = tmp_path / "ref.h5"
    Simulation(validate_scene(ckpt_scene(ref, order))).run()
    p = tmp_path / "r.h5"
    with pytest.raises(Stop):
        Simulation(validate_scene(ckpt_scene(p, order))).run(progress=stop_at(at))
    assert scratch_files(p) == []
    sim = resume_run(p)
    assert sim.state.counters["measured"] == 300
    assert_identical(p, ref)


CACHE_PROBE = """
import os, sys, json
os.environ['EPFRAMEWORK_DISABLE_PLUGIN_AUTOLOAD'] = '1'
from epframework.config import validate_scene
from epframework.simulation import Simulation
scene = validate_scene({'lattice': {'shape': [10, 8]}, 'kernel': {'name': 'eshelby_normalized'},
                        'rule': {'name': 'event_driven'},
                        'driver': {'name': 'quasistatic', 'avalanches': 20, 'transient_strain': 0.0},
                        'output': {'path': sys.argv[1]}})
sim = Simulation(scene)
sim.run(force=True)
m = sim.rule.loop
out = {n: [sum(getattr(m, n).stats.cache_hits.values()), sum(getattr(m, n).stats.cache_misses.values())]
       for n in ('avalanche', 'clear_flags')}
print(json.dumps(out))
"""


@pytest.mark.slow
def test_a_second_process_loads_the_event_loop_from_cache(tmp_path):
    env = dict(os.environ)
    for i in range(2):
        r = subprocess.run([sys.executable, "-c", CACHE_PROBE, str(tmp_path / f"c{i}.h5")], capture_output=True,
                           text=True, env=env)
        assert r.returncode == 0, r.stderr
    stats = json.loads(r.stdout.strip().splitlines()[-1])
    for name, (hits, misses) in stats.items():
        assert misses == 0 and hits >= 1, (name, hits, misses)


def test_the_scene_file_runs(tmp_path):
    from pathlib import Path

    from epframework.config import load_scene
    from epframework.report import summarize_run

    cfg = Path(__file__).parent.parent / "configs" / "event_driven2d.yaml"
    scene = load_scene(cfg, ["lattice.shape=[16,16]", "driver.avalanches=200", f"output.path={tmp_path / 's.h5'}"])
    assert scene.kernel.name == "eshelby_normalized" and scene.rule.name == "event_driven"
    sim = Simulation(scene)
    sim.run()
    assert sim.state.counters["failures"] >= 2 * 256 and stable(sim.state)
    obs = summarize_run(str(tmp_path / "s.h5"))["observables"]
    assert obs["avalanches"]["count"] == 200 and obs["avalanches"]["plastic_strain_mean"] > 0


@pytest.mark.parametrize("scheme", ["event_random", "event_extremal", "event_synchronous"])
@pytest.mark.parametrize("renewal", ["redrawn", "residual_noise"])
@pytest.mark.parametrize("dtype", ["float64", "float32"])
@pytest.mark.slow
def test_fused_scan_is_bit_identical_to_a_column_then_a_scan(tmp_path, scheme, renewal, dtype):
    """The event loop lists the unstable sites in the pass that adds a failure's column; the frozen
    template (tests/frozen_event_template.py) adds the column, then scans the lattice. With threshold
    redraws (the failing site re-decided after its renewal) and kicks (a second column), on an odd 3D
    box, every avalanche leaves the same stress, thresholds, plastic strain and random stream."""
    from epframework.engine.codegen import specialize

    d = {"lattice": {"shape": [7, 6, 5], "initial_stress": "compatible", "initial_std": 0.1},
         "kernel": {"name": "eshelby_normalized"},
         "rule": {"name": "lattice_law", "scheme": scheme, "onset": "threshold_crossing",
                  "relaxation": "drop_with_noise", "renewal": renewal, "threshold_std": 0.3,
                  "noise_std": 0.05},
         "driver": {"name": "quasistatic", "avalanches": 10, "transient_strain": 0.0},
         "observables": [], "numerics": {"dtype": dtype}, "output": {"path": str(tmp_path / "f.h5")}, "seed": 3}
    sim = Simulation(validate_scene(d))
    sim.build()
    s, rule, sch = sim.state, sim.rule, sim.rule.scheme
    frozen = specialize("frozen_event_template", rule.pieces)
    assert frozen.RENEW_KICKS == rule.loop.RENEW_KICKS == (renewal == "residual_noise")
    failures = 0
    for _ in range(150):
        load = sim.driver.load(s, rule)
        old = {k: s[k].copy() for k in ("sigma", "threshold", "eps")}
        rng = rule.rng.copy()
        ints, acc = np.zeros_like(sch.ints), np.zeros_like(sch.acc)
        flags = np.zeros_like(sch.tflag)
        st_old = frozen.avalanche(old["sigma"], old["threshold"], old["eps"], sim.op.greal3, np.zeros_like(sch.cand),
                                  np.zeros_like(sch.amt), np.zeros_like(sch.touched), flags, rng, sch.order,
                                  int(load.trigger), *sch.p, sch.max_steps, ints, acc)
        ev = rule.relax(s, sim.op, load)
        s.counters["avalanches"] += 1
        assert st_old == 0
        for k, v in old.items():
            assert np.array_equal(s[k], v), k
        assert np.array_equal(rule.rng, rng) and ev.size == float(ints[0])
        failures += int(ints[0])
    assert failures > 300  # avalanches of several failures, not only the trigger


@pytest.mark.parametrize("order", ORDERS)
def test_the_event_loop_never_goes_through_the_compile_path_per_call(tmp_path, order):
    """After warm-up, 50 avalanches call numba's ``Dispatcher._compile_for_args`` (its slow path, taken
    when the fast type match fails, ~1 ms a call) at most twice, in every order."""
    sim = built(path=tmp_path / "c.h5", shape=(12, 12), order=order)
    calls = slow_dispatch_calls(sim)
    assert len(calls) <= 2, calls[:5]
