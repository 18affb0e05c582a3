"""Drivers (protocols)."""
from __future__ import annotations

from typing import Literal, Optional

import numpy as np
from pydantic import Field, PositiveFloat, PositiveInt, model_serializer

from epframework.api import Driver, Load, PluginConfig, RunError, SceneError, pinned_sites

#: the largest transient strain a quasistatic scene may ask for, in units of its mean threshold (each load
#: adds at most about one threshold, usually far less; the paper-scale campaigns use 300 at most)
MAX_TRANSIENT_THRESHOLDS = 1e4


class PrepareConfig(PluginConfig):
    """``driver.quasistatic.prepare``: a quench from a flowing state before the quasistatic protocol
    (:mod:`ep_plugins.prepare`; docs/physics.md, Preparation by a quench from flow)."""
    name: Literal["flow"] = "flow"
    rate: PositiveFloat = Field(0.1, description="strain rate γ̇ of the flow (units of σ_th/τ): fast enough that the "
                                "flow is homogeneous (no bands), slow enough that sites relax between yields")
    strain: PositiveFloat = Field(5.0, le=1e3, description="loaded strain of the flow; at γ̇ = 0.1 every site has "
                                  "yielded after 3.75-5.25 at L = 64-1024 (growing like log L)")
    sample_strain: PositiveFloat = Field(0.25, description="strain per segment of the flow (its duration "
                                         "sample_strain/rate also sets the relaxation segments' length)")
    dt: PositiveFloat = Field(0.01, le=0.1, description="forward-Euler step of the flow and relaxation (whatever "
                              "numerics.scheme the avalanches use)")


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
    prepare: Optional[PrepareConfig] = Field(
        None, description="a preparation run before the quasistatic protocol: {name: flow, rate, strain}, a quench "
        "from a flow at a finite strain rate (homogeneous, so every site yields within a strain that does not grow "
        "with L), relaxed at zero rate; transient_strain then counts from its end. None: a cold start"
    )

    @model_serializer(mode="wrap")
    def _without_unset_prepare(self, handler):
        """Leave ``prepare: None`` out of the stored scene, so scenes without a preparation are stored as before."""
        d = handler(self)
        if isinstance(d, dict) and d.get("prepare", 0) is None:
            del d["prepare"]
        return d


