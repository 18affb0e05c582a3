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


def test_the_driver_says_where_the_preparation_and_the_transient_stand(tmp_path, reference):
    """Driver.phase, read after every event (as the progress lines of logs read it): the flow with its strain,
    the relaxation, the transient's strain since the preparation and, once that strain is reached, how many
    sites have not yielded since the preparation (the count the run's own test makes, from the state), then
    steady; reading it changes nothing in the run."""
    path, _ = reference
    seen = []

    def note(sim):
        st, c = sim.state, sim.state.counters
        left = int(np.count_nonzero(st["eps"] == st["eps_prepared"])) if c["prepare_phase"] == 2 else None
        seen.append((sim.driver.phase(st), left, int(c["measured"])))

    sim = Simulation(validate_scene(prepared_scene(tmp_path / "watched.h5")))
    sim.run(progress=note)
    assert_identical(tmp_path / "watched.h5", path)
    phases = [p for p, _, _ in seen]
    assert phases[0].startswith("preparation: flow at rate 0.1, strain ")
    assert any(p.startswith("preparation: relaxing after the flow") for p in phases)
    waits = [(p, left) for p, left, m in seen if "waiting for every site" in p]
    assert waits, phases[-5:]
    for p, left in waits:  # the count it gives is the state's: sites not yielded since the preparation
        assert p.startswith("transient: strain ") and " since the preparation, of 1;" in p
        assert f": {left} of 256 (" in p
    assert all(p == "steady" for p, _, m in seen if m > 0) and phases[-1] == "steady"
    assert [p for p, _, _ in seen].index("steady") > phases.index(waits[-1][0])


def test_ep_sweep_prints_where_each_point_stands(tmp_path):
    """ep sweep --progress-every: a line per interval for the point running in this process, with its
    driver's phase, the measured events against those asked and the events so far; 0: none."""
    import yaml
    from click.testing import CliRunner

    from epframework.cli import main

    d = prepared_scene(tmp_path / "unused.h5", avalanches=20)
    sc = tmp_path / "scene.yaml"
    sc.write_text(yaml.safe_dump(d))
    sw = tmp_path / "sweep.yaml"
    sw.write_text(yaml.safe_dump({"scene": str(sc), "grid": {"seed": [3]}, "output_dir": str(tmp_path / "out"),
                                  "jobs": 1}))
    out = CliRunner().invoke(main, ["sweep", str(sw), "--progress-every", "1e-9"]).output
    lines = [ln for ln in out.splitlines() if ln.startswith("[ep sweep] seed3: ")]
    assert any(": preparation: flow at rate 0.1" in ln for ln in lines), out[-2000:]
    assert any(": transient: strain " in ln for ln in lines)
    assert lines[-1].startswith("[ep sweep] seed3: steady; 19/20 measured, ") or \
        lines[-1].startswith("[ep sweep] seed3: steady; 20/20 measured, "), lines[-1]
    again = CliRunner().invoke(main, ["sweep", str(sw), "--progress-every", "0"]).output
    assert "seed3: " not in again  # done already; and no progress lines
    (tmp_path / "out" / "seed3.h5").unlink()
    quiet = CliRunner().invoke(main, ["sweep", str(sw), "--progress-every", "0"]).output
    assert "[ep sweep] done seed3" in quiet and "[ep sweep] seed3: " not in quiet
    (tmp_path / "out" / "seed3.h5").unlink()
    one = CliRunner().invoke(main, ["sweep", str(sw), "--index", "0", "--progress-every", "1e-9"]).output
    assert "[ep sweep] seed3: preparation: flow at rate 0.1" in one and "[ep sweep] seed3: steady; " in one


def test_ep_run_log_lines_say_what_the_transient_waits_for(tmp_path):
    """ep run without a terminal prints the driver's phase in its progress lines (not only the strain)."""
    import yaml
    from click.testing import CliRunner

    from epframework.cli import main

    d = prepared_scene(tmp_path / "run.h5", avalanches=10)
    d["output"]["progress_every_s"] = 1e-9
    sc = tmp_path / "scene.yaml"
    sc.write_text(yaml.safe_dump(d))
    out = CliRunner().invoke(main, ["run", str(sc)]).output
    assert "[ep] preparation: flow at rate 0.1, strain " in out
    assert "waiting for every site to yield since the preparation: " in out
    assert "[ep] steady: 10/10 measured, " in out


def test_sweep_point_lines_count_what_the_driver_counts():
    """A driver whose progress counts another counter (cyclic: cycles) is reported in it."""
    from types import SimpleNamespace

    from epframework.simulation import Simulation
    from epframework.sweep import PointReport

    lines = []
    rep = PointReport("p", lines.append, 0.0)
    cfg = SimpleNamespace(avalanches=300, progress_counter="cycle")
    sim = SimpleNamespace(state=SimpleNamespace(counters={"avalanches": 50, "measured": 0, "cycle": 7}),
                          driver=SimpleNamespace(config=cfg, phase=lambda st: "cycling"))
    sim.phase = lambda: Simulation.phase(sim)
    rep(sim)
    rep(sim)
    assert lines[-1].startswith("[ep sweep] p: cycling; 7/300 cycle, 50 events (")
    sim.driver.config = SimpleNamespace(avalanches=20)
    sim.driver.phase = lambda st: 1 / 0  # a failing phase text does not stop the run
    rep(sim)
    assert lines[-1].startswith("[ep sweep] p: phase unknown (ZeroDivisionError); 0/20 measured, ")
