"""Baseline (a): a plain numpy implementation of the same model (2D/3D Picard, quasistatic), one FFT
convolution per time step — what one writes first. Same kernel G_q, same dt, rates and thresholds
as the engine's scene; its own random stream (numpy), so its trajectory differs but its statistics
do not. Used only by benchmarks/bench.py, started from a copy of the engine's steady state."""
from __future__ import annotations

import math
import time

import numpy as np


class NumpyPicard:
    def __init__(self, gq, sigma, thr, dt, tau_on=1.0, tau_off=1.0, seed=0):
        self.shape = gq.shape
        self.mult = gq[..., : gq.shape[-1] // 2 + 1]
        self.sigma = np.array(sigma, dtype=np.float64).reshape(self.shape)
        self.thr = np.broadcast_to(np.asarray(thr, dtype=np.float64), self.shape)
        self.dt = dt
        self.p_on = -math.expm1(-dt / tau_on)
        self.p_off = -math.expm1(-dt / tau_off)
        self.rng = np.random.default_rng(seed)
        self.steps = 0

    def avalanche(self):
        """Load by x_min, trigger the weakest site, integrate to stability. Returns (size, steps)."""
        s, thr, dt = self.sigma, self.thr, self.dt
        x = thr - s
        k = np.unravel_index(np.argmin(x), self.shape)
        s += max(float(x[k]), 0.0)
        active = np.zeros(self.shape, dtype=bool)
        active[k] = True
        size = 0.0
        steps = 0
        while True:
            deps = np.where(active, s * dt, 0.0)
            size += deps.sum()
            s += np.fft.irfftn(np.fft.rfftn(deps) * self.mult, s=self.shape)
            steps += 1
            u = self.rng.random(self.shape)
            unstable = s > thr
            active = np.where(active, u >= self.p_off, unstable & (u < self.p_on))
            if not active.any() and not unstable.any():
                break
        self.steps += steps
        return size, steps

    def timed(self, n):
        s0 = self.steps
        t0 = time.perf_counter()
        for _ in range(n):
            self.avalanche()
        return time.perf_counter() - t0, self.steps - s0
