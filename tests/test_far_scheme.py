"""The local scheme with the far field deferred across avalanches (``numerics.far_patch``): the same dynamics, the
stress exact once settled, the pending far field in the checkpoint (bit-identical resume), the rule's readers
(weakest site, mean stress, distances) counting what is pending, and the scene refused where the option has no
meaning. The bounds themselves are tested in test_local.py and test_farfield.py."""
from __future__ import annotations

import math

import numpy as np
import pytest
from engine_helpers import step

from epframework.config import validate_scene
from epframework.errors import SceneError
from epframework.simulation import Simulation


def far_scene(path, shape=(24, 24), avalanches=300, radius=4, sources=400, observables=None, **numerics):
    return {
        "lattice": {"shape": list(shape)},
        "kernel": {"name": "eshelby", "kappa": 1.0},
        "rule": {"name": "picard"},
        "driver": {"name": "quasistatic", "avalanches": avalanches, "transient_strain": 1.0},
        "observables": observables if observables is not None else
        [{"name": "xmin"}, {"name": "avalanches"}, {"name": "stress"}],
        "numerics": {"scheme": "local", "far_patch": radius, "far_sources": sources, **numerics},
        "output": {"path": str(path)},
        "seed": 1,
    }


def built(d):
    sim = Simulation(validate_scene(d))
    sim.build()
    return sim


def pending_far(sim):
    """The far field of F not yet in σ at every site (summed from scratch, float64; 0 at the watched sites, whose σ
    holds it), and |F|."""
    av = sim.rule.scheme.av
    return av.pending_far(), int(av.w.far[0]["nf"])


@pytest.mark.parametrize("shape,dtype,radius", [((24, 24), "float64", 4), ((20, 16), "float32", 3),
                                                ((8, 8, 8), "float64", 2)])
def test_deferred_runs_keep_every_site_stable_and_the_stress_exact_once_settled(tmp_path, shape, dtype, radius):
    """After every avalanche, counting the pending far field: every site is at or below its threshold, the weakest
    site the driver gets is numpy's argmin of the exact gaps (first index on ties; the boxes it reaches are watched:
    their σ then holds the far field), and the mean stress is the mean of σ plus the far field not yet in it; every 9th avalanche the rule settles and σ = Σ(0) + γ + G ∗ ε to round-off.
    F grows across avalanches (up to hundreds of sources) and is also settled at ``far_sources``."""
    sim = built(far_scene(tmp_path / "r.h5", shape=shape, dtype=dtype, radius=radius, sources=300))
    rule, state = sim.rule, sim.state
    tol = 1e-10 if dtype == "float64" else 2e-4
    most = 0
    for k in range(160):
        step(sim)
        far, nf = pending_far(sim)
        most = max(most, nf)
        sigma = state["sigma"].astype(np.float64)
        gaps = state["threshold"].astype(np.float64) - (sigma + far)
        assert np.all(gaps >= -tol), k
        j, x = rule.weakest(state)  # it watches the boxes it reaches: their σ then holds the far field
        far, _ = pending_far(sim)
        gaps = state["threshold"].astype(np.float64) - (state["sigma"].astype(np.float64) + far)
        assert j == int(np.argmin(gaps)) and x == gaps[j], k
        sigma = state["sigma"].astype(np.float64)
        mean_tol = 1e-12 if dtype == "float64" else 1e-8  # float32: the far field folded into σ is rounded there
        assert math.isclose(rule.mean_stress(state), float(np.mean(sigma + far)), rel_tol=0, abs_tol=mean_tol), k
        if k % 9 == 8:
            rule.settle(state)
            assert pending_far(sim)[1] == 0
            assert rule.resync(state, sim.op, apply=False) < tol, k
    counts = rule.scheme.av.counts
    assert most > 30 and counts["near_columns"] > 200 and counts["columns"] == 0
    assert counts.get("far_flushes", 0) > 0


