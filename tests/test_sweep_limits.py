"""A sweep grid is refused in one line before it is planned when it has too many points or run names
that no file system can hold."""
import pytest
import yaml

import epframework.sweep as sweep_module
from epframework.errors import SceneError
from epframework.sweep import MAX_POINTS, plan


def _sweep(tmp_path, grid):
    scene = {"lattice": {"shape": [8, 8]}, "kernel": {"name": "eshelby"}, "rule": {"name": "picard"},
             "driver": {"name": "quasistatic", "avalanches": 10}}
    (tmp_path / "scene.yaml").write_text(yaml.safe_dump(scene))
    (tmp_path / "sweep.yaml").write_text(yaml.safe_dump({"scene": "scene.yaml", "grid": grid,
                                                         "output_dir": str(tmp_path / "runs")}))
    return tmp_path / "sweep.yaml"


def test_a_grid_of_a_million_points_is_refused_before_any_point_is_planned(tmp_path, monkeypatch):
    p = _sweep(tmp_path, {"seed": list(range(1000)), "driver.avalanches": list(range(1, 1001))})

    def no_point(data):  # planning validates every point (5 min and 6.5 GB for 10^6 of them)
        raise AssertionError("a point was validated")

    monkeypatch.setattr(sweep_module, "validate_scene", no_point)
    with pytest.raises(SceneError, match=r"1000 × 1000 = 1000000 points") as e:
        plan(p)
    assert "\n" not in str(e.value) and str(MAX_POINTS) in str(e.value)


def test_a_run_name_too_long_for_a_file_name_is_refused(tmp_path):
    p = _sweep(tmp_path, {"description": ["x" * 300]})
    with pytest.raises(SceneError, match="run name of .* bytes") as e:
        plan(p)
    assert "\n" not in str(e.value)
