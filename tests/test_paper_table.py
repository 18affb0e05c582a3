"""The paper table's 'no' rows say whether the data move toward the paper's value (docs/figures/make_paper_table.py)."""
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "docs" / "figures"))
from make_paper_table import trend  # noqa: E402


def summary(exponents, err=0.001, key="xmin"):
    """Sizes N = 4^k whose y = N^a with the successive local exponents ``exponents`` (relative error ``err``)."""
    sizes, y = [], 1.0
    for k in range(len(exponents) + 1):
        if k:
            y *= 4.0 ** exponents[k - 1]
        sizes.append({"shape": [2**k, 2**k], "N": 4**k, key: y, key + "_err": err * y})
    return {"sizes": sizes}


@pytest.mark.parametrize("exps, how", [((-0.60, -0.56, -0.53), "toward"), ((-0.52, -0.55, -0.60), "away from"),
                                       ((-0.55, -0.5505, -0.5500), "not moving beyond the errors from")])
def test_the_local_exponents_of_the_last_two_pairs_decide(exps, how):
    t = trend(summary(exps), "exponent", "xmin", -0.5)
    assert t.endswith(f": {how} the paper's"), t
    assert f"{exps[-1]:.3f}"[:5] in t.replace("−", "-")


def test_the_largest_values_and_too_few_sizes():
    s = {"sizes": [{"shape": [L, L], "N": L * L, "theta": th, "theta_err": 0.002}
                   for L, th in ((64, 0.70), (128, 0.74), (256, 0.80))]}
    assert "toward the paper's" in trend(s, "value", "theta", 1.0)
    assert "away from the paper's" in trend(s, "value", "theta", 0.6)
    assert trend({"sizes": s["sizes"][:1]}, "value", "theta", 1.0) == ""
    assert trend(summary((-0.6,)), "exponent", "xmin", -0.5) == ""  # one local exponent: nothing to compare
    assert "toward the paper's" in trend(summary((-0.6, -0.55)), "exponent", "xmin", -0.5)  # two: enough
