"""Every lattice law (built-in and example packages): the steady-state identity <x_min> = κ<S>/N,
the stress reconstruction Σ = Σ(0) + γ + G ∗ ε, resume after SIGKILL bit-identical, float32 against
float64; example 1 with zero threshold spread has the statistics of the built-in picard rule."""
import os
import signal
import time

import h5py
import numpy as np
import pytest
from lattice_laws import LAWS, law_scene, plastic_strain, registry
from reliability_helpers import assert_identical, datasets, forked_run

from epframework.analysis import block_sem
from epframework.config import scene_model
from epframework.simulation import Simulation, resume_run

pytestmark = pytest.mark.slow  # runs of every law, kills and statistics

REG = registry()


def validated(d):
    return scene_model(REG).model_validate(d)


def run(d):
    sim = Simulation(validated(d), registry=REG)
    path = sim.run()
    return sim, path


@pytest.mark.parametrize("law", list(LAWS))
def test_identity_and_reconstruction(tmp_path, law):
    """Per run, exactly: mean(Σ_end) − mean(Σ(0)) = γ − κ Σ S / N (the q = 0 mode of G is −κ); the
    stress equals Σ(0) + γ + G ∗ ε; in the steady state <x_min> = κ <S>/N within errors."""
    sim, path = run(law_scene(law, tmp_path / "r.h5", avalanches=1500))
    st, op = sim.state, sim.op
    n = st["sigma"].size
    assert sim.rule.resync(st, op, apply=False) < 1e-10
    total_s = float(st["eps"].sum())
    lhs = float(st["sigma"].mean()) - float(st["sigma0"].mean())
    assert abs(lhs - (st.counters["strain"] - op.kappa * total_s / n)) < 1e-9
    with h5py.File(path) as f:
        x = f["observables/xmin/x_min"][()]
        s = plastic_strain(f)
    d = x - op.kappa * s / n
    assert np.all(np.isfinite(d)) and x.mean() > 0
    assert abs(d.mean()) < 5 * block_sem(d) + 1e-12, (law, x.mean(), d.mean(), block_sem(d))


def _child(scene, path):
    return forked_run(scene, path, REG)


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork and POSIX signals")
@pytest.mark.parametrize("law", list(LAWS))
def test_sigkill_then_resume_is_bit_identical(tmp_path, law):
    d = law_scene(law, tmp_path / "ref.h5", shape=(24, 24), avalanches=600, checkpoint_every_avalanches=40,
                  checkpoint_every_s=0, flush_every=7)
    scene = validated(d)
    Simulation(scene, registry=REG).run()
    ref = datasets(tmp_path / "ref.h5")
    t0 = time.perf_counter()
    os.waitpid(_child(scene, tmp_path / "t.h5"), 0)
    duration = time.perf_counter() - t0
    resumed = 0
    for i, frac in enumerate((0.35, 0.6, 0.85)):
        out = tmp_path / f"k{i}.h5"
        pid = _child(scene, out)
        time.sleep(frac * duration)
        os.kill(pid, signal.SIGKILL)
        _, status = os.waitpid(pid, 0)
        if os.WIFSIGNALED(status) and out.exists():
            resumed += 1
            resume_run(out, registry=REG)
        elif not out.exists():
            Simulation(scene, registry=REG).run(output=str(out))
        assert_identical(out, ref)
    assert resumed >= 1


@pytest.mark.parametrize("law", list(LAWS))
def test_float32_against_float64(tmp_path, law):
    """Same scene in both precisions: the trajectories part, the steady state must not (<x_min> and
    the mean stress within 4 combined errors)."""
    res = {}
    for dtype in ("float64", "float32"):
        _, path = run(law_scene(law, tmp_path / f"{dtype}.h5", avalanches=2500, seed=3, dtype=dtype))
        with h5py.File(path) as f:
            res[dtype] = [f["observables/xmin/x_min"][()], f["observables/stress/stress"][()]]
    for k in range(2):
        a, b = res["float64"][k], res["float32"][k]
        err = np.hypot(block_sem(a), block_sem(b))
        assert abs(a.mean() - b.mean()) < 4 * err + 1e-12, (law, k, a.mean(), b.mean(), err)


def test_random_thresholds_with_zero_std_has_the_statistics_of_picard(tmp_path):
    """Same scene, std = 0: every threshold is exactly 1, as in picard; the draws of the redraws shift
    the random stream, so the comparison is statistical: <x_min>, <Σ>, <S> within 4 combined errors."""
    out = {}
    for law, rule in (("picard", {}), ("picard_random_thresholds", {"threshold_std": 0.0})):
        sim, path = run(law_scene(law, tmp_path / f"{law}.h5", shape=(24, 24), avalanches=3000, seed=11,
                                  rule=rule))
        assert np.all(sim.state["threshold"] == 1.0)
        with h5py.File(path) as f:
            out[law] = [f["observables/xmin/x_min"][()], f["observables/stress/stress"][()],
                        f["observables/avalanches/size"][()]]
    for k, what in enumerate(("x_min", "stress", "size")):
        a, b = out["picard"][k], out["picard_random_thresholds"][k]
        err = np.hypot(block_sem(a), block_sem(b))
        assert abs(a.mean() - b.mean()) < 4 * err, (what, a.mean(), b.mean(), err)
    assert not np.array_equal(out["picard"][0], out["picard_random_thresholds"][0])  # not the same trajectory
