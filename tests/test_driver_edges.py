"""Time-driven drivers at their edges: refused in one line naming the field, never an internal error."""
import warnings

import pytest
import yaml

from epframework.config import validate_scene
from epframework.errors import SceneError
from epframework.simulation import Simulation

CREEP = yaml.safe_load(open("configs/creep2d.yaml"))
FLOW = yaml.safe_load(open("configs/flow_curve2d.yaml"))


def _with(scene, **driver):
    return {**scene, "lattice": {**scene["lattice"], "shape": [16, 16]}, "driver": {**scene["driver"], **driver}}


@pytest.mark.parametrize("scene, driver, field", [
    (CREEP, {"duration": 1e300, "sample_time": 1e-300}, "driver.stress"),
    (CREEP, {"duration": 1e300}, "driver.stress"),
    (FLOW, {"strain": 1e300}, "driver.strain_rate"),
    (FLOW, {"sample_strain": 1e-300}, "driver.strain_rate"),
])
def test_runs_of_more_segments_than_can_be_recorded_are_refused(scene, driver, field):
    with pytest.raises(SceneError, match="segments, more than a run records") as e:
        validate_scene(_with(scene, **driver))
    assert str(e.value).startswith(field) and "\n" not in str(e.value)


def test_an_imposed_stress_beyond_float32_names_the_field_without_warnings(tmp_path):
    scene = _with(CREEP, stress=1e300)
    scene["numerics"] = {**scene.get("numerics", {}), "dtype": "float32"}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the overflow of the cast printed four RuntimeWarning lines
        with pytest.raises(SceneError, match=r"^driver.stress: 1e\+300 does not fit the run's float32"):
            Simulation(validate_scene(scene)).run(output=str(tmp_path / "r.h5"))
    assert not (tmp_path / "r.h5").exists()


@pytest.mark.parametrize("rate, sample, refused", [(1.0, 0.01, True), (1.0, 0.03, True), (0.01, 0.01, False)])
def test_euler_segments_load_the_strain_asked_for(tmp_path, rate, sample, refused):
    """Under scheme euler a segment is whole steps of dt: at rate 1 and dt 0.05 a sample_strain of 0.01 was
    one step, five times the strain asked for."""
    scene = _with(FLOW, rate=rate, sample_strain=sample, strain=0.05, transient_strain=0.0)
    sim = Simulation(validate_scene(scene))
    if refused:
        with pytest.raises(SceneError, match=r"^driver.strain_rate.sample_strain: a segment of .* the time and strain"):
            sim.run(output=str(tmp_path / "r.h5"))
        assert not (tmp_path / "r.h5").exists()
    else:
        sim.run(output=str(tmp_path / "r.h5"))
        assert sim.state.counters["strain"] == pytest.approx(0.05, rel=1e-9)


def test_euler_segments_off_by_a_few_percent_say_so(tmp_path, caplog):
    scene = _with(FLOW, rate=0.03, sample_strain=0.01, strain=0.03, transient_strain=0.0)
    with caplog.at_level("WARNING", logger="epframework"):
        Simulation(validate_scene(scene)).run(output=str(tmp_path / "r.h5"))
    assert any("+5.0 % of the strain or time asked" in r.getMessage() for r in caplog.records)


def test_a_lattice_that_does_not_fit_in_memory_is_refused_before_allocation(tmp_path, monkeypatch):
    import epframework.simulation as simulation

    monkeypatch.setattr(simulation, "available_memory", lambda: 10_000)  # bytes
    scene = {"lattice": {"shape": [16, 16]}, "kernel": {"name": "eshelby"}, "rule": {"name": "picard"},
             "driver": {"name": "quasistatic", "avalanches": 5}}
    sim = Simulation(validate_scene(scene))
    with pytest.raises(SceneError, match=r"^lattice.shape: \[16, 16\] \(256 sites\) needs about .* GiB") as e:
        sim.run(output=str(tmp_path / "r.h5"))
    assert "\n" not in str(e.value) and not (tmp_path / "r.h5").exists()
    assert "sigma" not in sim.state  # nothing was allocated
