"""The Lin–Wyart mean-field model (paper eq. 8, docs/physics.md, section 3) as an activation rule for walkers."""
from __future__ import annotations

from typing import Literal, Optional

from pydantic import Field, PositiveFloat, PositiveInt

from epframework.api import Event, PluginConfig, RunError

from .walkers import WalkerRule


class LinWyartConfig(PluginConfig):
    """Scene section of the ``reset_lin_wyart`` rule."""
    name: Literal["reset_lin_wyart"] = "reset_lin_wyart"
    x_reset: PositiveFloat = Field(1.0, description="a yielding site is set to x_j = x_reset")
    initial_max: PositiveFloat = Field(1.0, le=1000.0, description="initial x_i uniform in (initial_min, initial_max): "
                                       "fixes <x>, which the dynamics conserves (the stress of the ensemble); at most "
                                       "1000 (x is a distance to a threshold of 1: far larger values overflow the stress)")
    initial_min: float = Field(0.0, ge=-1000.0, le=0.0, allow_inf_nan=False, description="lower end of the initial x_i, "
                               "in [−1000, 0]; below 0 a fraction "
                               "−initial_min/(initial_max − initial_min) starts unstable (a quench from a flowing, "
                               "'hot' state; Σ = 1 − (initial_min + initial_max)/2)")
    max_yields: PositiveInt = Field(10_000_000, description="an avalanche with more yields than this stops the run "
                                    "(when window is null)")
    zero_sum: bool = Field(True, description="re-centre the kicks of each yield to zero sum over the N − 1 other "
                           "sites, so that Σ x (the stress) is conserved exactly; false: zero-mean kicks, Σ x diffuses")
    window: Optional[PositiveInt] = Field(None, description="null: an event is a whole avalanche; an integer: an "
                                          "event is at most this many yields, and if sites are still unstable the "
                                          "flow goes on in the next event (the flowing state above the yield stress)")


class LinWyart(WalkerRule):
    """Lin–Wyart mean field (paper eq. 8): when site ``j`` yields, ``x_j → x_reset`` and every other
    site gets ``x_i += ξ_i − (x_reset − x_j)/(N − 1)`` (kicks from the kernel, ``M_N = N`` for Lin and
    Wyart's model: ``power_law_kicks`` with ``m_n: n_sites``, μ = 1 their case). The last term
    conserves ``Σ_i x_i`` (the stress). The triggered site yields first; then, as long as some
    ``x_i ≤ 0``, the most unstable one yields (an avalanche; each yield kicks every other site).

    Eq. 8 is a fixed-stress dynamics. With ``zero_sum`` (default) the kicks of each yield are
    re-centred to zero sum over the N − 1 others, so ``Σ x`` (the stress ``Σ = 1 − ⟨x⟩``) is conserved
    exactly; ``initial_min`` and ``initial_max`` set it (x uniform in (initial_min, initial_max) at the
    start, ``initial_min`` = 0 by default; below 0 the first event is the relaxation of a quench from a
    partly unstable state to an arrested one, when ``window`` is null). Below the yield
    stress the dynamics stops; above it, it flows: with ``window`` set, an event is at most ``window``
    yields and the flow goes on in the next event (the stationary flowing state, docs/meanfield.md).
    Use the ``extremal`` driver with ``shift: false`` (it then only picks the most unstable site; if
    none is unstable it forces the weakest one to yield). A shift (stress ramp) lowers ``Σ x`` by
    ``N x_min`` per event, which conserving yields never give back: the stress rises until the system
    flows, there is no stationary state.
    Event size: the number of yields; ``extra["drop"]`` = ``Σ (x_reset − x_j)`` over them,
    ``extra["unstable"]`` the number of sites with ``x ≤ 0`` at the end of the event."""

    Config = LinWyartConfig

    def setup(self, ctx, op):
        """Allocate the walkers' positions and the kick sampler."""
        self.initial_hi = self.config.initial_max
        self.initial_lo = self.config.initial_min
        super().setup(ctx, op)
        if self.n < 2:
            raise RunError("rule.reset_lin_wyart needs at least 2 sites (lattice.shape: [N], N ≥ 2)")
        import numpy as np

        self._acc = np.zeros(3)
        self._buf = np.empty(self.n)

    def relax(self, state, op, load):
        """Yield the triggered site, then every unstable one (the avalanche)."""
        c = state.counters
        c["xmin_sum"] += load.x_min
        c["xmin_events"] += 1
        m = op.m_n(load.x_min, state, self.n)
        q = op.derived(m)
        cfg = self.config
        limit = cfg.window if cfg.window is not None else cfg.max_yields
        status = self.fn["lin_wyart_avalanche"](state["x"], load.trigger, op.kind, q, self.rng, cfg.x_reset,
                                                limit, cfg.zero_sum, self._buf, self._acc)
        yields = int(self._acc[0])
        if status != 0 and cfg.window is None:
            raise RunError(f"event {int(c['avalanches'])}: more than rule.reset_lin_wyart.max_yields = "
                           f"{self.config.max_yields} yields (the system flows: lower the stress, i.e. raise "
                           "initial_max, or weaken the kicks)")
        return Event(size=float(yields), steps=yields, duration=float(yields), n_sites=yields,
                     extra={"drop": float(self._acc[1]), "m_n": m, "unstable": float(self._acc[2])})
