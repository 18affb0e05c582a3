"""Law pieces are probed when a rule is built: what they write and return must be what their slot and
flags declare, and a mistake is one line naming the rule and the piece (it ran silently wrong, or ended
in 'internal error' with a numba typing dump)."""
import law_mistakes as m
import numpy as np
import pytest

from epframework.engine import laws
from epframework.engine.laws import Piece, probe_law
from epframework.errors import SceneError


@pytest.mark.parametrize("piece, msg", [
    (Piece(m.writes_thr_undeclared), "writes thr\\[i\\] but does not declare changes_threshold=True"),
    (Piece(m.writes_sigma, changes_threshold=True), "writes sigma"),
    (Piece(m.writes_neighbour, changes_threshold=True), "threshold of other sites"),
    (Piece(m.kicks_undeclared), "does not declare kicks=True"),
    (Piece(m.three_args), "takes 3 arguments; slot renew is renew\\(p, rng, i, sigma, thr\\)"),
    (Piece(m.does_not_type), "fails on the arguments of slot renew"),
])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_a_mistaken_renewal_is_refused_in_one_line(piece, msg, dtype):
    with pytest.raises(SceneError, match=msg) as e:
        probe_law("my_rule", {"renew": piece}, dtype)
    assert str(e.value).startswith("rule.my_rule: law piece 'renew'") and "\n" not in str(e.value)


def test_a_wrong_return_type_is_refused():
    with pytest.raises(SceneError, match="returns float; slot onset returns a bool"):
        probe_law("r", {"onset": Piece(m.onset_returns_float)})


def test_a_plain_python_function_is_not_a_piece():
    with pytest.raises(TypeError, match="module-level @njit"):
        Piece(m.plain_python)


@pytest.mark.parametrize("law", [
    {"onset": laws.delayed(1.0, 0.01), "offset": laws.stops_at_rate(1.0, 0.01), "relax": laws.continuous(),
     "renew": laws.redrawn(1.0, 0.1), "initial": laws.fixed(1.0).initial},
    {"renew": laws.noisy_residual(0.1)}, {"renew": laws.fixed(1.0)}, {"rate": laws.arrhenius(1.0, 0.1)},
    {**laws.threshold_crossing(), "drop": laws.drop_with_noise(0.1)},
])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_the_standard_pieces_pass_and_leave_the_run_streams_alone(law, dtype):
    probe_law("picard", law, dtype)


def test_a_rule_with_an_undeclared_threshold_write_is_refused_when_built(tmp_path):
    """Through a real rule: the renewal of a plugin that writes thresholds without declaring it."""
    from epframework.config import scene_model
    from epframework.engine import LatticeRule
    from epframework.registry import Registry
    from epframework.simulation import Simulation

    class Sloppy(LatticeRule):
        """A Picard law whose renewal writes thresholds without saying so."""

        Config = None

        def law(self, ctx):
            return {"onset": laws.delayed(1.0, ctx.numerics.dt), "offset": laws.stops_at_rate(1.0, ctx.numerics.dt),
                    "relax": laws.continuous(), "renew": Piece(m.writes_thr_undeclared, initial=laws.fixed(1.0).initial)}

    from typing import Literal

    from pydantic import Field  # noqa: F401

    from epframework.api import PluginConfig

    class SloppyConfig(PluginConfig):
        name: Literal["sloppy"] = "sloppy"

    Sloppy.Config = SloppyConfig
    reg = Registry()
    reg.load_entry_points()
    reg.add(Sloppy, source="test")
    d = {"lattice": {"shape": [8, 8]}, "kernel": {"name": "eshelby"}, "rule": {"name": "sloppy"},
         "driver": {"name": "quasistatic", "avalanches": 5}, "numerics": {"scheme": "euler"}}
    with pytest.raises(SceneError, match="rule.sloppy: law piece 'renew'.*changes_threshold=True"):
        Simulation(scene_model(reg).model_validate(d), registry=reg).run(output=str(tmp_path / "r.h5"))
    assert not (tmp_path / "r.h5").exists()
