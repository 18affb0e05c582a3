"""Exact steady-state identity and reproducibility of whole runs."""
import h5py
import numpy as np
import pytest

from epframework.analysis import block_sem
from epframework.simulation import Simulation

pytestmark = pytest.mark.slow  # statistics of full runs


def read(path):
    with h5py.File(path) as f:
        return {f"{g}/{k}": f["observables"][g][k][()] for g in f["observables"] for k in f["observables"][g]}


def test_steady_state_identity(make_scene):
    """<x_min> = κ <S> / N: the load added equals the stress relaxed, in the steady state."""
    sim = Simulation(make_scene(shape=(16, 16), avalanches=4000, transient=2.0))
    path = sim.run()
    d = read(path)
    x, s = d["xmin/x_min"], d["avalanches/size"]
    n = 256
    lhs, rhs = x.mean(), s.mean() / n
    err = np.hypot(block_sem(x), block_sem(s) / n)
    assert abs(lhs - rhs) < 3 * err, (lhs, rhs, err)
    # and exactly: Σ x_min − κ Σ S / N = change of the mean stress over the measured window
    stress, steady = d["stress/stress"], d["stress/steady"].astype(bool)
    before = stress[~steady][-1]
    assert abs((x.sum() - s.sum() / n) - (stress[-1] - before)) < 1e-9


def test_same_seed_is_bit_identical(make_scene, tmp_path):
    a = Simulation(make_scene(seed=7, avalanches=300, path=tmp_path / "a.h5")).run()
    b = Simulation(make_scene(seed=7, avalanches=300, path=tmp_path / "b.h5")).run()
    da, db = read(a), read(b)
    assert da.keys() == db.keys() and len(da) > 5
    for k in da:
        assert np.array_equal(da[k], db[k]), k


def test_float32_run_is_stable(make_scene):
    """float32 gives the same kind of steady state (drift and the detailed comparison: docs/performance.md)."""
    sim = Simulation(make_scene(shape=(16, 16), avalanches=1500, transient=2.0, dtype="float32"))
    d = read(sim.run())
    assert sim.state["sigma"].dtype == np.float32
    assert np.all(np.isfinite(d["stress/stress"]))
    assert 0.5 < d["stress/stress"][-1] < 1.0


def test_seeds_agree_within_error_bars(make_scene, tmp_path):
    """Different seeds: flow stress and <x_min> within error bars (no quenched zero-mode disorder)."""
    res = []
    for seed in (1, 2, 3):
        d = read(Simulation(make_scene(seed=seed, shape=(16, 16), avalanches=3000, transient=2.0,
                                       path=tmp_path / f"s{seed}.h5")).run())
        steady = d["stress/steady"].astype(bool)
        st_ = d["stress/stress"][steady]
        res.append((d["xmin/x_min"].mean(), block_sem(d["xmin/x_min"]), st_.mean(), block_sem(st_)))
    for i in range(3):
        for j in range(i + 1, 3):
            for m, e in ((0, 1), (2, 3)):
                diff = abs(res[i][m] - res[j][m])
                assert diff < 4 * np.hypot(res[i][e], res[j][e]), (i, j, m, res)
    assert len({r[0] for r in res}) == 3  # the seeds really differ
