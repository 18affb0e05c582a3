"""Declared state: plugins say which state arrays they provide and need; a scene whose parts do not
fit is refused at validation in one line naming the parts, and a plugin that does not add what it
declares is caught when the run is built."""
import pytest
from conftest import picard_scene

from epframework.config import validate_scene
from epframework.errors import PluginError, SceneError
from epframework.simulation import Simulation


def test_reset_rule_with_the_quasistatic_driver_is_refused_in_one_line():
    with pytest.raises(SceneError) as e:
        validate_scene({"lattice": {"shape": [16]}, "kernel": {"name": "gaussian_kicks"}, "rule": {"name": "reset"},
                        "driver": {"name": "quasistatic"}})
    msg = str(e.value)
    assert "\n" not in msg
    assert msg == ("driver.quasistatic: needs state 'sigma', which no other part of the scene provides "
                   "(kernel.gaussian_kicks provides nothing; rule.reset provides x)")


def test_an_observable_needing_lattice_arrays_with_walkers_is_refused():
    with pytest.raises(SceneError, match=r"^observable.mechanical_noise: needs state 'sigma', 'sigma0', 'eps'"):
        validate_scene({"lattice": {"shape": [16]}, "kernel": {"name": "gaussian_kicks"}, "rule": {"name": "reset"},
                        "driver": {"name": "extremal"}, "observables": [{"name": "mechanical_noise"}]})


def test_lattice_rules_declare_the_engine_arrays_and_their_scheme_arrays(tmp_path):
    from ep_plugins.event_driven import EventDriven
    from ep_plugins.rules import Picard

    assert set(Picard.provides) == {"sigma", "sigma0", "threshold", "eps", "active"}
    assert set(EventDriven.provides) == {"sigma", "sigma0", "threshold", "eps"}
    sim = Simulation(validate_scene(picard_scene(path=tmp_path / "a.h5", avalanches=1)))
    sim.build()
    assert set(Picard.provides) <= set(sim.state.arrays)


def test_a_plugin_that_does_not_add_what_it_declares_is_caught_at_build(tmp_path):
    from ep_plugins.rules import Picard

    class Liar(Picard):
        provides = Picard.provides + ("gamma_dot",)

    sim = Simulation(validate_scene(picard_scene(path=tmp_path / "b.h5", avalanches=1)))
    sim.rule = Liar(sim.rule.config)
    with pytest.raises(PluginError, match="rule.picard: declares it provides state 'gamma_dot'"):
        sim.build()
