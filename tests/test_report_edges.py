"""ep show on valid runs that measured nothing: a creep run that arrests during its transient."""
from click.testing import CliRunner

from epframework.cli import main
from epframework.report import _parts


def test_a_quantity_without_samples_is_none_measured():
    s = {"strain_rate": {"mean": None, "sem": None, "count": 0}, "arrested": True, "time": 9.25}
    assert _parts(s) == ["strain_rate = none measured", "arrested = True", "time = 9.25"]


def test_show_of_a_creep_run_arrested_in_its_transient(tmp_path):
    out = tmp_path / "creep.h5"
    r = CliRunner().invoke(main, ["run", "configs/creep2d.yaml", "--set", "driver.stress=0.6", "--set",
                                  "lattice.shape=[16,16]", "--output", str(out), "-q"])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(main, ["show", str(out)])
    assert r.exit_code == 0, r.output
    assert "arrested = True" in r.output and "none measured" in r.output


def test_show_names_the_scheme_run_the_meaning_of_pm_and_units(tmp_path):
    out = tmp_path / "q.h5"
    r = CliRunner().invoke(main, ["run", "configs/picard2d.yaml", "--set", "lattice.shape=[8,8]", "--set",
                                  "driver.avalanches=200", "--set", "driver.prepare=null", "--set",
                                  "driver.transient_strain=0.5", "--output", str(out), "-q"])
    assert r.exit_code == 0, r.output
    text = CliRunner().invoke(main, ["show", str(out)]).output
    assert "scheme exact (continuous time, no dt)" in text and "dt 0.01" not in text
    assert "± is one standard error" in text and "a lower bound" in text
    assert "duration = " in text and " τ" in text and "xmin: " in text and " μ" in text
    assert "recomputed every 1000 avalanches" in text


def test_show_of_a_time_driven_run_counts_segments(tmp_path):
    out = tmp_path / "creep.h5"
    r = CliRunner().invoke(main, ["run", "configs/creep2d.yaml", "--set", "driver.stress=0.6", "--set",
                                  "lattice.shape=[16,16]", "--output", str(out), "-q"])
    assert r.exit_code == 0, r.output
    text = CliRunner().invoke(main, ["show", str(out)]).output
    assert "scheme euler (dt 0.05)" in text and "segments)" in text and " avalanches)" not in text


def test_show_says_when_the_scene_sets_a_dt_the_scheme_ignores(tmp_path):
    out = tmp_path / "dt.h5"
    r = CliRunner().invoke(main, ["run", "configs/picard2d.yaml", "--set", "lattice.shape=[8,8]", "--set",
                                  "driver.avalanches=50", "--set", "driver.prepare=null", "--set",
                                  "driver.transient_strain=0.2", "--set", "numerics.dt=0.05", "--output", str(out), "-q"])
    assert r.exit_code == 0, r.output
    text = CliRunner().invoke(main, ["show", str(out)]).output
    assert "scheme exact (continuous time, no dt; the scene's numerics.dt 0.05 is ignored)" in text
