"""Precision and drift: the stress recomputed exactly from the plastic strain (Σ = Σ(0) + γ + G∗ε),
float32 against float64."""
import h5py
import numpy as np
import pytest

from epframework.analysis import block_sem
from epframework.simulation import Simulation


@pytest.mark.slow
def test_drift_of_a_long_float64_run_at_L256_stays_below_1e_9(make_scene, tmp_path):
    """L = 256, no recomputation during the run (recompute_every = 0): the drift measured at the end
    is everything round-off accumulated over the transient and the steady-state avalanches.
    The mean stress is flat from a loaded strain of about 0.85 at this size (stress–strain curve),
    so the last ~100 avalanches are steady-state ones (each ~180 steps, several active sites)."""
    sim = Simulation(make_scene(shape=(256, 256), avalanches=100, transient=0.85, observables=[{"name": "stress"}],
                                recompute_every=0, scheme="euler", path=tmp_path / "long.h5"))
    path = sim.run()
    c = sim.state.counters
    assert c["measured"] == 100 and c["steps"] > 50_000
    with h5py.File(path) as f:
        g = f["numerics"]
        drift = g["resync_drift"][()]
        assert drift.shape == (1,) and g["resync_avalanche"][0] == c["avalanches"]
        assert g.attrs["drift_max"] == drift[0]
        assert g.attrs["columns"] > 0
    print(f"\nL=256 float64: {int(c['avalanches'])} avalanches, {int(c['steps'])} steps, drift {drift[0]:.3g}")
    assert 0.0 < drift[0] < 1e-9  # > 0: the drift is really measured, not trivially zero


def test_recompute_every_corrects_and_records(make_scene, tmp_path):
    sim = Simulation(make_scene(shape=(16, 16), avalanches=450, transient=0.5, recompute_every=100,
                                dtype="float32", observables=[], path=tmp_path / "r.h5"))
    path = sim.run()
    n = int(sim.state.counters["avalanches"])
    with h5py.File(path) as f:
        at = f["numerics/resync_avalanche"][()]
        drift = f["numerics/resync_drift"][()]
        attrs = dict(f["numerics"].attrs)
    assert list(at) == list(range(100, n + 1, 100)) + [n]
    assert np.all(np.isfinite(drift)) and np.all(drift < 1e-4)  # float32: round-off of a few 1e-7
    assert np.all(drift[:-1] > 0)
    assert attrs["dtype"] == "float32" and attrs["recompute_every"] == 100
    # right after a correction the state is exact, in float32 round-off
    st = sim.state
    exact = st["sigma0"].astype(np.float64) + st.counters["strain"] + sim.op.convolve_exact(st["eps"])
    assert np.max(np.abs(exact - st["sigma"])) <= drift[-1] + 1e-12


def read_xmin(path):
    with h5py.File(path) as f:
        return f["observables/xmin/x_min"][()]


@pytest.mark.slow
def test_float32_against_float64_same_seed(make_scene, tmp_path):
    """Same scene and seed in both precisions: the trajectories part (a round-off difference flips a
    threshold comparison sooner or later), the steady state must not. The difference of <x_min> is
    printed and must lie within the statistical error (docs/performance.md reports it in detail)."""
    res = {}
    for dtype in ("float64", "float32"):
        x = read_xmin(Simulation(make_scene(shape=(32, 32), avalanches=6000, transient=2.0, seed=5, dtype=dtype,
                                            observables=[{"name": "xmin"}], path=tmp_path / f"{dtype}.h5")).run())
        res[dtype] = (x.mean(), block_sem(x))
    (m64, e64), (m32, e32) = res["float64"], res["float32"]
    diff, err = m32 - m64, np.hypot(e64, e32)
    print(f"\n<x_min> L=32: float64 {m64:.5g} ± {e64:.2g}, float32 {m32:.5g} ± {e32:.2g}, "
          f"difference {diff:.3g} ({diff / m64:+.2%}) ± {err:.2g}")
    assert abs(diff) < 4 * err
