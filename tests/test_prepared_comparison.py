"""The committed records of the prepared 2D Picard campaign (configs/sweeps/fss_picard2d_prepared.yaml,
docs/figures/records/fss_picard2d_prepared/) agree with the long-transient campaign (paper_results.json,
fss_picard2d_paper), as docs/figures/make_prepared_comparison.py computes it: every tested quantity within 3
combined errors, the χ² over all of them not beyond chance, and the preparation's transient short."""
import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def load_script():
    spec = importlib.util.spec_from_file_location("make_prepared_comparison",
                                                  ROOT / "docs" / "figures" / "make_prepared_comparison.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_prepared_campaign_is_the_long_transient_steady_state():
    mod = load_script()
    res = mod.compare(mod.RECORDS)
    sizes = {tuple(s["shape"]): s for s in res["sizes"]}
    assert (64, 64) in sizes and (128, 128) in sizes
    for shape, s in sizes.items():
        assert s["never_yielded_since_preparation_max"] == 0.0
        p = s["prepared"]
        assert p["prepare_strain"] < 5.0 + 1e-6
        assert max(p["transient_after_prepare"]) <= 10.0  # the quasistatic part of the transient does not grow with L
        if s["seeds"] >= 3:  # fewer seeds are listed, not tested (make_prepared_comparison.py)
            tested = [q for q in s["quantities"] if q["tested"]]
            assert len(tested) >= 10
            bad = [(q["quantity"], round(q["z"], 2)) for q in tested if abs(q["z"]) >= mod.Z_MAX]
            assert not bad, f"L = {shape[0]}: {bad}"
    assert res["dof"] >= 20 and res["p"] > 0.01
