"""A scene is validated once per run (plus the one read-back that proves it survives being stored),
and once on resume."""
import pytest

import epframework.config as config
from epframework.errors import Interrupted

SCENE = """lattice: {shape: [8, 8]}
kernel: {name: eshelby}
rule: {name: picard}
driver: {name: quasistatic, avalanches: 40, transient_strain: 0.2}
observables: [{name: xmin}, {name: distance_histogram}]
"""


@pytest.fixture
def count(monkeypatch):
    calls = []
    real = config.validate_scene

    def counted(*a, **kw):
        calls.append(1)
        return real(*a, **kw)

    monkeypatch.setattr(config, "validate_scene", counted)
    return calls


def test_ep_run_validates_the_scene_once_and_reads_it_back_once(tmp_path, count):
    from click.testing import CliRunner

    from epframework.cli import main

    (tmp_path / "s.yaml").write_text(SCENE)
    r = CliRunner().invoke(main, ["run", str(tmp_path / "s.yaml"), "--output", str(tmp_path / "r.h5"), "--quiet"])
    assert r.exit_code == 0, r.output
    assert len(count) == 2  # the scene, and its stored JSON read back (check_round_trip)


def test_a_resume_validates_the_stored_scene_once(tmp_path, count):
    from click.testing import CliRunner

    from epframework.cli import main
    from epframework.simulation import Simulation

    (tmp_path / "s.yaml").write_text(SCENE)
    scene = config.load_scene(tmp_path / "s.yaml")
    with pytest.raises(Interrupted):
        Simulation(scene).run(output=str(tmp_path / "r.h5"), handle_signals=False,
                              progress=lambda s: s.request_stop(15) if s.state.counters["measured"] >= 10 else None)
    count.clear()
    r = CliRunner().invoke(main, ["run", "--resume", str(tmp_path / "r.h5"), "--quiet"])
    assert r.exit_code == 0, r.output
    assert len(count) == 1


def test_a_sweep_point_validates_its_scene_once(tmp_path, count):
    """A sweep's point (run_point, on a worker) gets the scene as stored JSON: validated once there."""
    from epframework.sweep import run_point

    (tmp_path / "s.yaml").write_text(SCENE)
    text = config.load_scene(tmp_path / "s.yaml").to_json()
    count.clear()
    assert run_point(text, str(tmp_path / "p.h5"))["status"] == "done"
    assert len(count) == 1
