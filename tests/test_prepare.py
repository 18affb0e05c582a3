"""The preparation by a quench from flow (driver.quasistatic.prepare): what it leaves, that it is
deterministic per seed, resumable bit for bit, stored with the run, and off by default."""
import json

import h5py
import numpy as np
import pytest
from reliability_helpers import assert_identical, datasets, scratch_files, small_scene

from epframework.config import validate_scene
from epframework.simulation import Simulation, resume_run

PREPARE = {"name": "flow", "rate": 0.1, "strain": 5.0, "sample_strain": 0.25}


class Stop(BaseException):
    """Stands for a crash at a chosen event."""


def prepared_scene(path, seed=1, avalanches=200, all_yielded=True, **kw):
    d = small_scene(path, avalanches=avalanches, seed=seed, **kw)
    d["driver"]["prepare"] = dict(PREPARE)
    d["driver"]["transient_all_yielded"] = all_yielded
    return d


def run(path, **kw):
    sim = Simulation(validate_scene(prepared_scene(path, **kw)))
    sim.run()
    return sim


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    p = tmp_path_factory.mktemp("prep") / "ref.h5"
    sim = run(p)
    return p, sim


def test_preparation_reaches_every_site_and_then_measures(reference):
    path, sim = reference
    c = sim.state.counters
    assert c["prepare_phase"] == 2
    assert 5.0 <= c["prepare_strain"] < 5.0 + 1e-6  # the flow's strain; the relaxation at rate 0 loads nothing
    assert np.all(sim.state["eps_prepared"] != 0.0)  # every site yielded during the flow
    # the measurement starts after transient_strain (1) counted from the preparation's end, and once every
    # site has yielded again since then
    assert c["steady_strain"] - c["prepare_strain"] >= 1.0
    assert c["measured"] == 200
    with h5py.File(path) as f:
        scene = json.loads(f.attrs["scene"])
        assert scene["driver"]["prepare"]["name"] == "flow" and scene["driver"]["prepare"]["rate"] == 0.1
        assert f["observables/xmin/x_min"].shape == (200,)
        eps, eps0 = f["checkpoint/state/eps"][()], f["checkpoint/state/eps_prepared"][()]
    assert np.all(eps != eps0)  # transient_all_yielded counted the yields since the preparation


def test_preparation_is_deterministic_per_seed(tmp_path, reference):
    path, _ = reference
    run(tmp_path / "again.h5")
    assert_identical(tmp_path / "again.h5", path)
    run(tmp_path / "seed2.h5", seed=2)
    a, b = datasets(tmp_path / "seed2.h5"), datasets(path)
    assert a["checkpoint/state/eps_prepared"] != b["checkpoint/state/eps_prepared"]


@pytest.fixture(scope="module")
def short_reference(tmp_path_factory):
    """A prepared run with checkpoints every 5 events (the flow is events 0-19, the relaxation 20)."""
    p = tmp_path_factory.mktemp("prep_short") / "ref.h5"
    Simulation(validate_scene(prepared_scene(p, avalanches=50, all_yielded=False, every=5))).run()
    return p


@pytest.mark.parametrize("at", [13, 21, 60])  # resumes in the flow, at the relaxation, in the quasistatic part
def test_interrupted_preparation_resumes_bit_identically(tmp_path, short_reference, at):
    path = short_reference

    def progress(sim):
        if sim.state.counters["avalanches"] == at:
            raise Stop

    p = tmp_path / "r.h5"
    scene = validate_scene(prepared_scene(p, avalanches=50, all_yielded=False, every=5))
    with pytest.raises(Stop):
        Simulation(scene).run(progress=progress)
    assert scratch_files(p) == []
    resume_run(p)
    assert_identical(p, path)


def test_without_prepare_nothing_changes(tmp_path):
    """Default off: no preparation counters, no eps_prepared array (the frozen references of
    tests/test_engine.py hold the results of such runs bit for bit)."""
    sim = Simulation(validate_scene(small_scene(tmp_path / "plain.h5", avalanches=20)))
    sim.run()
    assert "eps_prepared" not in sim.state
    assert not any(k.startswith("prepare") or k == "steady_strain" for k in sim.state.counters)


def test_prepare_with_the_exact_scheme_runs_the_flow_by_euler(tmp_path):
    """The avalanches run exactly; the preparation's flow runs forward Euler (its own dt) either way."""
    sim = run(tmp_path / "exact.h5", scheme="exact")
    assert sim.ctx.numerics.scheme == "exact"
    assert sim.state.counters["prepare_phase"] == 2 and sim.state.counters["measured"] == 200
