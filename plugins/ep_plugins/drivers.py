"""Drivers (protocols)."""
from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, PositiveInt

from epframework.api import Driver, Load, PluginConfig, SceneError, pinned_sites

#: the largest transient strain a quasistatic scene may ask for, in units of its mean threshold (each load
#: adds at most about one threshold, usually far less; the paper-scale campaigns use 300 at most)
MAX_TRANSIENT_THRESHOLDS = 1e4


class QuasistaticConfig(PluginConfig):
    """Scene options of the ``quasistatic`` driver."""
    name: Literal["quasistatic"] = "quasistatic"
    avalanches: PositiveInt = Field(10_000, description="number of measured (steady-state) avalanches")
    transient_strain: float = Field(
        3.0, ge=0.0, description="avalanches are discarded until the loaded strain Σ Δγ reaches this (in the "
        "scene's stress units: at most 10⁴ times the mean threshold, checked when the run is built)"
    )
    transient_failures_per_site: float = Field(
        0.0, ge=0.0, description="and until the counter `failures` (kept by rules that count failures, e.g. "
        "event_driven) reaches this many per site; 0: no condition"
    )
    transient_all_yielded: bool = Field(
        False, description="and until every site has yielded at least once (plastic strain ≠ 0; the sites of "
        "lattice.pinned excepted): the plastic activity has reached the whole lattice. Rules with the state "
        "array `eps`"
    )


class Quasistatic(Driver):
    """Extremal quasistatic loading (paper appendix A.1): from a stable configuration add
    ``x_min = min_i x_i`` to every stress (``Δγ = x_min``, μ = 1) and trigger the site that reached
    its threshold. Counters: ``strain`` (loaded strain). Events are measured once ``strain`` has
    reached ``transient_strain`` and (if ``transient_failures_per_site`` > 0) the rule's counter
    ``failures`` has reached ``transient_failures_per_site × N`` and (if ``transient_all_yielded``)
    every site but the pinned ones has a non-zero plastic strain."""

    Config = QuasistaticConfig
    needs = ("sigma",)

    @classmethod
    def required_counters(cls, config):
        """The counter ``failures`` when ``transient_failures_per_site`` > 0 (the rule must keep it), else none."""
        return {"failures": "transient_failures_per_site"} if config.transient_failures_per_site > 0 else {}

    def setup(self, ctx, rule, op):
        """Refuse a thermal rule (avalanches have no clock) and note the number of sites."""
        if getattr(rule, "needs_clock", False):
            raise SceneError(f"rule.{rule.plugin_name()}: a thermal law cannot run under driver.quasistatic (avalanches "
                             "have no clock); it runs under the kinetic Monte Carlo scheme of driver: stress")
        self.n_sites = ctx.n_sites
        self.all_yielded = False
        if self.config.transient_all_yielded:
            if "eps" not in ctx.state:
                raise SceneError(f"driver.quasistatic.transient_all_yielded: needs the plastic strain (state array "
                                 f"'eps'), which rule.{rule.plugin_name()} does not keep")
            self.n_pinned = int(pinned_sites(ctx.shape, ctx.lattice.pinned).size) if ctx.lattice is not None else 0
        # the transient strain is in the stress units of the scene: against thresholds far smaller than it,
        # the transient would take about transient_strain / threshold loads, beyond any run
        if "threshold" in ctx.state and self.config.transient_strain > 0:
            t = np.abs(np.asarray(ctx.state["threshold"], dtype=np.float64))
            t = t[np.isfinite(t)]
            scale = float(t.mean()) if t.size else 0.0
            if 0.0 < scale and self.config.transient_strain > MAX_TRANSIENT_THRESHOLDS * scale:
                raise SceneError(
                    f"driver.quasistatic.transient_strain: {self.config.transient_strain:g} is "
                    f"{self.config.transient_strain / scale:.3g} times the mean threshold ({scale:.3g}); the transient "
                    f"would take at least that many loads: give the strain in the thresholds' units "
                    f"(at most {MAX_TRANSIENT_THRESHOLDS:g} thresholds)")

    def steady(self, state) -> bool:
        """Whether the transient is over: ``strain`` ≥ ``transient_strain`` and, if set, ``failures`` ≥
        ``transient_failures_per_site × N`` and every free site has yielded."""
        c = state.counters
        ok = c["strain"] >= self.config.transient_strain
        tf = self.config.transient_failures_per_site
        if tf > 0.0:
            ok = ok and c.get("failures", 0) >= tf * self.n_sites
        if ok and self.config.transient_all_yielded and not self.all_yielded:
            # a function of the state (a resumed run decides the same); once true it stays true
            eps = state["eps"]
            self.all_yielded = eps.size - int(np.count_nonzero(eps)) <= self.n_pinned
            ok = self.all_yielded
        return ok

    def load(self, state, rule) -> Load:
        """Add ``max(x_min, 0)`` to every stress (and to the counter ``strain``) and return the Load that triggers the
        weakest site."""
        steady = self.steady(state)
        x = rule.distances(state)
        k = int(np.argmin(x))
        xm = float(x[k])
        amount = max(xm, 0.0)  # an unstable start (x_min < 0) is relaxed without loading
        if amount > 0.0:
            sigma = state["sigma"]
            sigma += sigma.dtype.type(amount)
            state.counters["strain"] += amount
        return Load(amount=amount, trigger=k, steady=steady, x_min=xm)
