"""Activation rules."""
from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field, PositiveFloat

from epframework.api import ActivationRule, Event, Load, PluginConfig, RunError

# status codes of the compiled avalanche loop
DONE, NEED_FFT, TOO_MANY_STEPS = 0, 1, 2

_compiled = None


def _kernel():
    """Compile (or load from cache) the Picard avalanche loop on first use."""
    global _compiled
    if _compiled is not None:
        return _compiled
    from numba import njit

    from epframework.engine import add_column, uniform

    @njit(cache=True)
    def picard_avalanche(sigma, thr, active, eps, deps, alist, amt, touched, tflag, greal3,
                         dt, p_on, p_off, rng, fft_threshold, max_steps, entry, ints, acc):
        """Forward-Euler avalanche of the Picard model (γ̇ = 0, τ = 1).

        Per step: every active site j relaxes δε_j = Σ_j dt (all amounts from the stresses at the
        start of the step), Σ += G ∗ δε (real-space columns here, or by FFT in the caller when more
        than ``fft_threshold`` sites are active: status NEED_FFT, re-entered with entry = 1); then the
        switching pass: an active site turns off with probability p_off, an inactive site with
        Σ_i > Σth_i turns on with probability p_on. Ends when no site is active and every Σ_i ≤ Σth_i.

        ints = [n_active, n_touched, steps]; acc = [size]. Returns a status code.
        """
        n = sigma.size
        na = ints[0]
        nt = ints[1]
        steps = ints[2]
        size = acc[0]
        skip_prop = entry == 1
        while True:
            if not skip_prop:
                for k in range(na):
                    amt[k] = sigma[alist[k]] * dt
                if na > fft_threshold:
                    for k in range(na):
                        deps[alist[k]] = amt[k]
                    ints[0] = na
                    ints[1] = nt
                    ints[2] = steps
                    acc[0] = size
                    return 1
                for k in range(na):
                    j = alist[k]
                    a = amt[k]
                    eps[j] += a
                    size += a
                    add_column(sigma, greal3, j, a)
            skip_prop = False
            steps += 1
            na = 0
            unstable = False
            for i in range(n):
                if active[i]:
                    if uniform(rng) < p_off:
                        active[i] = 0
                        if sigma[i] > thr[i]:
                            unstable = True
                    else:
                        alist[na] = i
                        na += 1
                elif sigma[i] > thr[i]:
                    unstable = True
                    if uniform(rng) < p_on:
                        active[i] = 1
                        alist[na] = i
                        na += 1
                        if tflag[i] == 0:
                            tflag[i] = 1
                            touched[nt] = i
                            nt += 1
            if na == 0 and not unstable:
                status = 0
                break
            if steps >= max_steps:
                status = 2
                break
        ints[0] = na
        ints[1] = nt
        ints[2] = steps
        acc[0] = size
        return status

    _compiled = picard_avalanche
    return _compiled


class PicardConfig(PluginConfig):
    name: Literal["picard"] = "picard"
    tau_on: PositiveFloat = Field(1.0, description="an unstable inactive site activates at rate 1/τon")
    tau_off: PositiveFloat = Field(1.0, description="an active site deactivates at rate 1/τoff")
    sigma_th: PositiveFloat = Field(1.0, description="local threshold Σth (the same on every site)")


class Picard(ActivationRule):
    """Picard's activation rule (paper eq. A4) with the quasistatic avalanche loop compiled by numba.

    State arrays: ``sigma`` (stress), ``sigma0`` (initial stress), ``threshold``, ``active``
    (uint8) and ``eps`` (plastic strain, so ``Σ = Σ(0) + γ + G ∗ ε``). Switches in a step of length dt
    happen with probability ``1 − exp(−dt/τ)``. Works on any lattice operator with ``greal3`` and
    ``apply_fft`` (the engine's :class:`~epframework.engine.Propagator`).
    """

    Config = PicardConfig

    def setup(self, ctx, op):
        from epframework.engine import Propagator, initial_stress

        if not isinstance(op, Propagator):
            raise RunError(f"rule.picard needs a lattice kernel (a FourierKernel), got {type(op).__name__}")
        n, dt, dtype = ctx.n_sites, ctx.numerics.dt, ctx.dtype
        lat = ctx.lattice
        s0 = initial_stress(lat.initial_stress, lat.initial_std, op, n, ctx.streams.numpy("initial"), dtype)
        st = ctx.state
        st.add("sigma0", s0.copy())
        st.add("sigma", s0)
        st.add("threshold", np.full(n, self.config.sigma_th, dtype=dtype))
        st.add("active", np.zeros(n, dtype=np.uint8))
        st.add("eps", np.zeros(n, dtype=np.float64 if dtype == np.float64 else dtype))
        self.p_on = -math.expm1(-dt / self.config.tau_on)
        self.p_off = -math.expm1(-dt / self.config.tau_off)
        self.dt = dt
        self.rng = ctx.streams.compiled("rule")
        thr = ctx.numerics.fft_threshold
        self.fft_threshold = op.auto_fft_threshold() if thr == "auto" else int(thr)
        self.max_steps = ctx.numerics.max_steps
        # work buffers (all zero / irrelevant between avalanches, so not part of the state)
        self._deps = np.zeros(n, dtype=dtype)
        self._alist = np.zeros(n, dtype=np.int64)
        self._amt = np.zeros(n, dtype=dtype)
        self._touched = np.zeros(n, dtype=np.int64)
        self._tflag = np.zeros(n, dtype=np.uint8)
        self._ints = np.zeros(3, dtype=np.int64)
        self._acc = np.zeros(1, dtype=np.float64)
        self._kern = _kernel()

    def relax(self, state, op, load: Load) -> Event:
        sigma, eps, active = state["sigma"], state["eps"], state["active"]
        k = load.trigger
        ints, acc, alist = self._ints, self._acc, self._alist
        active[k] = 1  # the weakest site is activated at once, no stochastic delay
        alist[0] = k
        self._touched[0] = k
        self._tflag[k] = 1
        ints[:] = (1, 1, 0)
        acc[0] = 0.0
        entry = 0
        while True:
            status = self._kern(sigma, state["threshold"], active, eps, self._deps, alist, self._amt,
                                self._touched, self._tflag, op.greal3, self.dt, self.p_on, self.p_off,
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
        nt = int(ints[1])
        self._tflag[self._touched[:nt]] = 0
        steps = int(ints[2])
        if status == TOO_MANY_STEPS:
            raise RunError(
                f"avalanche {int(state.counters['avalanches'])} did not stop within numerics.max_steps = "
                f"{self.max_steps} steps ({int(ints[0])} sites still active); with κ = 0 stress is conserved "
                "and avalanches need not end — raise numerics.max_steps or use κ > 0"
            )
        size = float(acc[0])
        if not math.isfinite(size):
            raise RunError(f"avalanche {int(state.counters['avalanches'])}: non-finite stress (avalanche size {size})")
        return Event(size=size, steps=steps, duration=steps * self.dt, n_sites=nt)
