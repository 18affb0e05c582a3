"""One run of one scene."""
from __future__ import annotations

import logging
import sys
import time
from typing import Any, Callable

import numpy as np

from . import __version__
from .errors import RunError
from .registry import Registry, get_registry
from .state import Context, State, Streams

log = logging.getLogger("epframework")


class Simulation:
    """Builds the plugins a scene names, and runs them in a fixed order.

    Build (once)::

        op = kernel.operator(ctx)          # e.g. G_q → real-space kernel; FFT plans only on first use
        rule.setup(ctx, op)                # allocates the rule's state arrays
        driver.setup(ctx, rule, op)
        obs.start(ctx, recorder)           # for every observable, in scene order

    Run::

        while not driver.finished(state):
            load = driver.load(state, rule)              # e.g. add x_min, trigger the weakest site
            obs.after_load(state, load)                  # observables see the loaded state
            event = rule.relax(state, op, load)          # the avalanche, to its end
            counters: avalanches += 1, steps += event.steps, measured += load.steady
            every numerics.recompute_every avalanches: rule.resync(state, op)   # exact Σ, drift recorded
            obs.after_avalanche(state, load, event)      # observables see the stable state
            every output.flush_every events: recorders flush to HDF5
        rule.resync(state, op, apply=False)               # drift since the last recomputation, recorded
        obs.finish(state); numerics and timing written; file closed

    Observables with ``steady_only = True`` (the default) are called only for measured events.
    """

    def __init__(self, scene: Any, registry: Registry | None = None):
        self.registry = registry or get_registry()
        self.scene = scene
        self.state = State()
        self.streams = Streams(scene.seed)
        self.kernel = self.registry.build("kernel", scene.kernel)
        self.rule = self.registry.build("rule", scene.rule)
        self.driver = self.registry.build("driver", scene.driver)
        self.observables = [self.registry.build("observable", c) for c in scene.observables]
        self.ctx = Context(
            shape=tuple(scene.lattice.shape),
            dtype=np.dtype(scene.numerics.dtype),
            numerics=scene.numerics,
            streams=self.streams,
            state=self.state,
            scene=scene,
            lattice=scene.lattice,
        )
        self.op = None
        self.wall_s = 0.0
        self.drift_max = 0.0  # largest stress drift found by the exact recomputations
        self.resync_s = 0.0

    # ------------------------------------------------------------------ metadata
    def versions(self) -> dict[str, Any]:
        used = [("kernel", self.scene.kernel.name), ("rule", self.scene.rule.name), ("driver", self.scene.driver.name)]
        used += [("observable", c.name) for c in self.scene.observables]
        plugins = {}
        for fam, name in used:
            info = self.registry.info(fam, name)
            plugins[f"{fam}.{name}"] = {"distribution": info.distribution, "version": info.version,
                                         "class": f"{info.cls.__module__}.{info.cls.__qualname__}"}
        import h5py
        import numba
        import pydantic

        return {"epframework": __version__, "python": sys.version.split()[0], "numpy": np.__version__,
                "numba": numba.__version__, "h5py": h5py.__version__, "pydantic": pydantic.__version__,
                "plugins": plugins}

    # ------------------------------------------------------------------ build
    def build(self) -> None:
        ctx = self.ctx
        self.op = self.kernel.operator(ctx)
        ctx.op = self.op
        ctx.rule = self.rule
        self.rule.setup(ctx, self.op)
        self.driver.setup(ctx, self.rule, self.op)

    # ------------------------------------------------------------------ run
    def run(self, output: str | None = None, force: bool = False, progress: Callable | None = None) -> str:
        """Run to the end; write the HDF5 file; return its path."""
        from .storage import RunWriter

        path = output or self.scene.output.path
        writer = RunWriter(path, self.scene.to_json(), self.versions(), self.scene.seed, force=force)
        self._numerics = writer.numerics()
        t0 = time.perf_counter()
        try:
            self.build()
            for obs, cfg in zip(self.observables, self.scene.observables):
                obs.start(self.ctx, writer.recorder(cfg.name, cfg.name, cfg.model_dump_json()))
            self._loop(writer, progress)
            self._resync(apply=False)
            for obs in self.observables:
                obs.finish(self.state)
        finally:
            self.wall_s = time.perf_counter() - t0
            c = self.state.counters
            try:
                if self.op is not None:
                    self._write_numerics()
                writer.set_timing(wall_s=self.wall_s, steps=int(c["steps"]), avalanches=int(c["avalanches"]),
                                  measured=int(c["measured"]), strain=float(c["strain"]))
                writer.close()
            except Exception:  # never mask the error that stopped the run
                if sys.exc_info()[0] is None:
                    raise
        return str(path)

    def _resync(self, apply: bool = True) -> None:
        t0 = time.perf_counter()
        drift = self.rule.resync(self.state, self.op, apply=apply)
        self.resync_s += time.perf_counter() - t0
        if drift is None:
            return
        if not np.isfinite(drift):
            raise RunError(f"avalanche {int(self.state.counters['avalanches'])}: non-finite stress (drift {drift})")
        self.drift_max = max(self.drift_max, drift)
        self._numerics.append("resync_avalanche", int(self.state.counters["avalanches"]), np.int64)
        self._numerics.append("resync_drift", drift)

    def _write_numerics(self) -> None:
        g = self._numerics.group
        num = self.scene.numerics
        g.attrs["dtype"] = num.dtype
        g.attrs["recompute_every"] = num.recompute_every
        g.attrs["drift_max"] = self.drift_max
        g.attrs["resync_s"] = self.resync_s
        g.attrs["fft_calls"] = int(getattr(self.op, "fft_calls", 0))
        for k, v in self.rule.stats().items():
            g.attrs[k] = v

    def _loop(self, writer, progress) -> None:
        st, rule, op, driver = self.state, self.rule, self.op, self.driver
        obs_all = self.observables
        obs_always = [o for o in obs_all if not o.steady_only]
        c = st.counters
        flush_every = self.scene.output.flush_every
        since_flush = 0
        every = self.scene.numerics.recompute_every
        while not driver.finished(st):
            load = driver.load(st, rule)
            if not np.isfinite(load.amount):
                raise RunError(f"avalanche {int(c['avalanches'])}: non-finite stress before loading")
            targets = obs_all if load.steady else obs_always
            for o in targets:
                o.after_load(st, load)
            event = rule.relax(st, op, load)
            c["avalanches"] += 1
            c["steps"] += event.steps
            if load.steady:
                c["measured"] += 1
            if every and c["avalanches"] % every == 0:
                self._resync()
            for o in targets:
                o.after_avalanche(st, load, event)
            since_flush += 1
            if since_flush >= flush_every:
                writer.flush()
                since_flush = 0
            if progress is not None:
                progress(self)


def run_scene(scene: Any, output: str | None = None, force: bool = False, progress: Callable | None = None) -> str:
    return Simulation(scene).run(output=output, force=force, progress=progress)

