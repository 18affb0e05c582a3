"""Scene numbers are read as numbers in every form a person writes them, and a NaN is named as such."""
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from epframework.config import load_yaml, validate_scene
from epframework.errors import SceneError

BASE = """\
lattice: {{shape: [8, 8]}}
kernel: {{name: eshelby, kappa: {kappa}}}
rule: {{name: picard}}
driver: {{name: quasistatic, avalanches: 10}}
"""


@pytest.mark.parametrize("text, value", [("1e-6", 1e-6), ("1E-6", 1e-6), ("+1e-6", 1e-6), ("1e+2", 100.0),
                                         ("1.0e-6", 1e-6), ("1.e-6", 1e-6), ("0.5", 0.5), (".5", 0.5),
                                         ("5", 5), ("1_000e-3", 1.0)])
def test_exponent_forms_are_numbers(text, value):
    got = load_yaml(f"v: {text}")["v"]
    assert not isinstance(got, str) and got == value


def test_quoted_and_non_numeric_scalars_stay_strings():
    assert load_yaml('a: "1e-6"\nb: e6\nc: 1e\nd: 1e-6x') == {"a": "1e-6", "b": "e6", "c": "1e", "d": "1e-6x"}


@given(st.floats(min_value=1e-300, max_value=1e300, allow_nan=False, allow_infinity=False))
def test_every_repr_of_a_float_reads_back_exactly(x):
    for text in (repr(x), f"{x:e}", f"{x:E}"):
        assert load_yaml(f"v: {text}")["v"] == float(text)


def test_a_small_kappa_written_plainly_validates():
    scene = validate_scene(load_yaml(BASE.format(kappa="1e-6")))
    assert math.isclose(scene.kernel.kappa, 1e-6)


def test_nan_on_a_bounded_field_is_named_nan():
    with pytest.raises(SceneError) as e:
        validate_scene(load_yaml(BASE.format(kappa=".nan")))
    msg = str(e.value)
    assert "kernel" in msg and "kappa" in msg and "NaN" in msg and "\n" not in msg
