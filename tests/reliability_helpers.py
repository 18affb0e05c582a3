"""Shared helpers of the reliability tests: small scenes, dataset comparison, test-only plugins."""
from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Literal

import h5py
import numpy as np
from conftest import picard_scene

ROOT = Path(__file__).parent.parent


def small_scene(path, shape=(16, 16), avalanches=300, every=25, flush_every=7, **kw) -> dict:
    d = picard_scene(shape=shape, avalanches=avalanches, transient=1.0, path=path, **kw)
    d["output"].update(flush_every=flush_every, checkpoint_every_avalanches=every, checkpoint_every_s=0)
    return d


def datasets(path) -> dict[str, tuple[str, tuple, bytes]]:
    """Every dataset of a run file (observables and checkpoint), as dtype, shape and raw bytes."""
    out: dict[str, tuple[str, tuple, bytes]] = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                a = np.asarray(obj[()])
                out[name] = (a.dtype.str, a.shape, a.tobytes())
        f.visititems(visit)
    return out


def assert_identical(path, ref) -> None:
    a, b = datasets(path), ref if isinstance(ref, dict) else datasets(ref)
    assert sorted(a) == sorted(b), (sorted(set(a) ^ set(b)))
    diff = [k for k in a if a[k] != b[k]]
    assert not diff, f"datasets differ: {diff}"
    assert any(k.startswith("observables/") for k in a) and any(k.startswith("checkpoint/state/") for k in a)


def no_nonfinite(path) -> bool:
    with h5py.File(path, "r") as f:
        bad = []

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and obj.dtype.kind == "f" and not np.all(np.isfinite(obj[()])):
                bad.append(name)
        f.visititems(visit)
    return not bad


def checkpoint_avalanches(path) -> int:
    with h5py.File(path, "r") as f:
        return int(f["checkpoint"].attrs["avalanches"])


def scratch_files(path) -> list[str]:
    p = Path(path)
    return sorted(x.name for x in p.parent.iterdir() if x.name.startswith(f".{p.name}."))


def cli_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), str(ROOT / "plugins"), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env["EPFRAMEWORK_DISABLE_PLUGIN_AUTOLOAD"] = "1"
    return env


def ep_cmd(*args) -> list[str]:
    return [sys.executable, "-m", "epframework.cli", *map(str, args)]


# --------------------------------------------------------------------------- test-only plugins
def make_registry():
    """The built-ins plus a third-party-style kernel with a positive mode and a driver that poisons
    the stress at a chosen avalanche, registered directly in a Registry."""
    from pydantic import Field

    from ep_plugins.drivers import Quasistatic, QuasistaticConfig
    from epframework.api import FourierKernel, PluginConfig
    from epframework.registry import Registry

    class UnstableConfig(PluginConfig):
        name: Literal["unstable_test"] = "unstable_test"

    class Unstable(FourierKernel):
        """G_q = −1 except one mode pair at +0.5 (grows exponentially)."""

        Config = UnstableConfig

        def fourier(self, shape, rng):
            g = -np.ones(shape)
            g[(1,) + (0,) * (len(shape) - 1)] = 0.5
            g[(shape[0] - 1,) + (0,) * (len(shape) - 1)] = 0.5
            g.flat[0] = -1.0
            return g

    class PoisonConfig(QuasistaticConfig):
        name: Literal["poison_test"] = "poison_test"
        at: int = Field(40, description="avalanche at which the stress of site 3 is poisoned")
        value: float = Field(float("nan"), allow_inf_nan=True)

    class Poison(Quasistatic):
        """Quasistatic driving that sets sigma[3] = value before loading avalanche ``at``."""

        Config = PoisonConfig

        def load(self, state, rule):
            if int(state.counters["avalanches"]) == self.config.at:
                state["sigma"][3] = self.config.value
            return super().load(state, rule)

    reg = Registry()
    reg.load_entry_points(autoload=False)
    reg.add(Unstable, source="tests")
    reg.add(Poison, source="tests")
    return reg


def forked_run(scene, path, registry=None) -> int:
    """Start ``Simulation(scene).run`` writing ``path`` in a forked child (for SIGKILL tests) and return its
    pid; the child leaves with status 0, or 3 when the run raised, without pytest's cleanup."""
    from epframework.simulation import Simulation

    pid = os.fork()
    if pid == 0:
        code = 0
        try:
            Simulation(scene, registry=registry).run(output=str(path), force=True)
        except BaseException:
            code = 3
        os._exit(code)
    return pid

