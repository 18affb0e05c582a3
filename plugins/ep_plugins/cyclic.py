"""Athermal quasistatic cyclic shear: the driver ``cyclic`` and its observable ``cyclic``.

The strain goes 0 → +γmax → −γmax → 0 once per cycle. Between avalanches the load is elastic: every
stress moves by the same Δγ until the weakest site in the loading direction reaches its threshold
(the distance ``Σth⁺_i − Σ_i`` loading forward, ``Σth⁻_i + Σ_i`` loading backward), which is then
triggered; the avalanche relaxes at fixed strain. A step that would pass a turning point (±γmax, or
γ = 0 on the way up) stops exactly there, with no trigger. The state at γ = 0 on the way up after
each cycle is the *stroboscopic* state: its plastic strain field is compared with those of the last
``max_period`` cycles, and a recurrence (``max|ε_k − ε_(k−p)| ≤ tolerance``, 0: bitwise) is an
absorbing state of period p, which ends the run (docs/physics.md, "Two-sided yield and athermal quasistatic
cyclic shear").
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field, NonNegativeFloat, PositiveFloat, PositiveInt

from epframework.api import Driver, Load, Observable, PluginConfig, RunError

PHASES = ("0 → +γmax", "+γmax → −γmax", "−γmax → 0")


@dataclass
class CyclicLoad(Load):
    """A load of the cyclic driver: ``amount`` is the signed strain step Δγ; ``turning`` marks a step that
    stopped at a turning point (no trigger)."""

    turning: bool = False


class CyclicConfig(PluginConfig):
    """Scene options of the ``cyclic`` driver."""
    name: Literal["cyclic"] = "cyclic"
    amplitude: PositiveFloat = Field(0.5, le=1e3, description="strain amplitude γmax: the strain goes 0 → +γmax → "
                                     "−γmax → 0 once per cycle (in the thresholds' stress units, μ = 1)")
    cycles: PositiveInt = Field(100, le=10**6, description="the most cycles run; the run ends earlier when an "
                                "absorbing state is found (stop_when_absorbing)")
    max_period: PositiveInt = Field(4, le=64, description="the stroboscopic state after each cycle is compared with "
                                    "those of the last max_period cycles: a recurrence after p cycles is an absorbing "
                                    "state of period p")
    tolerance: NonNegativeFloat = Field(0.0, le=1.0, description="two stroboscopic states are the same when "
                                        "max_i |ε_i − ε'_i| ≤ tolerance; 0: bitwise equal plastic strain")
    stop_when_absorbing: bool = Field(True, description="end the run at the first absorbing state found")

    @property
    def avalanches(self) -> int:
        """What progress bars count against: the cycles (the number of avalanches is not known beforehand)."""
        return self.cycles

    @property
    def progress_counter(self) -> str:
        """The counter progress bars count up to :attr:`avalanches`: the cycles done (counter ``cycle``)."""
        return "cycle"


class Cyclic(Driver):
    """Athermal quasistatic cyclic shear between ±``amplitude`` (module docstring).

    Needs a two-sided rule (``rule.picard.two_sided: true``; refused at validation otherwise). Counters:
    ``strain`` (γ now), ``cycle`` (cycles done), ``phase`` (0: 0 → +γmax, 1: +γmax → −γmax, 2: −γmax → 0),
    ``cycle_avalanches``, ``strobe_pending``, and what the last stroboscopic state gave: ``strobe_stress``,
    ``strobe_plastic_strain``, ``strobe_distance``, ``strobe_changed``, ``strobe_avalanches``,
    ``strobe_period``; ``absorbing`` (0/1), ``absorbing_cycle`` and ``absorbing_period`` once one is found.
    State: ``strobe_eps`` (the plastic strain of the last ``max_period`` stroboscopic states, a ring; row
    k mod max_period holds cycle k's, cycle 0 being the initial state). Every decision is a function of
    the state and counters, so a resumed run takes the same steps."""

    Config = CyclicConfig
    needs = ("sigma", "eps")
    provides = ("strobe_eps",)
    #: it loads in both directions: the rule must yield below its negative thresholds (engine/resolve.py)
    reverses: ClassVar[bool] = True

    def setup(self, ctx, rule, op):
        """Check that the rule is two-sided, add the counters and the stroboscopic history (cycle 0: now)."""
        if "threshold_minus" not in ctx.state or "threshold" not in ctx.state:
            raise RunError(f"driver.cyclic: needs a two-sided rule (state arrays 'threshold' and 'threshold_minus'); "
                           f"rule.{rule.plugin_name()} has none")
        if getattr(rule, "needs_clock", False):
            raise RunError(f"driver.cyclic: rule.{rule.plugin_name()} is thermal; cyclic shear here is athermal")
        c = ctx.state.counters
        for k in ("cycle", "phase", "cycle_avalanches", "strobe_pending", "strobe_changed", "strobe_avalanches",
                  "strobe_period", "absorbing", "absorbing_period"):
            c.setdefault(k, 0)
        for k in ("strobe_stress", "strobe_plastic_strain", "strobe_distance"):
            c.setdefault(k, 0.0)
        c.setdefault("absorbing_cycle", -1)
        hist = np.zeros((self.config.max_period, ctx.n_sites), dtype=np.float64)
        hist[0] = ctx.state["eps"]
        ctx.state.add("strobe_eps", hist, units="1", description="plastic strain of the last max_period "
                      "stroboscopic states (row k mod max_period: cycle k; driver.cyclic)")
        self.rule = rule

    def phase(self, state) -> str:
        """The cycle under way and its leg, and what the last stroboscopic state gave (sites whose plastic strain
        changed over that cycle), or the absorbing state found."""
        c = state.counters
        legs = ("0 → +γmax", "+γmax → −γmax", "−γmax → 0")
        if c["absorbing"]:
            return f"absorbing since cycle {int(c['absorbing_cycle'])} (period {int(c['absorbing_period'])})"
        text = f"cycle {int(c['cycle']) + 1} of {self.config.cycles}, {legs[int(c['phase']) % 3]}"
        if c["cycle"] > 0:
            text += f"; the last cycle changed {int(c['strobe_changed'])} sites"
        return text

    def finished(self, state) -> bool:
        """After ``cycles`` cycles, or at the first absorbing state (``stop_when_absorbing``)."""
        c = state.counters
        return c["cycle"] >= self.config.cycles or bool(self.config.stop_when_absorbing and c["absorbing"])

    def steady(self, state) -> bool:
        """Every avalanche is measured (the turning-point steps, which trigger nothing, are not)."""
        return True

    def loading_direction(self, state) -> int:
        """The direction of loading: −1 from +γmax to −γmax (phase 1), +1 otherwise."""
        return -1 if int(state.counters["phase"]) == 1 else 1

    def load(self, state, rule) -> Load:
        """The next elastic step: to the weakest site in the loading direction (then triggered), or to the next
        turning point if that comes first (no trigger; the relaxation that follows has nothing to do). A site
        beyond either threshold now (an unstable initial state) is triggered with no step."""
        c = state.counters
        sigma = state["sigma"]
        if c["strobe_pending"]:  # the step to γ = 0 left a site past its threshold by round-off: relaxed since
            self.strobe(state)
            if self.finished(state):
                return CyclicLoad(amount=0.0, trigger=-1, steady=False, x_min=0.0, turning=True)
        xp = state["threshold"] - sigma  # distance loading forward
        xm = state["threshold_minus"] + sigma  # distance loading backward
        kp, km = int(np.argmin(xp)), int(np.argmin(xm))
        if xp[kp] < 0.0 or xm[km] < 0.0:  # unstable now: relax at fixed strain first
            k = kp if xp[kp] <= xm[km] else km
            c["cycle_avalanches"] += 1
            return CyclicLoad(amount=0.0, trigger=k, steady=True, x_min=float(min(xp[kp], xm[km])))
        phase = int(c["phase"])
        amp = float(self.config.amplitude)
        forward = phase != 1
        target = amp if phase == 0 else (-amp if phase == 1 else 0.0)
        k = kp if forward else km
        xmin = float(xp[kp] if forward else xm[km])
        gamma = float(c["strain"])
        remaining = target - gamma if forward else gamma - target
        if xmin < remaining:
            step = xmin if forward else -xmin
            sigma += sigma.dtype.type(step)
            c["strain"] = gamma + step
            c["cycle_avalanches"] += 1
            return CyclicLoad(amount=step, trigger=k, steady=True, x_min=xmin)
        step = target - gamma  # the partial step to the turning point, which is then exactly the strain
        if step != 0.0:
            sigma += sigma.dtype.type(step)
        c["strain"] = target
        c["phase"] = (phase + 1) % 3
        if phase == 2:  # back at γ = 0 on the way up: the stroboscopic state, once stable
            c["strobe_pending"] = 1
            if not (np.any(sigma > state["threshold"]) or np.any(sigma < -state["threshold_minus"])):
                self.strobe(state)
        return CyclicLoad(amount=step, trigger=-1, steady=False, x_min=xmin, turning=True)

    def strobe(self, state) -> None:
        """Close the cycle on the stable state at γ = 0: compare its plastic strain with the last ``max_period``
        stroboscopic states (an absorbing state of period p when it equals the one p cycles back within
        ``tolerance``), store it and the per-cycle numbers in the counters."""
        c, cfg = state.counters, self.config
        eps, hist = state["eps"], state["strobe_eps"]
        k = int(c["cycle"]) + 1
        P = cfg.max_period
        prev = hist[(k - 1) % P]
        diff = np.abs(eps - prev)
        period = 0
        for p in range(1, min(P, k) + 1):
            d = diff if p == 1 else np.abs(eps - hist[(k - p) % P])
            if float(d.max()) <= cfg.tolerance:
                period = p
                break
        hist[k % P] = eps
        c["cycle"] = k
        c["strobe_pending"] = 0
        c["strobe_distance"] = float(diff.max())
        c["strobe_changed"] = int(np.count_nonzero(diff > cfg.tolerance))
        c["strobe_avalanches"] = int(c["cycle_avalanches"])
        c["cycle_avalanches"] = 0
        c["strobe_stress"] = float(self.rule.mean_stress(state))
        c["strobe_plastic_strain"] = float(np.mean(eps, dtype=np.float64))
        c["strobe_period"] = period
        if period and not c["absorbing"]:
            c["absorbing"] = 1
            c["absorbing_cycle"] = k - period
            c["absorbing_period"] = period


class CyclicObservableConfig(PluginConfig):
    """Scene section of the ``cyclic`` observable."""
    name: Literal["cyclic"] = "cyclic"


class CyclicObservable(Observable):
    """One row per cycle of the ``cyclic`` driver, at its stroboscopic state (γ = 0 on the way up):
    ``cycle``, ``stress`` (mean Σ), ``plastic_strain`` (mean ε), ``distance`` (max_i |Δε_i| since the
    previous stroboscopic state), ``yielded_sites`` (distinct sites that yielded during the cycle),
    ``changed_sites`` (sites whose ε differs from the previous stroboscopic state by more than the
    tolerance: fewer than ``yielded_sites`` in a cycle whose yields undo each other), ``avalanches`` (triggered in the cycle), ``activity`` (Σ |S| over the cycle's avalanches, S the signed
    plastic strain of each) and ``period`` (p > 0: the state equals the one p cycles back, an absorbing
    state; 0: none). Summary: ``absorbing``, ``absorbing_cycle``, ``period``, ``cycles``."""

    Config = CyclicObservableConfig
    steady_only = False  # the turning-point steps are not measured events, and they close the cycles
    needs = ("strobe_eps",)

    def start(self, ctx, rec):
        """Declare the per-cycle series."""
        super().start(ctx, rec)
        rec.describe("cycle", "1", "cycles done at this stroboscopic state (γ = 0 on the way up)")
        rec.describe("stress", "mu", "mean stress at the stroboscopic state")
        rec.describe("plastic_strain", "1", "mean plastic strain at the stroboscopic state")
        rec.describe("distance", "1", "max_i |ε_i − ε_i(previous cycle)| at the stroboscopic state")
        rec.describe("yielded_sites", "1", "distinct sites that yielded during the cycle")
        rec.describe("changed_sites", "1", "sites whose plastic strain differs from the previous stroboscopic state")
        rec.describe("avalanches", "1", "avalanches triggered during the cycle")
        rec.describe("activity", "1", "Σ |S| over the avalanches of the cycle (S: plastic strain of an avalanche)")
        rec.describe("period", "1", "p > 0: the stroboscopic state equals the one p cycles back (absorbing); 0: none")
        self.rows = 0
        self.activity = 0.0
        self.eps_last = np.array(ctx.state["eps"], dtype=np.float64)  # ε after the last event
        self.yielded = np.zeros(ctx.n_sites, dtype=np.uint8)  # sites that yielded in the cycle under way

    def after_load(self, state, load):
        """Write the row of a cycle the load closed (before any avalanche of the next cycle)."""
        c = state.counters
        if int(c["cycle"]) > self.rows:
            r = self.rec
            r.append("cycle", int(c["cycle"]), np.int64)
            r.append("stress", c["strobe_stress"])
            r.append("plastic_strain", c["strobe_plastic_strain"])
            r.append("distance", c["strobe_distance"])
            r.append("yielded_sites", int(np.count_nonzero(self.yielded)), np.int64)
            r.append("changed_sites", int(c["strobe_changed"]), np.int64)
            r.append("avalanches", int(c["strobe_avalanches"]), np.int64)
            r.append("activity", self.activity)
            r.append("period", int(c["strobe_period"]), np.int64)
            self.rows = int(c["cycle"])
            self.activity = 0.0
            self.yielded[:] = 0

    def after_avalanche(self, state, load, event):
        """Add the avalanche's |S| to the cycle's activity and mark the sites whose ε it changed."""
        self.activity += abs(float(event.size))
        if event.n_sites:
            eps = state["eps"]
            changed = eps != self.eps_last
            self.yielded |= changed
            self.eps_last[changed] = eps[changed]

    def state_dict(self):
        """The rows written, the activity and the sites yielded of the cycle under way, ε after the last event."""
        return {"rows": np.array(self.rows, dtype=np.int64), "activity": np.array(self.activity, dtype=np.float64),
                "yielded": self.yielded.copy(), "eps_last": self.eps_last.copy()}

    def load_state_dict(self, d):
        """Put back :meth:`state_dict`."""
        self.rows = int(np.asarray(d["rows"]))
        self.activity = float(np.asarray(d["activity"]))
        self.yielded[:] = np.asarray(d["yielded"])
        self.eps_last[:] = np.asarray(d["eps_last"])

    @classmethod
    def summarize(cls, group):
        """Whether the run reached an absorbing state, from which cycle and with which period; cycles run; the last
        distance and the mean yielded sites per cycle."""
        per = np.asarray(group["period"][()]) if "period" in group else np.zeros(0, np.int64)
        cyc = np.asarray(group["cycle"][()]) if "cycle" in group else np.zeros(0, np.int64)
        out = {"cycles": int(cyc[-1]) if cyc.size else 0, "absorbing": bool(np.any(per > 0)),
               "absorbing_cycle": None, "period": None}
        if out["absorbing"]:
            i = int(np.flatnonzero(per > 0)[0])
            out["absorbing_cycle"] = int(cyc[i] - per[i])
            out["detected_cycle"] = int(cyc[i])
            out["period"] = int(per[i])
        if "distance" in group and group["distance"].shape[0]:
            out["last_distance"] = float(group["distance"][-1])
            out["mean_yielded_sites"] = float(np.mean(group["yielded_sites"][()]))
            out["last_yielded_sites"] = int(group["yielded_sites"][-1])
        return out