class Quasistatic(Driver):
    """Extremal quasistatic loading (paper appendix A.1): from a stable configuration add
    ``x_min = min_i x_i`` to every stress (``Δγ = x_min``, μ = 1) and trigger the site that reached
    its threshold. Counters: ``strain`` (loaded strain). Events are measured once ``strain`` has
    reached ``transient_strain`` and (if ``transient_failures_per_site`` > 0) the rule's counter
    ``failures`` has reached ``transient_failures_per_site × N`` and (if ``transient_all_yielded``)
    every site but the pinned ones has a non-zero plastic strain."""

    Config = QuasistaticConfig
    needs = ("sigma",)
    prep = None
    reads_stress = False  # the weakest site through the rule, a uniform addition to σ (the preparation settles)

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
        if self.config.prepare is not None:
            from .prepare import FlowPreparation

            self.prep = FlowPreparation(rule, ctx, self.config.prepare.dt)
            rule.timed = self.prep  # the rule runs the preparation's segments with it
            c = ctx.state.counters
            c.setdefault("prepare_phase", 0)  # 0 flow, 1 relaxation, 2 done (checkpointed with the counters)
            c.setdefault("prepare_segments", 0)
            c.setdefault("prepare_strain", 0.0)  # the loaded strain at the end of the preparation
            c.setdefault("steady_strain", -1.0)  # the loaded strain at the first measured avalanche
            ctx.state.add("eps_prepared", np.zeros(ctx.n_sites, dtype=np.float64), units="σ_th",
                          description="plastic strain at the end of the preparation (driver.quasistatic.prepare)")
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
        if self.prep is not None and c["prepare_phase"] != 2:
            return False
        ok = c["strain"] - c.get("prepare_strain", 0.0) >= self.config.transient_strain
        tf = self.config.transient_failures_per_site
        if tf > 0.0:
            ok = ok and c.get("failures", 0) >= tf * self.n_sites
        if ok and self.config.transient_all_yielded and not self.all_yielded:
            # a function of the state (a resumed run decides the same); once true it stays true
            self.all_yielded = self._unyielded(state) <= 0
            ok = self.all_yielded
        if ok and self.prep is not None and c["steady_strain"] < 0.0:
            c["steady_strain"] = float(c["strain"])  # where the measurement starts (stored with the counters)
        return ok

    def _unyielded(self, state) -> int:
        """Free sites that have not yielded (since the preparation, with one): their plastic strain is the one they
        had then (0 without a preparation); the pinned sites never yield and are not counted."""
        eps = state["eps"]
        if self.prep is not None:
            same = int(np.count_nonzero(eps == state["eps_prepared"]))
        else:
            same = eps.size - int(np.count_nonzero(eps))
        return same - self.n_pinned

    def phase(self, state) -> str:
        """The preparation's stage, or the transient's loaded strain against ``transient_strain`` (counted from
        the preparation's end) and, with ``transient_all_yielded``, the share of the free sites that have not
        yielded yet (known once the strain is reached), or ``steady``."""
        c = state.counters
        if self.prep is not None and c["prepare_phase"] != 2:
            p = self.config.prepare
            if c["prepare_phase"] == 0:
                return f"preparation: flow at rate {p.rate:g}, strain {c['strain']:.3g} of {p.strain:g}"
            return f"preparation: relaxing after the flow (segment {int(c['prepare_segments'])})"
        if c["measured"]:
            return "steady"
        since = " since the preparation" if self.prep is not None else ""
        done = c["strain"] - c.get("prepare_strain", 0.0)
        text = f"transient: strain {done:.3g}{since}, of {self.config.transient_strain:g}"
        if self.config.transient_all_yielded and done >= self.config.transient_strain:
            left = self._unyielded(state)  # one pass over the plastic strain, at each progress line only
            free = max(self.n_sites - self.n_pinned, 1)
            text += (f"; waiting for every site to yield{since}: {left} of {free} ({100.0 * left / free:.2g}%) "
                     "not yet")
        return text

    def load(self, state, rule) -> Load:
        """Add ``max(x_min, 0)`` to every stress (and to the counter ``strain``) and return the Load that triggers the
        weakest site. With ``prepare``: first the preparation's segments of flow and of relaxation."""
        if self.prep is not None and state.counters["prepare_phase"] != 2:
            return self.prepare_load(state, rule)
        steady = self.steady(state)
        k, xm = rule.weakest(state)
        amount = max(xm, 0.0)  # an unstable start (x_min < 0) is relaxed without loading
        if amount > 0.0:
            sigma = state["sigma"]
            sigma += sigma.dtype.type(amount)
            state.counters["strain"] += amount
        return Load(amount=amount, trigger=k, steady=steady, x_min=xm)

    def prepare_load(self, state, rule):
        """The next segment of the preparation: flow at ``prepare.rate`` until the loaded strain reaches
        ``prepare.strain``, then relaxation at zero rate until the system has arrested (no site active, none
        above its threshold); then note the strain and the plastic strain at the end (``prepare_strain``,
        ``eps_prepared``) and return the first quasistatic load. Decided from the state and the counters
        alone, so a resumed run takes the same steps."""
        from epframework.engine import TimedLoad

        from .prepare import MAX_RELAX_SEGMENTS

        p, c = self.config.prepare, state.counters
        if c["prepare_phase"] == 0 and c["strain"] >= p.strain * (1.0 - 1e-12):
            c["prepare_phase"] = 1
            c["prepare_segments"] = 0
        if c["prepare_phase"] == 1:
            rule.settle(state)
            if not state["active"].any() and not bool(np.any(state["sigma"] > state["threshold"])):
                c["prepare_phase"] = 2
                c["prepare_strain"] = float(c["strain"])
                state["eps_prepared"][:] = state["eps"]
                return self.load(state, rule)
            if c["prepare_segments"] >= MAX_RELAX_SEGMENTS:
                raise RunError("driver.quasistatic.prepare: the relaxation after the flow has not arrested within "
                               f"{MAX_RELAX_SEGMENTS} segments")
        c["prepare_segments"] += 1
        rate = p.rate if c["prepare_phase"] == 0 else 0.0
        return TimedLoad(amount=0.0, trigger=-1, steady=False, rate=rate, duration=p.sample_strain / p.rate)
