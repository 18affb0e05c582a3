"""``ep table DIR``: every protocol tabulated by the keys its runs differ in; text, JSON and CSV agree; a
directory of unrelated runs is refused in one line naming why; the Herschel–Bulkley fit."""
import csv
import io
import json
import math
import shutil

import numpy as np
import pytest
from click.testing import CliRunner
from protocol_runs import make_runs

from epframework import analysis
from epframework.cli import main
from epframework.fss import sweep_table
from epframework.tables import as_text, sweep_summary


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    return make_runs(tmp_path_factory.getbasetemp() / "protocol_runs")


def ep_table(*args):
    r = CliRunner().invoke(main, ["table", *map(str, args)])
    return r.exit_code, r.stdout if hasattr(r, "stdout") else r.output


def _same(json_value, csv_text):
    if json_value is None:
        return csv_text == ""
    if isinstance(json_value, list):
        return csv_text == "x".join(map(str, json_value))
    if isinstance(json_value, (int, float)) and not isinstance(json_value, bool):
        return math.isclose(float(csv_text), float(json_value), rel_tol=1e-12, abs_tol=0.0)
    return csv_text == str(json_value)


@pytest.mark.slow
@pytest.mark.parametrize("what", ["fss", "flow", "creep", "thermal"])
def test_json_and_csv_agree(runs, what):
    code, out = ep_table(runs[what], "--json")
    assert code == 0, out
    table = json.loads(out)
    code, out = ep_table(runs[what], "--csv")
    assert code == 0, out
    lines = list(csv.reader(io.StringIO(out)))
    header, body = lines[0], lines[1:]
    assert [h.split(" [")[0] for h in header] == table["columns"]
    assert len(body) == len(table["rows"]) >= 2
    for row, line in zip(table["rows"], body, strict=True):
        for col, cell in zip(table["columns"], line, strict=True):
            assert _same(row[col], cell), (what, col, row[col], cell)
    code, text = ep_table(runs[what])
    assert code == 0 and len(text.strip().splitlines()) >= 1 + 1 + len(body)


@pytest.mark.slow
def test_each_protocol_is_recognized_by_its_control(runs):
    kinds = {k: sweep_summary(runs[k])["kind"] for k in ("flow", "creep", "thermal")}
    assert kinds == {"flow": "flow_curve", "creep": "creep", "thermal": "thermal"}
    flow = sweep_summary(runs["flow"])
    assert flow["control"] == {"key": "driver.rate", "role": "imposed_strain_rate", "units": "1/tau"}
    assert [r["driver.rate"] for r in flow["rows"]] == [0.1, 0.2] and {r["seeds"] for r in flow["rows"]} == {2}
    # steady plastic strain rate = γ̇/κ (κ = 1) within a few error bars
    for r in flow["rows"]:
        assert abs(r["plastic_rate"] - r["driver.rate"]) < 4 * r["plastic_rate_err"] + 0.05 * r["driver.rate"]
    assert "needs 3 strain rates" in flow["fits"][0]["why_no_fit"]  # two rates: no fit, and the table says why
    creep = {r["driver.stress"]: r for r in sweep_summary(runs["creep"])["rows"]}
    assert creep[0.4]["arrested_seeds"] == "1/1" and creep[0.4]["arrest_time"] > 0
    assert creep[0.9]["arrested_seeds"] == "0/1" and math.isnan(creep[0.9]["arrest_time"])
    thermal = sweep_summary(runs["thermal"])["rows"]
    assert thermal[0]["rule.temperature"] < thermal[1]["rule.temperature"]
    assert thermal[0]["plastic_rate"] < thermal[1]["plastic_rate"]  # hotter flows faster
    fit = sweep_summary(runs["thermal"])["fits"][0]
    assert fit["E"] > 0 and fit["dof"] == 0  # two temperatures: the Arrhenius line through both, E > 0
    assert "Arrhenius fit" in as_text(sweep_summary(runs["thermal"]))


