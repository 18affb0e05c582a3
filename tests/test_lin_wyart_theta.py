"""The analysis of ``docs/figures/make_lin_wyart_theta.py`` on synthetic data with known answers."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "docs/figures/make_lin_wyart_theta.py"


@pytest.fixture(scope="module")
def lw():
    spec = importlib.util.spec_from_file_location("make_lin_wyart_theta", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def power_law_sample(rng, theta, n, lo=1e-4, hi=0.2):
    """n values of a density ∝ x^theta on [lo, hi] (inverse transform)."""
    u, a = rng.random(n), theta + 1
    return (lo**a + u * (hi**a - lo**a)) ** (1 / a)


@pytest.mark.parametrize("theta", [0.0, 0.1, 0.5])
@pytest.mark.slow
def test_pooled_theta_recovers_the_exponent_with_an_honest_jackknife_error(lw, theta):
    """16 'seeds' of 2000 values from P ∝ x^θ: the pooled ML θ on [1e-3, 0.1] is within 3 jackknife errors of the
    truth, and the jackknife error is within a factor 2 of the spread of θ over 20 repetitions."""
    rng = np.random.default_rng(7)
    reps = [lw.theta_pooled([power_law_sample(rng, theta, 2000) for _ in range(16)], 1e-3, 0.1) for _ in range(20)]
    t, e = np.array(reps).T
    assert np.all(np.abs(t - theta) < 3 * e + 1e-3), (t, e)
    assert 0.5 < e.mean() / t.std(ddof=1) < 2.0, (e.mean(), t.std(ddof=1))


def test_shape_of_theta_tells_constant_monotonic_and_non_monotonic_apart(lw):
    """θ ± 0.01 on 8 stresses: a constant does not vary; a convex monotonic rise varies and is not called
    non-monotonic (a parabola would beat the line there, which is why the test is on rises and drops); a V shape
    with a 0.1 dip is non-monotonic."""
    rng = np.random.default_rng(3)
    sig = np.linspace(0.1, 0.49, 8)
    key = "theta_0.001_0.1"

    def rows(t):
        return [{"Sigma": float(s), key: [float(v + rng.normal(0, 0.01)), 0.01]} for s, v in zip(sig, t, strict=True)]

    const = lw.shape_of_theta(rows(np.full(8, 0.05)), key)
    assert not const["varies"] and not const["non_monotonic"]
    rise = lw.shape_of_theta(rows(0.03 + 4 * np.maximum(sig - 0.3, 0) ** 2 * 6), key)
    assert rise["varies"] and not rise["non_monotonic"] and rise["max_drop_sigma"] < 3
    vee = lw.shape_of_theta(rows(0.2 - 0.6 * np.minimum(sig - 0.1, 0.5 - sig)), key)
    assert vee["varies"] and vee["non_monotonic"]


def test_yield_stress_bracket_and_logistic_midpoint(lw):
    """Quenches that flow with probability 1/(1 + exp(-(Σ - 0.5)/0.004)) at 400 stresses: the logistic fit
    finds Σ_1/2 = 0.5 within 3 errors; outcomes separated by a step give the bracket and no fit."""
    rng = np.random.default_rng(11)
    s = rng.uniform(0.48, 0.52, 400)
    fl = (rng.random(400) < 1 / (1 + np.exp(-(s - 0.5) / 0.004))).astype(int)
    out = lw.bracket([{"per_seed": [[float(a), int(b)] for a, b in zip(s, fl, strict=True)]}])
    assert abs(out["half"] - 0.5) < 3 * out["half_err"] and 0 < out["half_err"] < 0.003, out
    assert out["flowed_min"] < out["arrested_max"]
    step = lw.bracket([{"per_seed": [[float(a), int(a > 0.5)] for a in s]}])
    assert step["arrested_max"] < 0.5 < step["flowed_min"] and "half" not in step


@pytest.fixture
def table(tmp_path, monkeypatch):
    spec = importlib.util.spec_from_file_location("make_paper_table", SCRIPT.parent / "make_paper_table.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    monkeypatch.setattr(mod, "HERE", tmp_path)
    return mod


def _summaries(tmp_path, varies, rise, drop, dip_drop=None):
    import json

    arrested = {"Sigma": [0.1, 0.49], "theta": [0.03, 0.12], "points": 10, "p_degree0": 1e-40 if varies else 0.5,
                "p_degree1": 1e-8, "max_rise_sigma": rise, "max_drop_sigma": drop, "varies": varies}
    summary = {"N": 10000, "arrested": arrested, "flowing": {"Sigma": [0.55, 0.8], "theta_abs_max": 0.008},
               "yield_stress": {"half": 0.5, "half_err": 0.0004, "arrested_max": 0.503, "flowed_min": 0.499}}
    (tmp_path / "lin_wyart_theta.json").write_text(json.dumps({"summary": summary}))
    if dip_drop is not None:
        shape = {"Sigma": [0.1, 0.4], "theta": [0.03, 0.06], "max_rise_sigma": 5.0, "max_drop_sigma": dip_drop}
        (tmp_path / "lin_wyart_dip.json").write_text(json.dumps({"seeds": 320, "w": 0.5, "window": "theta_0.001_0.1",
                                                                 "shape": {"theta_0.001_0.1": shape}}))


@pytest.mark.parametrize("varies,rise,drop,dip_drop,verdict", [
    (False, 1.0, 1.0, None, "| no: θ constant"),
    (True, 8.9, 3.5, None, "| yes |"),
    (True, 8.9, 1.2, 3.4, "| yes |"),          # the many-seed scan resolves a dip
    (True, 8.9, 1.2, 0.6, "| no: θ varies continuously"),   # ... or finds none: monotonic
    (True, 8.9, 1.2, 2.5, "| open:"),          # in between: still open
    (True, 8.9, 1.2, None, "| open:"),         # no scan
    (True, 2.0, 1.2, 0.5, "| open:"),          # no significant rise: monotonic is not shown either
])
def test_the_lin_wyart_row_verdict(table, tmp_path, varies, rise, drop, dip_drop, verdict):
    """The table's Lin–Wyart row: yes only with a significant rise and drop, no when constant or when the
    many-seed scan finds no drop beside a significant rise, open otherwise."""
    _summaries(tmp_path, varies, rise, drop, dip_drop)
    row = table.lin_wyart_row()
    assert verdict in row and row.count("\n") == 0
