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
