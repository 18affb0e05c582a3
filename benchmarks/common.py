"""Shared helpers of the benchmarks: build the Picard scene, drive it by hand, reach a steady state."""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

os.environ.setdefault("EPFRAMEWORK_DISABLE_PLUGIN_AUTOLOAD", "1")
ROOT = Path(__file__).resolve().parent.parent
for p in (str(ROOT / "plugins"), str(ROOT)):  # run the checkout's code, not an installed copy
    if p not in sys.path:
        sys.path.insert(0, p)

import numpy as np  # noqa: E402

from epframework.config import validate_scene  # noqa: E402
from epframework.simulation import Simulation  # noqa: E402


def scene(shape, dt=0.05, dtype="float64", fft_threshold="auto", seed=1, kappa=1.0, scheme="euler", **numerics):
    return validate_scene({
        "lattice": {"shape": list(shape)},
        "kernel": {"name": "eshelby", "kappa": kappa},
        "rule": {"name": "picard"},
        "driver": {"name": "quasistatic", "avalanches": 1, "transient_strain": 0.0},
        "observables": [],
        "numerics": {"dt": dt, "dtype": dtype, "fft_threshold": fft_threshold, "scheme": scheme, **numerics},
        "output": {"path": "unused.h5"},
        "seed": seed,
    })


class Driven:
    """A built Simulation driven avalanche by avalanche (load + relax, the engine's work only)."""

    def __init__(self, sc):
        self.sim = Simulation(sc)
        self.sim.build()
        self.state = self.sim.state
        self.c = self.state.counters

    def step(self):
        sim = self.sim
        load = sim.driver.load(self.state, sim.rule)
        ev = sim.rule.relax(self.state, sim.op, load)
        self.c["avalanches"] += 1
        self.c["steps"] += ev.steps
        return load, ev

    def to_strain(self, strain: float, max_s: float = float("inf")) -> float:
        t0 = time.perf_counter()
        while self.c["strain"] < strain and time.perf_counter() - t0 < max_s:
            self.step()
        return time.perf_counter() - t0

    def timed(self, n: int):
        """Run n avalanches; (seconds, steps, columns, fft steps)."""
        r = self.sim.rule
        s0, c0, f0 = self.c["steps"], r.columns, r.fft_steps
        t0 = time.perf_counter()
        for _ in range(n):
            self.step()
        return time.perf_counter() - t0, self.c["steps"] - s0, r.columns - c0, r.fft_steps - f0


def fit_power(x, y):
    """Exponent and prefactor of y = a x^b (least squares in log–log)."""
    b, la = np.polyfit(np.log(x), np.log(y), 1)
    return float(b), float(np.exp(la))
