"""``ep plot`` / ``ep.plot`` / ``Result.plot``: every kind of figure is written as a valid PNG, PDF and SVG;
axis labels carry units; no lower error bar reaches zero on a log axis; points a log axis cannot show are
reported (a negative Σ − Σ_y on a linear inset)."""
import numpy as np
import pytest
from click.testing import CliRunner
from protocol_runs import make_runs

import epframework as ep
from epframework.cli import main
from epframework.plotting import flow_curve_figure, run_figure, sweep_figures

MAGIC = {".png": b"\x89PNG\r\n\x1a\n", ".pdf": b"%PDF"}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    return make_runs(tmp_path_factory.getbasetemp() / "protocol_runs")


def valid(path):
    data = path.read_bytes()
    assert len(data) > 10_000, f"{path}: {len(data)} bytes"
    if path.suffix == ".svg":
        assert b"<svg" in data[:2000] and data.rstrip().endswith(b"</svg>")
    else:
        assert data.startswith(MAGIC[path.suffix])


@pytest.mark.parametrize("suffix", [".png", ".pdf", ".svg"])
@pytest.mark.parametrize("what", ["qs", "creep_run", "fss", "flow", "creep", "thermal"])
@pytest.mark.slow
def test_each_kind_of_figure_writes_a_valid_file(runs, tmp_path, what, suffix):
    out = tmp_path / f"fig{suffix}"
    written = ep.plot(runs[what], out)
    assert written == [str(out)]
    valid(out)


@pytest.mark.slow
def test_the_cli_and_result_plot(runs, tmp_path):
    r = CliRunner().invoke(main, ["plot", str(runs["qs"]), "-o", str(tmp_path / "a.png")])
    assert r.exit_code == 0, r.output
    valid(tmp_path / "a.png")
    assert ep.open(runs["creep_run"]).plot(tmp_path / "b.svg") == str(tmp_path / "b.svg")
    valid(tmp_path / "b.svg")
    bad = CliRunner().invoke(main, ["plot", str(runs["qs"]), "-o", str(tmp_path / "a.jpeg")])
    assert bad.exit_code == 2 and len(bad.output.strip().splitlines()) == 1 and ".png" in bad.output


@pytest.fixture(scope="module")
def figures(runs):
    return {"qs": run_figure(runs["qs"]), "creep_run": run_figure(runs["creep_run"]),
            **{k: sweep_figures(runs[k])[0][0] for k in ("fss", "flow", "creep", "thermal")}}


def _axes(fig):
    return [ax for ax in fig.get_axes() if ax.get_visible()]


@pytest.mark.slow
def test_a_run_has_the_panels_of_its_observables_lettered_with_units(runs):
    fig = run_figure(runs["qs"])
    titles = [ax.get_title(loc="left") for ax in _axes(fig)]
    assert [t[:3] for t in titles] == ["(a)", "(b)", "(c)", "(d)"]
    assert any("P(x)" in t for t in titles) and any("P(S)" in t for t in titles)
    px = next(ax for ax in _axes(fig) if "P(x)" in ax.get_title(loc="left"))
    assert px.get_xscale() == px.get_yscale() == "log"
    assert px.get_xlabel() == "$x$ [μ]" and px.get_ylabel() == "$P(x)$ [1/μ]"
    assert any("x_{\\min}" in line.get_label() for line in px.get_lines())  # <x_min> marked
    flow = run_figure(runs["creep_run"])
    assert {ax.get_xlabel() for ax in _axes(flow)} == {"$t$ [τ]"}
    assert any("[1/τ]" in ax.get_ylabel() for ax in _axes(flow))


@pytest.mark.slow
def test_axis_labels_carry_units_never_internal_names(figures):
    for name, fig in figures.items():
        for ax in _axes(fig):
            for label in (ax.get_xlabel(), ax.get_ylabel()):
                if not label or ax in sum((list(a.child_axes) for a in fig.get_axes()), []):
                    continue
                assert "mu]" not in label and "tau]" not in label and "log_bin" not in label, (name, label)
                assert "$" in label, (name, label)  # a symbol, not a dataset name
        units = [lab for ax in _axes(fig) for lab in (ax.get_xlabel(), ax.get_ylabel()) if "[" in lab]
        assert units, f"{name}: no axis with units"


def _lower_ends(ax):
    """The lowest y of every error bar (LineCollection segments) and band (PolyCollection) of ``ax``."""
    from matplotlib.collections import LineCollection, PolyCollection

    for c in ax.collections:
        if isinstance(c, LineCollection):
            for seg in c.get_segments():
                if len(seg):
                    yield float(np.min(np.asarray(seg)[:, 1]))
        elif isinstance(c, PolyCollection):
            for path in c.get_paths():
                yield float(np.min(path.vertices[:, 1]))


@pytest.mark.slow
def test_no_lower_error_bar_at_or_below_zero_on_a_log_axis(figures):
    seen = 0
    for name, fig in figures.items():
        for ax in fig.get_axes():
            if ax.get_yscale() != "log":
                continue
            ends = list(_lower_ends(ax))
            seen += len(ends)
            assert all(e > 0 for e in ends), (name, ax.get_title(loc="left"), min(ends))
    assert seen > 50  # the figures do have error bars on log axes


def test_a_negative_sigma_minus_sigma_y_goes_on_a_linear_inset():
    rows = [{"driver.rate": r, "seeds": 1, "steady_stress": s, "steady_stress_err": 0.01, "plastic_rate": r,
             "plastic_rate_err": 0.1 * r} for r, s in ((0.01, 0.50), (0.03, 0.56), (0.1, 0.62), (0.3, 0.8))]
    summary = {"control": {"key": "driver.rate", "role": "imposed_strain_rate", "units": "1/tau"},
               "columns": ["driver.rate", "seeds", "steady_stress", "steady_stress_err", "plastic_rate",
                           "plastic_rate_err", "arrested_seeds", "arrest_strain", "arrest_time"],
               "rows": rows, "fits": [{"values": {}, "sigma_y": 0.55, "sigma_y_err": 0.01, "A": 0.6, "A_err": 0.1,
                                       "beta": 2.0, "beta_err": 0.1, "chi2": 1.0, "dof": 1}]}
    fig = flow_curve_figure(summary)
    b = fig.get_axes()[1]
    assert b.get_yscale() == "log" and b.child_axes, "no inset"
    inset = b.child_axes[0]
    assert inset.get_yscale() == "linear"
    drawn = inset.get_lines()[0].get_ydata()  # the points of the errorbar (its caps come after)
    assert np.allclose(drawn, [-0.05, 0.01, 0.07, 0.25])  # every point, the negative one included
    assert any("not on the log axis" in t.get_text() for t in b.get_legend().get_texts())


def test_a_run_without_panels_and_a_missing_path_are_one_line(tmp_path):
    r = CliRunner().invoke(main, ["plot", str(tmp_path / "none.h5"), "-o", str(tmp_path / "a.png")])
    assert r.exit_code == 2 and len(r.output.strip().splitlines()) == 1 and "no such" in r.output
