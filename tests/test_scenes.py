"""Every scene in configs/ validates; bad scenes give one line naming the field."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import picard_scene

from epframework.config import load_scene, validate_scene
from epframework.errors import SceneError

CONFIGS = sorted(p for p in (Path(__file__).parent.parent / "configs").glob("**/*.yaml") if "sweeps" not in p.parts)
SWEEPS = sorted((Path(__file__).parent.parent / "configs" / "sweeps").glob("*.yaml"))


def test_there_are_configs():
    assert any(p.name == "picard2d.yaml" for p in CONFIGS)


@pytest.mark.parametrize("path", CONFIGS, ids=[p.name for p in CONFIGS])
def test_config_validates(path):
    scene = load_scene(path)
    assert scene.lattice.shape


@pytest.mark.parametrize("path", SWEEPS, ids=[p.name for p in SWEEPS])
def test_sweep_validates(path):
    from epframework.sweep import plan

    sweep, runs = plan(path)
    assert len(runs) >= 2 and all(r["scene"].lattice.shape for r in runs)


def test_picard_scene_has_the_documented_keys():
    scene = load_scene(Path(__file__).parent.parent / "configs" / "picard2d.yaml")
    for key in ("lattice.shape", "numerics.dt", "driver.avalanches", "driver.transient_strain", "seed", "output.path"):
        scene.dotted(key)


@pytest.mark.parametrize(
    "key,value,expect",
    [
        ("kernel", {"name": "nonesuch"}, "kernel.name: unknown kernel plugin 'nonesuch'; available: eshelby"),
        ("numerics", {"dt": -0.1}, "numerics.dt: Input should be greater than 0"),
        ("driver", {"name": "quasistatic", "avalanches": "many"}, "driver.quasistatic.avalanches: Input should be a valid integer"),
        ("lattice", {"shape": [8, 8], "colour": "red"}, "lattice.colour: Extra inputs are not permitted"),
        ("kernel", {"name": "eshelby", "kappa": -1}, "kernel.eshelby.kappa: Input should be greater than or equal to 0"),
        ("observables", [{"name": "xmin", "foo": 1}], "observables[0].xmin.foo: Extra inputs are not permitted"),
        ("rule", {"tau_on": 1}, "rule.name: missing"),
    ],
)
def test_bad_scene_messages(key, value, expect):
    data = picard_scene()
    data[key] = value
    with pytest.raises(SceneError) as e:
        validate_scene(data)
    msg = str(e.value)
    assert msg.startswith(expect), msg
    assert "\n" not in msg


def test_override_parsing(tmp_path):
    p = tmp_path / "s.yaml"
    import yaml

    p.write_text(yaml.safe_dump(picard_scene()))
    # a list index in the key (a second instance of an observable needs its own label since labels exist)
    s = load_scene(p, ["lattice.shape=[32,8]", "numerics.dt=0.02", "seed=5", "observables.0.name=stress",
                       "observables.0.label=stress_first"])
    assert s.lattice.shape == [32, 8] and s.numerics.dt == 0.02 and s.seed == 5
    assert s.observables[0].name == "stress" and s.observables[0].label == "stress_first"
    with pytest.raises(SceneError, match="expected dotted.key=VALUE"):
        load_scene(p, ["seed"])


def test_malformed_yaml(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("lattice: {shape: [8, 8]\nkernel: : :\n")
    with pytest.raises(SceneError, match="malformed YAML"):
        load_scene(p)


@pytest.mark.slow
def test_cli_error_is_one_line_without_traceback(tmp_path):
    cfg = Path(__file__).parent.parent / "configs" / "picard2d.yaml"
    r = subprocess.run([sys.executable, "-m", "epframework.cli", "run", str(cfg), "--set", "numerics.dt=-1",
                        "-o", str(tmp_path / "x.h5")], capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip() == "error: numerics.dt: Input should be greater than 0"
    assert "Traceback" not in r.stderr


@pytest.mark.slow
def test_config_reference_is_current():
    root = Path(__file__).parent.parent
    r = subprocess.run([sys.executable, str(root / "tools" / "gen_config_reference.py"), "--check"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("sigma_th", [1e-300, 1e-30, 1e-5])
@pytest.mark.slow
def test_a_transient_of_absurdly_many_thresholds_is_refused_in_one_line(tmp_path, sigma_th):
    """transient_strain is in the scene's stress units: 1 against thresholds of 1e-300 would need ~1e300 loads
    (the run went on for ever); refused before any file is written. A thousand thresholds still runs."""
    from epframework.simulation import Simulation

    d = picard_scene(shape=(8, 8), avalanches=20, transient=1.0, path=tmp_path / "r.h5")
    d["rule"]["sigma_th"] = sigma_th
    with pytest.raises(SceneError, match="transient_strain: 1 is .* times the mean threshold") as e:
        Simulation(validate_scene(d)).run()
    assert "\n" not in str(e.value) and not (tmp_path / "r.h5").exists()
    d["rule"]["sigma_th"] = 1e-3
    d["driver"]["transient_strain"] = 1e-3 * 1000
    Simulation(validate_scene(d)).run()
    assert (tmp_path / "r.h5").exists()


@pytest.mark.parametrize("pinned", [0, 3])
@pytest.mark.slow
def test_transient_all_yielded_measures_only_once_every_free_site_has_yielded(tmp_path, pinned):
    """With transient_all_yielded (and no transient strain) the first measured load comes right after the
    first stable state in which every free site has a non-zero plastic strain; a resumed decision is the
    same because it is read from the state."""
    from epframework.simulation import Simulation

    d = picard_scene(shape=(12, 12), avalanches=30, transient=0.0, path=tmp_path / "r.h5")
    d["driver"]["transient_all_yielded"] = True
    d["lattice"]["pinned"] = pinned
    rec = []

    def progress(sim):
        eps = sim.state["eps"]
        rec.append((int(sim.state.counters["measured"]), eps.size - int(np.count_nonzero(eps))))

    Simulation(validate_scene(d)).run(progress=progress)
    first = next(k for k, (m, _) in enumerate(rec) if m > 0)
    assert first > 10  # a cold start: many loads before the plastic strain covers the lattice
    assert rec[first - 1][1] <= pinned and all(z > pinned for _, z in rec[: first - 1])
    assert rec[-1][0] == 30


def test_transient_all_yielded_needs_a_plastic_strain():
    """Every rule shipped keeps ``eps``; a rule that does not (an external one) is refused when the driver is set up."""
    from types import SimpleNamespace

    from ep_plugins.drivers import Quasistatic, QuasistaticConfig
    from epframework.state import State

    st = State()
    st.add("sigma", np.zeros(16))
    ctx = SimpleNamespace(state=st, n_sites=16, shape=(4, 4), lattice=None)
    rule = SimpleNamespace(plugin_name=lambda: "no_eps", needs_clock=False)
    drv = Quasistatic(QuasistaticConfig(transient_all_yielded=True))
    with pytest.raises(SceneError, match="transient_all_yielded: needs the plastic strain .* rule.no_eps"):
        drv.setup(ctx, rule, None)
