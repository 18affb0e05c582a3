"""The ``picard`` and ``event_driven`` rules as they were before the lattice engine (whole compiled
loops per rule, scalar Picard threshold), frozen for the bit-identity tests and the benchmarks.

Swap one into a built Simulation before it runs: ``sim.rule = FrozenPicard(sim.rule.config)``.
"""
from __future__ import annotations

import math

import frozen_event_loop
import frozen_picard_loop
import numpy as np

from epframework.api import ActivationRule, Event, RunError
from epframework.engine import initial_stress
from epframework.engine.lattice import LatticeRule, resolve_fft_threshold

NEED_FFT, TOO_MANY_STEPS = 1, 2


class FrozenPicard(ActivationRule):
    """The old Picard rule (``loop`` may be replaced, e.g. by the foundation's reference loop)."""

    loop = staticmethod(frozen_picard_loop.picard_avalanche)
    resync = LatticeRule.resync

    def setup(self, ctx, op):
        n, dt, dtype = ctx.n_sites, ctx.numerics.dt, ctx.dtype
        lat = ctx.lattice
        s0 = initial_stress(lat.initial_stress, lat.initial_std, op, n, ctx.streams.numpy("initial"), dtype)
        st = ctx.state
        st.add("sigma0", s0.copy())
        st.add("sigma", s0)
        st.add("threshold", np.full(n, self.config.sigma_th, dtype=dtype))
        self._thr = np.dtype(dtype).type(self.config.sigma_th)
        st.add("active", np.zeros(n, dtype=np.uint8))
        st.add("eps", np.zeros(n, dtype=np.float64))
        self.p_on = -math.expm1(-dt / self.config.tau_on)
        self.p_off = -math.expm1(-dt / self.config.tau_off)
        self.dt = dt
        self.rng = ctx.streams.compiled("rule")
        self.fft_threshold = resolve_fft_threshold(ctx, op)
        self.max_steps = ctx.numerics.max_steps
        self._deps = np.zeros(n, dtype=dtype)
        self._alist = np.zeros(n, dtype=np.int64)
        self._aold = np.zeros(n, dtype=np.int64)
        self._cand = np.zeros(n, dtype=np.int64)
        self._amt = np.zeros(n, dtype=dtype)
        self._touched = np.zeros(n, dtype=np.int64)
        self._tflag = np.zeros(n, dtype=np.uint8)
        self._ints = np.zeros(6, dtype=np.int64)
        self._acc = np.zeros(1, dtype=np.float64)
        self.columns = 0
        self.fft_steps = 0

    def relax(self, state, op, load):
        sigma, eps, active = state["sigma"], state["eps"], state["active"]
        k = load.trigger
        ints, acc, alist = self._ints, self._acc, self._alist
        active[k] = 1
        alist[0] = k
        self._touched[0] = k
        self._tflag[k] = 1
        ints[:] = (1, 1, 0, 0, 0, 0)
        acc[0] = 0.0
        entry = 0
        while True:
            status = self.loop(sigma, self._thr, active, eps, self._deps, alist, self._aold, self._amt,
                               self._cand, self._touched, self._tflag, op.greal3, self.dt, self.p_on, self.p_off,
                               self.rng, self.fft_threshold, self.max_steps, entry, ints, acc)
            if status != NEED_FFT:
                break
            sites = alist[: ints[0]]
            op.apply_fft(sigma, self._deps)
            amounts = self._deps[sites]
            eps[sites] += amounts
            acc[0] += float(amounts.sum(dtype=np.float64))
            self._deps[sites] = 0.0
            entry = 1
        self.columns += int(ints[4])
        self.fft_steps += int(ints[5])
        nt = int(ints[1])
        self._tflag[self._touched[:nt]] = 0
        if status == TOO_MANY_STEPS:
            raise RunError("too many steps")
        steps = int(ints[2])
        return Event(size=float(acc[0]), steps=steps, duration=steps * self.dt, n_sites=nt)


class FrozenEventDriven(ActivationRule):
    """The old event_driven rule."""

    resync = LatticeRule.resync

    def setup(self, ctx, op):
        n, dtype = ctx.n_sites, ctx.dtype
        cfg = self.config
        lat = ctx.lattice
        s0 = initial_stress(lat.initial_stress, lat.initial_std, op, n, ctx.streams.numpy("initial"), dtype)
        st = ctx.state
        st.add("sigma0", s0.copy())
        st.add("sigma", s0)
        thr = ctx.streams.numpy("thresholds").normal(cfg.threshold_mean, cfg.threshold_std, size=n)
        bad = thr <= 0.0
        rng = ctx.streams.numpy("thresholds")
        while bad.any():
            thr[bad] = rng.normal(cfg.threshold_mean, cfg.threshold_std, size=int(bad.sum()))
            bad = thr <= 0.0
        st.add("threshold", thr.astype(dtype))
        st.add("eps", np.zeros(n, dtype=np.float64))
        st.counters["failures"] = 0
        self.rng = ctx.streams.compiled("rule")
        self.order = {"random": 0, "extremal": 1, "synchronous": 2}[cfg.order]
        self.max_steps = ctx.numerics.max_steps
        self._cand = np.zeros(n, dtype=np.int64)
        self._amt = np.zeros(n, dtype=dtype)
        self._touched = np.zeros(n, dtype=np.int64)
        self._tflag = np.zeros(n, dtype=np.uint8)
        self._ints = np.zeros(3, dtype=np.int64)
        self._acc = np.zeros(1, dtype=np.float64)

    def relax(self, state, op, load):
        cfg = self.config
        ints, acc = self._ints, self._acc
        status = frozen_event_loop.event_avalanche(
            state["sigma"], state["threshold"], state["eps"], op.greal3, self._cand, self._amt, self._touched,
            self._tflag, self.rng, self.order, int(load.trigger), cfg.noise_std, cfg.threshold_mean,
            cfg.threshold_std, self.max_steps, ints, acc)
        failures, nt, steps = int(ints[0]), int(ints[1]), int(ints[2])
        frozen_event_loop.clear_flags(self._tflag, self._touched, nt)
        state.counters["failures"] += failures
        if status != 0:
            raise RunError("too many steps")
        return Event(size=float(failures), steps=steps, duration=float(steps), n_sites=nt,
                     extra={"plastic_strain": float(acc[0])})
