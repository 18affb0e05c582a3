"""The analysis of the cyclic-shear campaign (docs/figures/make_cyclic_transition.py, docs/cyclic.md): its functions
on synthetic records with a known answer, and the committed records regenerating the committed table."""
import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def load_script():
    spec = importlib.util.spec_from_file_location("make_cyclic_transition",
                                                  ROOT / "docs" / "figures" / "make_cyclic_transition.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


mod = load_script()


def rec(L, a, seed, absorbing, cycle=None, period=1, cap=300, yielded=(5,)):
    return {"format": mod.RECORD_FORMAT, "source": f"shape{L}x{L}_amplitude{a}_seed{seed}", "complete": True,
            "L": L, "shape": [L, L], "amplitude": a, "seed": seed, "cycle_cap": cap, "tolerance": 0.0,
            "cycles": (cycle + period) if absorbing else cap, "absorbing": absorbing,
            "absorbing_cycle": cycle if absorbing else None, "detected_cycle": (cycle + period) if absorbing else None,
            "period": period if absorbing else None, "yielded_last": list(yielded), "mean_yielded_sites": 1.0,
            "wall_s": 1.0}


def step_records(L, gamma_step, amps, seeds=4):
    """Every run below gamma_step absorbs (after a + seed cycles), none above."""
    return [rec(L, a, s, a < gamma_step, cycle=int(100 * a) + s, yielded=(10 * s, 10 * s + 2))
            for a in amps for s in range(1, seeds + 1)]


def test_a_step_in_the_absorbed_fraction_is_found_between_its_two_amplitudes():
    amps = [0.70, 0.75, 0.80, 0.85, 0.90]
    res = mod.critical_amplitude(step_records(16, 0.82, amps), n_boot=200)
    v = res[16]
    assert v["gamma_c"] == pytest.approx(0.825)  # the midpoint of 0.80 (all absorbed) and 0.85 (none)
    assert v["boot_std"] == pytest.approx(0.0, abs=1e-12)  # every resample is the same step
    assert v["boot_unbracketed"] == 0.0 and v["runs"] == 20


def test_the_crossing_interpolates_linearly_and_hits_a_grid_point_at_one_half():
    assert mod.crossing([0.1, 0.2, 0.3], [1.0, 0.75, 0.25]) == pytest.approx(0.25)
    assert mod.crossing([0.1, 0.2, 0.3], [1.0, 0.5, 0.0]) == pytest.approx(0.2)
    assert mod.crossing([0.3, 0.1, 0.2], [0.0, 1.0, 0.5]) == pytest.approx(0.2)  # order of the grid irrelevant
    assert math.isnan(mod.crossing([0.1, 0.2], [1.0, 0.8]))  # not bracketed
    assert math.isnan(mod.crossing([0.1, 0.2], [0.3, 0.0]))


def test_a_non_monotone_fraction_is_made_non_increasing_before_the_crossing():
    # 1, 0.25, 0.75, 0: the pooled fit is 1, 0.5, 0.5, 0 (equal weights) and crosses 1/2 at the second point
    np.testing.assert_allclose(mod.isotonic_decreasing(np.array([1, 0.25, 0.75, 0]), np.ones(4)), [1, 0.5, 0.5, 0])
    assert mod.crossing([1, 2, 3, 4], [1, 0.25, 0.75, 0]) == pytest.approx(2.0)
    # weights: the cell with 3 runs outweighs the one with 1: (0.25·1 + 0.75·3)/4 = 0.625 at both points
    np.testing.assert_allclose(mod.isotonic_decreasing(np.array([0.25, 0.75]), np.array([1, 3])), [0.625, 0.625])


def test_cell_statistics_on_known_records():
    rs = [rec(32, 0.8, 1, True, cycle=4), rec(32, 0.8, 2, True, cycle=10), rec(32, 0.8, 3, True, cycle=40),
          rec(32, 0.8, 4, False, yielded=(100, 120)), rec(32, 0.9, 1, False, yielded=(300,)),
          rec(32, 0.9, 2, False, yielded=(200,))]
    rows = {c["amplitude"]: c for c in mod.cell_stats(rs)[32]}
    c = rows[0.8]
    assert (c["runs"], c["absorbed"], c["active_runs"]) == (4, 3, 1)
    assert c["fraction"] == 0.75 and c["fraction_err"] == pytest.approx(math.sqrt(0.75 * 0.25 / 4))
    assert c["median_cycles"] == 10 and c["mean_cycles"] == 18 and c["max_cycles"] == 40
    assert c["yielded_last_mean"] == 110 and c["yielded_last_per_site"] == pytest.approx(110 / 1024)
    c = rows[0.9]
    assert c["fraction"] == 0 and math.isnan(c["median_cycles"]) and c["yielded_last_mean"] == 250
    assert c["wilson_lo"] == 0.0 and 0 < c["wilson_hi"] < 1
    # censored at 20 cycles: the run absorbed at 40 (detected at 41) counts as not absorbed
    c = {c["amplitude"]: c for c in mod.cell_stats(rs, cap=20)[32]}[0.8]
    assert (c["absorbed"], c["cycle_cap"], c["max_cycles"]) == (2, 20, 10)


def test_the_wilson_interval():
    lo, hi = mod.wilson(5, 10)
    assert lo < 0.5 < hi and hi - 0.5 == pytest.approx(0.5 - lo)
    lo, hi = mod.wilson(10, 10, z=1.0)
    assert hi == pytest.approx(1.0) and lo == pytest.approx(10 / 11)  # n/(n + z²) at k = n


def test_censoring_lowers_the_crossing():
    """Runs that absorb late count as absorbed only under the longer cap, so the crossing moves up with it."""
    rs = []
    for a, t in ((0.8, 5), (0.85, 150), (0.9, 1000)):
        rs += [rec(16, a, s, t < 300, cycle=t) for s in range(1, 5)]
    res = mod.analyse(rs, caps=(100,))
    assert res["critical_by_cap"]["100"]["16"] == pytest.approx(0.825)
    assert res["critical_by_cap"]["300"]["16"] == pytest.approx(0.875)


def test_the_grid_interval_of_a_crossing():
    assert mod.bracket_width([0.78, 0.79, 0.795, 0.8], 0.7975) == pytest.approx(0.005)
    assert mod.bracket_width([0.78, 0.79, 0.8], 0.79) == 0.0  # on a grid point
    assert mod.bracket_width([0.78, 0.79], 0.9) == 0.0  # outside the grid
    assert math.isnan(mod.bracket_width([0.78, 0.79], float("nan")))
    v = {"amplitudes": [0.79, 0.795], "gamma_c": 0.7925, "boot_std": 0.0}
    assert mod.crossing_error(v) == pytest.approx(0.005 / math.sqrt(12))  # the grid alone bounds it
    v["boot_std"] = 0.01
    assert mod.crossing_error(v) == 0.01  # the bootstrap's spread is larger


def test_the_finite_size_fit_recovers_a_known_power_law():
    """Crossings on γc(L) = 0.79 + 0.9 L^(−1.1) exactly, with errors of 0.001: the fit returns the three
    parameters and χ² ≈ 0; perturbed by one error at one size, χ² grows and γ∞ moves by less than its error."""
    Ls = [16, 32, 64, 128, 256]

    def crit(shift=0.0):
        out = {}
        for L in Ls:
            g = 0.79 + 0.9 * L ** -1.1 + (shift if L == 64 else 0.0)
            out[L] = {"gamma_c": g, "boot_std": 0.001, "amplitudes": [g - 0.0005, g + 0.0005]}
        return out

    f = mod.finite_size_fit(crit())
    assert f["fitted"] and f["sizes"] == Ls
    assert f["gamma_inf"] == pytest.approx(0.79, abs=1e-6)
    assert f["b"] == pytest.approx(1.1, abs=1e-4) and f["a"] == pytest.approx(0.9, abs=1e-4)
    assert f["chi2_dof"] < 1e-8
    g = mod.finite_size_fit(crit(0.001))
    assert g["chi2_dof"] > 0.05 and abs(g["gamma_inf"] - 0.79) < g["gamma_inf_err"]
    few = mod.finite_size_fit({L: v for L, v in crit().items() if L < 128})
    assert few["fitted"] is False  # three sizes, three parameters: no fit


def test_the_committed_records_regenerate_the_committed_table():
    records = mod.load_records()
    assert len(records) >= 2 * 4 * 5, "the campaign's records are committed under docs/figures/records/"
    assert {r["L"] for r in records} >= {16, 32}
    res = mod.analyse(records)
    text = mod.DOC.read_text()
    committed = text.split(mod.BEGIN, 1)[1].split(mod.END, 1)[0].strip()
    assert committed == mod.table(res)
    stored = json.loads((ROOT / "docs" / "figures" / "cyclic_transition.json").read_text())
    assert json.dumps(stored["critical"]) == json.dumps(mod.strict(res["critical"]))  # the same floats