@pytest.mark.slow
def test_a_quasistatic_sweep_gives_the_numbers_of_ep_fss(runs):
    s = sweep_summary(runs["fss"])
    fss = sweep_table(runs["fss"])
    assert s["kind"] == "fss" and s["keys"] == ["lattice.shape"]
    for row, size in zip(s["rows"], fss["sizes"], strict=True):
        assert row["lattice.shape"] == size["shape"]
        for k in ("xmin", "xmin_err", "P0", "P_xmin", "theta_w"):
            assert row[k] == size[k] or (math.isnan(row[k]) and math.isnan(size[k]))


@pytest.mark.slow
def test_unrelated_runs_are_refused_in_one_line(runs, tmp_path):
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    shutil.copy(runs["qs"], mixed / "qs.h5")
    shutil.copy(runs["creep_run"], mixed / "creep.h5")
    for cmd in (["table", str(mixed)], ["plot", str(mixed), "-o", str(tmp_path / "m.png")]):
        r = CliRunner().invoke(main, cmd)
        lines = r.output.strip().splitlines()
        assert r.exit_code == 2 and len(lines) == 1, r.output
        assert "different protocols" in lines[0] and "qs.h5" in lines[0] and "creep.h5" in lines[0]
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "notes.h5").write_text("not a run")
    r = CliRunner().invoke(main, ["table", str(empty)])
    assert r.exit_code == 2 and "no complete run files" in r.output.strip().splitlines()[-1]


def test_herschel_bulkley_fit_recovers_its_parameters():
    rates = np.geomspace(1e-4, 0.1, 7)
    stress = analysis.herschel_bulkley(rates, 0.75, 0.8, 1 / 1.6)
    err = np.full(rates.size, 1e-4)
    f = analysis.fit_herschel_bulkley(rates, stress, err)
    assert f["sigma_y"] == pytest.approx(0.75, abs=1e-4)
    assert f["beta"] == pytest.approx(1.6, rel=1e-3)
    assert f["A"] == pytest.approx(0.8, rel=1e-3)
    assert f["dof"] == 4 and f["chi2"] < 1e-6
    with pytest.raises(ValueError, match="3 strain rates"):
        analysis.fit_herschel_bulkley(rates[:2], stress[:2], err[:2])


def test_arrhenius_fit_recovers_its_parameters_and_its_error():
    t = np.array([0.05, 0.07, 0.1, 0.15, 0.2])
    rate = 3.0 * np.exp(-0.4 / t)
    f = analysis.fit_arrhenius(t, rate, 0.01 * rate)
    assert f["E"] == pytest.approx(0.4, rel=1e-10) and f["A"] == pytest.approx(3.0, rel=1e-9)
    assert f["dof"] == 3 and f["chi2"] < 1e-16
    # the error on E is that of a straight line in 1/T with errors 0.01 on ln(rate): sqrt(Σw / det)
    x, w = 1 / t, np.full(t.size, 1e4)
    det = w.sum() * (w * x * x).sum() - (w * x).sum() ** 2
    assert f["E_err"] == pytest.approx(np.sqrt(w.sum() / det), rel=1e-9)
    rng = np.random.default_rng(1)  # noisy rates: E within a few of its own error bars
    noisy = rate * np.exp(0.05 * rng.standard_normal(t.size))
    g = analysis.fit_arrhenius(t, noisy, 0.05 * noisy)
    assert abs(g["E"] - 0.4) < 4 * g["E_err"]
    with pytest.raises(ValueError, match="2 temperatures"):
        analysis.fit_arrhenius(t[:1], rate[:1], rate[:1])
    with pytest.raises(ValueError, match="2 temperatures or more with a positive rate"):
        analysis.fit_arrhenius(t[:2], [0.0, -1.0], [1.0, 1.0])  # arrested: no positive rate
    with pytest.raises(ValueError, match="2 different temperatures"):
        analysis.fit_arrhenius([0.1, 0.1], [1.0, 2.0], [0.1, 0.1])


def test_seeds_combine_with_their_spread_never_below_their_own_errors():
    assert analysis.combine_seeds([1.0], [0.1]) == (1.0, 0.1)
    m, e = analysis.combine_seeds([1.0, 1.0], [0.1, 0.1])
    assert m == 1.0 and e == pytest.approx(math.sqrt(0.02) / 2)
    m, e = analysis.combine_seeds([1.0, 3.0], [0.01, 0.01])
    assert m == 2.0 and e == pytest.approx(1.0)
