"""Steady state checked, not assumed: the one-line warning of ep show, ep fss, Result.summary, ep.fss and
the FSS figure (epframework/steady.py), on a cold run with no transient and on a prepared run."""
import json
import math
import warnings

import numpy as np
import pytest
from click.testing import CliRunner
from reliability_helpers import small_scene

from epframework.cli import main
from epframework.config import validate_scene
from epframework.fss import sweep_table
from epframework.report import format_summary, summarize_run
from epframework.results import Result
from epframework.results import fss as api_fss
from epframework.simulation import Simulation
from epframework.steady import SteadyStateWarning, halves_z, table_warning, warning_line


def cold(path, seed=1):
    """No transient at all: the measurement starts from the initial stress."""
    d = small_scene(path, avalanches=300, seed=seed)
    d["driver"]["transient_strain"] = 0.0
    Simulation(validate_scene(d)).run()
    return path


def prepared(path, seed=1):
    d = small_scene(path, avalanches=400, seed=seed)
    d["driver"].update(transient_strain=1.0, transient_all_yielded=True,
                       prepare={"name": "flow", "rate": 0.1, "strain": 5.0})
    Simulation(validate_scene(d)).run()
    return path


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("steady")
    (base / "cold").mkdir()
    (base / "prep").mkdir()
    return {"cold": [cold(base / "cold" / f"s{s}.h5", s) for s in (1, 2)],
            "prep": [prepared(base / "prep" / f"s{s}.h5", s) for s in (1, 2)], "base": base}


def test_halves_z_sees_a_drift_and_not_noise():
    rng = np.random.default_rng(0)
    x = rng.standard_normal(4000)
    assert halves_z(x) < 3.0
    assert halves_z(x + np.linspace(0.0, 1.0, x.size)) > 5.0  # a drift of 1 σ over the series
    assert np.isnan(halves_z(x[:10]))


def test_cold_run_warns_in_one_line(runs):
    path = runs["cold"][0]
    info = summarize_run(str(path))
    st = info["steady_state"]
    assert st["since"] == "start" and st["never_yielded"] > 0.0
    text = format_summary(info)
    lines = [ln for ln in text.splitlines() if "not in its steady state" in ln]  # once (the κ⟨S⟩/N item names the steady state too)
    assert len(lines) == 1 and lines[0].strip().startswith("warning: not in its steady state:")
    assert "never yielded" in lines[0]
    out = CliRunner().invoke(main, ["show", str(path)])
    assert out.exit_code == 0 and sum("not in its steady state" in ln for ln in out.output.splitlines()) == 1
    with pytest.warns(SteadyStateWarning, match="never yielded"):
        Result(path).summary()


def test_prepared_run_does_not_warn(runs):
    for path in runs["prep"]:
        st = summarize_run(str(path))["steady_state"]
        assert st["since"] == "preparation" and st["never_yielded"] == 0.0
        assert st["xmin_halves_z"] < 3.0 and st["stress_halves_z"] < 3.0
        assert st["warning"] is None
        assert "preparation: flow at rate 0.1 to a strain of 5" in format_summary(summarize_run(str(path)))
        with warnings.catch_warnings():
            warnings.simplefilter("error", SteadyStateWarning)
            Result(path).summary()


def test_fss_warns_for_the_cold_sweep_only(runs, tmp_path):
    cold_dir, prep_dir = runs["base"] / "cold", runs["base"] / "prep"
    w = table_warning(sweep_table(cold_dir))
    assert w and "16x16" in w and "never yielded" in w
    assert table_warning(sweep_table(prep_dir)) is None
    out = CliRunner().invoke(main, ["fss", str(cold_dir)])
    assert out.exit_code == 0, out.output
    assert sum("not in the steady state" in ln for ln in out.stderr.splitlines()) == 1
    out = CliRunner().invoke(main, ["fss", str(prep_dir)])
    assert out.exit_code == 0 and "steady state" not in out.stderr
    with pytest.warns(SteadyStateWarning):
        api_fss(cold_dir, plot=tmp_path / "cold.png")
    # the records keep what the checks need: the same warning from them
    rec = tmp_path / "records"
    CliRunner().invoke(main, ["fss", str(cold_dir), "--save-records", str(rec), "--json"])
    r = json.loads(next(rec.glob("*.run.json")).read_text())
    assert r["never_yielded_since"] == "start" and r["never_yielded"] > 0.0 and "xmin_halves_z" in r
    assert table_warning(sweep_table(rec)) == w


def test_seeds_that_disagree_warn():
    assert warning_line({"xmin_seed_chi2": 0.9, "seeds": 3}) is None
    line = warning_line({"xmin_seed_chi2": 8.0, "seeds": 3})
    assert line and "seeds' <x_min> disagree" in line and "p = " in line
    z = warning_line({"xmin_halves_z": 4.2, "stress_halves_z": 1.0})
    assert z and "<x_min> drifts" in z and "stress" not in z.split("drifts")[1].split("(")[0]


def test_a_seed_whose_stress_drifts_makes_the_sweep_warn(runs, tmp_path):
    """The stress halves of each seed reach the sweep table and its one-line warning, from run files and from
    records alike (a record written before the check, without the field, does not warn)."""
    prep_dir = runs["base"] / "prep"
    t = sweep_table(prep_dir)
    assert all(math.isfinite(s["stress_halves_z_max"]) for s in t["sizes"])
    assert table_warning(t) is None
    bad = {**t, "sizes": [{**t["sizes"][0], "stress_halves_z_max": 3.4}]}
    w = table_warning(bad)
    assert w and "the stress drifts between the halves of the measurement by 3.4 errors" in w
    rec = tmp_path / "records"
    CliRunner().invoke(main, ["fss", str(prep_dir), "--save-records", str(rec), "--json"])
    files = sorted(rec.glob("*.run.json"))
    r = json.loads(files[0].read_text())
    assert math.isfinite(r["stress_halves_z"])
    r["stress_halves_z"] = 5.0
    files[0].write_text(json.dumps(r))
    w = table_warning(sweep_table(rec))
    assert w and "stress drifts" in w and "5.0 errors" in w
    del r["stress_halves_z"]
    files[0].write_text(json.dumps(r))
    assert table_warning(sweep_table(rec)) is None