def test_a_checkpoint_holds_the_pending_far_field_and_resume_is_bit_identical(tmp_path):
    """A run stopped after a checkpoint taken with F pending (checkpoints every 25 avalanches, F settled only every
    400 sources) resumes to the same file, to the byte, as the run never stopped; F was not empty there."""
    import h5py
    from reliability_helpers import assert_identical, datasets

    from epframework.simulation import resume_run

    class Stop(BaseException):
        pass

    def stop(sim):
        if sim.state.counters["avalanches"] == 137:
            raise Stop

    def sc(path):
        d = far_scene(path, avalanches=200, sources=400,
                      observables=[{"name": "xmin"}, {"name": "avalanches"}, {"name": "stress"},
                                   {"name": "distance_histogram", "every": 10}])
        d["output"].update(flush_every=7, checkpoint_every_avalanches=25, checkpoint_every_s=0)
        return validate_scene(d)

    ref = tmp_path / "ref.h5"
    Simulation(sc(ref)).run()
    p = tmp_path / "crash.h5"
    with pytest.raises(Stop):
        Simulation(sc(p)).run(progress=stop)
    with h5py.File(p) as f:  # the checkpoint the resume starts from has sources pending
        assert f["checkpoint/state/far_pending"][0] > 0
    resume_run(p)
    assert_identical(p, datasets(ref))


@pytest.mark.slow
def test_statistics_equal_the_exact_schemes_with_the_far_field_deferred(tmp_path):
    """L = 32, 4000 avalanches: <x_min>, the flow stress and the mean avalanche size of the local scheme with
    far_patch 4 agree with the exact scheme's within 3.5 combined block error bars (independent streams)."""
    import h5py

    from epframework.analysis import block_sem

    def stats(path, **numerics):
        d = far_scene(path, shape=(32, 32), avalanches=4000, **numerics)
        d["driver"]["transient_strain"] = 2.0
        Simulation(validate_scene(d)).run()
        with h5py.File(path) as f:
            o = f["observables"]
            steady = o["stress/steady"][()].astype(bool)
            return {"x_min": o["xmin/x_min"][()], "stress": o["stress/stress"][()][steady],
                    "size": o["avalanches/size"][()]}

    a = stats(tmp_path / "a.h5", scheme="exact", far_patch=0)
    b = stats(tmp_path / "b.h5", radius=4, sources=512)
    for k in ("x_min", "stress", "size"):
        err = math.hypot(block_sem(a[k]), block_sem(b[k]))
        assert abs(a[k].mean() - b[k].mean()) < 3.5 * err, k


def test_an_observable_that_reads_the_stress_itself_sees_it_settled(tmp_path):
    """An observable that does not declare ``reads_stress = False`` gets σ with nothing pending (the simulation
    settles the rule first); the built-in ones leave F pending."""
    from epframework.interfaces import Observable

    assert Observable.reads_stress
    sim = built(far_scene(tmp_path / "r.h5"))
    assert not any(o.reads_stress for o in sim.observables) and not sim.driver.reads_stress


@pytest.mark.parametrize("numerics,msg", [({"scheme": "exact", "far_patch": 4}, "far_patch: 4 is an option of"),
                                          ({"scheme": "auto", "far_patch": 1}, "far_patch: 1 is an option of"),
                                          ({"scheme": "local", "far_patch": -1}, "far_patch"),
                                          ({"scheme": "local", "far_patch": True}, "far_patch"),
                                          ({"scheme": "local", "far_patch": 4.5}, "far_patch"),
                                          ({"scheme": "local", "far_patch": 4, "far_sources": 0}, "far_sources")])
def test_far_patch_is_refused_in_one_line_where_it_has_no_meaning(tmp_path, numerics, msg):
    d = far_scene(tmp_path / "r.h5")
    d["numerics"] = numerics
    with pytest.raises(SceneError) as e:
        validate_scene(d)
    assert msg in str(e.value) and "\n" not in str(e.value).strip()


def test_a_huge_patch_or_source_count_runs(tmp_path):
    """far_patch larger than the lattice (the patch is then the largest that does not wrap onto itself: half the
    lattice) and far_sources beyond any count run and stay exact (beyond 64 bits both are refused in one line, as
    every integer field)."""
    sim = built(far_scene(tmp_path / "r.h5", shape=(12, 12), radius=2**62, sources=2**62))
    for _ in range(40):
        step(sim)
    far, nf = pending_far(sim)
    assert nf > 0 and np.all(sim.state["threshold"] - (sim.state["sigma"] + far) >= -1e-10)
    assert sim.rule.resync(sim.state, sim.op, apply=False) < 1e-10
