"""What ``ep show``, ``ep plugins`` and ``ep --version`` print."""
import re
from pathlib import Path

import pytest
from click.testing import CliRunner

import epframework as ep
from epframework.cli import first_sentence, main

ROOT = Path(__file__).parent.parent


@pytest.fixture(scope="module")
def run_path(tmp_path_factory):
    p = tmp_path_factory.mktemp("show") / "r.h5"
    ep.run(ROOT / "configs/picard2d.yaml", {"lattice.shape": [32, 32], "driver.avalanches": 1500,
                                            "driver.transient_strain": 1.0, "numerics.dt": 0.05, "seed": 2}, p)
    return p


def test_version():
    out = CliRunner().invoke(main, ["--version"]).output
    assert out.strip() == f"ep (epframework) {ep.__version__}"


def test_plugins_show_whole_first_sentences():
    out = CliRunner().invoke(main, ["plugins"]).output.strip().splitlines()
    assert len(out) >= 15
    for line in out:
        assert line.rstrip().endswith((".", ")", "!", "?")), line


def test_first_sentence():
    assert first_sentence("One (eq. 2) thing, e.g. this. Two.") == "One (eq. 2) thing, e.g. this."
    assert first_sentence("Wrapped\n    over lines. Next") == "Wrapped over lines."
    assert first_sentence(None) == ""


@pytest.mark.slow
def test_show_gives_p0_and_theta_with_errors_and_no_number_twice(run_path):
    res = CliRunner().invoke(main, ["show", str(run_path)])
    assert res.exit_code == 0, res.output
    out = res.output
    m = re.search(r"P0 = ([\d.]+) ± ([\d.]+)", out)
    assert m and float(m.group(2)) > 0
    assert re.search(r"θ = -?[\d.]+ ± [\d.]+", out), out
    for line in out.splitlines():
        if line.startswith("  ") and ":" in line and not line.lstrip().startswith(("scene", "timing", "numerics")):
            nums = re.findall(r"\d+\.\d{2,}", line)
            assert len(nums) == len(set(nums)), f"a number printed twice: {line}"
    for name in ("xmin", "stress", "avalanches"):
        line = next(l for l in out.splitlines() if l.startswith(f"  {name}:"))
        assert "±" in line, line
    aval = next(l for l in out.splitlines() if l.startswith("  avalanches:"))
    for k in ("size", "duration", "n_sites"):  # every mean with its error bar
        assert re.search(rf"{k} = [\d.]+ ± [\d.]+", aval), aval


def test_show_json_has_distance_metrics(run_path):
    info = ep.open(run_path).summary()
    dm = info["distance_metrics"]
    assert dm["P0"]["value"] > 0 and dm["P0"]["err"] > 0
    assert dm["theta"]["err"] > 0
