import os

import pytest

# reproducible plugin set: only the built-ins (tests that need third-party plugins register them)
os.environ.setdefault("EPFRAMEWORK_DISABLE_PLUGIN_AUTOLOAD", "1")

from epframework.config import validate_scene  # noqa: E402


def picard_scene(shape=(16, 16), avalanches=500, transient=1.0, seed=1, dt=0.05, kernel=None, observables=None,
                 path="run.h5", **numerics):
    return {
        "lattice": {"shape": list(shape)},
        "kernel": kernel or {"name": "eshelby", "kappa": 1.0},
        "rule": {"name": "picard"},
        "driver": {"name": "quasistatic", "avalanches": avalanches, "transient_strain": transient},
        "observables": observables
        if observables is not None
        else [{"name": "xmin"}, {"name": "distance_histogram"}, {"name": "avalanches"}, {"name": "stress"}],
        "numerics": {"dt": dt, **numerics},
        "output": {"path": str(path)},
        "seed": seed,
    }


@pytest.fixture
def make_scene(tmp_path):
    def make(**kw):
        kw.setdefault("path", tmp_path / f"run_{kw.get('seed', 1)}.h5")
        return validate_scene(picard_scene(**kw))

    return make
