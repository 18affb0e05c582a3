"""What a notebook passes to ep.run: numpy values are numbers, odd keys and paths are one-line errors."""
import numpy as np
import pytest
from click.testing import CliRunner

import epframework as ep
from epframework.cli import main
from epframework.errors import SceneError

BASE = {"lattice": {"shape": [8, 8]}, "kernel": {"name": "eshelby"}, "rule": {"name": "picard"},
        "driver": {"name": "quasistatic", "avalanches": 20, "transient_strain": 0.0}}


def test_numpy_scalars_and_arrays_are_plain_numbers(tmp_path):
    ov = {"driver.avalanches": np.int64(30), "lattice.shape": np.array([8, 8]), "kernel.kappa": np.float32(0.5),
          "lattice.initial_std": np.float64(0.1)}
    r = ep.run(BASE, overrides=ov, output=tmp_path / "a.h5")
    plain = ep.run(BASE, overrides={"driver.avalanches": 30, "lattice.shape": [8, 8], "kernel.kappa": 0.5,
                                    "lattice.initial_std": 0.1}, output=tmp_path / "b.h5")
    assert r.scene == plain.scene
    a, b = r.observables, plain.observables
    assert a.keys() == b.keys() and all(np.array_equal(a[k][d], b[k][d]) for k in a for d in a[k])


def test_a_numpy_value_inside_the_scene_mapping_is_a_number(tmp_path):
    scene = {**BASE, "driver": {**BASE["driver"], "avalanches": np.int32(10)}, "seed": np.uint8(3)}
    assert ep.run(scene, output=tmp_path / "a.h5").scene["seed"] == 3


def test_a_numpy_boolean_is_still_not_an_integer():
    with pytest.raises(SceneError, match="driver.quasistatic.avalanches"):
        ep.run(BASE, overrides={"driver.avalanches": np.bool_(True)})


@pytest.mark.parametrize("overrides, msg", [({1: 2}, "keys are dotted field names"),
                                            ({("a", "b"): 2}, "keys are dotted field names"),
                                            (["seed=1", 3], "'key=value' strings"),
                                            ("seed=1", "give a mapping")])
def test_odd_override_keys_are_one_line(overrides, msg):
    with pytest.raises(SceneError, match=msg) as e:
        ep.run(BASE, overrides=overrides)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("output, msg", [("", "empty path"), ("runs/a\x00b.h5", "NUL")])
def test_an_empty_or_nul_output_is_refused_not_replaced_by_the_scene_path(tmp_path, monkeypatch, output, msg):
    monkeypatch.chdir(tmp_path)
    scene = {**BASE, "output": {"path": str(tmp_path / "scene_path.h5")}}
    with pytest.raises(SceneError, match=msg):
        ep.run(scene, output=output)
    assert not (tmp_path / "scene_path.h5").exists()


def test_cli_output_empty_is_refused(tmp_path):
    import yaml

    (tmp_path / "s.yaml").write_text(yaml.safe_dump({**BASE, "output": {"path": str(tmp_path / "own.h5")}}))
    r = CliRunner().invoke(main, ["run", str(tmp_path / "s.yaml"), "--output", "", "-q"])
    assert r.exit_code == 2 and "output: an empty path" in r.output
    assert not (tmp_path / "own.h5").exists()
