"""The worked plugins of docs/plugins.md work as documented."""
import sys
from pathlib import Path

import numpy as np

from epframework.registry import Registry
from epframework.simulation import Simulation

sys.path.insert(0, str(Path(__file__).parent.parent / "docs" / "examples"))
import example_plugins  # noqa: E402


def test_example_plugins_run(tmp_path):
    reg = Registry()
    reg.load_entry_points(autoload=False)
    reg.register_module(example_plugins, source="docs example")
    scene = reg.scene_model().model_validate({
        "lattice": {"shape": [16, 16], "initial_stress": "zero"},
        "kernel": {"name": "screened_eshelby", "screening": 0.05},
        "rule": {"name": "instant_reset"},
        "driver": {"name": "overload", "avalanches": 200},
        "observables": [{"name": "largest"}, {"name": "xmin"}, {"name": "avalanches"}],
        "output": {"path": str(tmp_path / "ex.h5")},
    })
    sim = Simulation(scene, registry=reg)
    sim.run()
    st = sim.state
    assert st.counters["measured"] == 200
    assert np.all(st["sigma"] < st["threshold"])
    from epframework.report import summarize_run  # uses the global registry: largest unknown there

    info = summarize_run(str(tmp_path / "ex.h5"))
    assert info["observables"]["avalanches"]["count"] == 200
    assert "not installed" in info["observables"]["largest"]["note"]
