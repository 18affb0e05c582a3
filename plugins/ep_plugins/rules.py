"""The Picard activation rule: the engine's time-stepped scheme with the Picard law."""
from __future__ import annotations

from typing import Literal, Optional

import numpy as np
from pydantic import Field, PositiveFloat, model_serializer, model_validator

from epframework.api import PluginConfig
from epframework.engine import LatticeRule, laws


class PicardConfig(PluginConfig):
    """Scene options of the ``picard`` rule."""
    name: Literal["picard"] = "picard"
    tau_on: PositiveFloat = Field(1.0, le=1e3, description="an unstable inactive site activates at rate 1/τon "
                                  "(at most 1000: slower rates make avalanches last millions of steps)")
    tau_off: PositiveFloat = Field(1.0, le=1e3, description="an active site deactivates at rate 1/τoff (at most 1000)")
    sigma_th: PositiveFloat = Field(1.0, description="local threshold Σth (the same on every site)")
    two_sided: bool = Field(False, description="two-sided yield: a site is unstable when Σ > Σth⁺ = sigma_th or "
                            "Σ < −Σth⁻ (sigma_th_minus) and relaxes toward zero stress in either direction; "
                            "scheme euler only (auto resolves to it). false: yield above Σth only")
    sigma_th_minus: Optional[PositiveFloat] = Field(None, description="two_sided: the negative threshold Σth⁻ "
                                                    "(a positive number, the same on every site); None: sigma_th")

    @model_validator(mode="after")
    def _minus_needs_two_sided(self):
        if self.sigma_th_minus is not None and not self.two_sided:
            raise ValueError("sigma_th_minus: is the negative threshold of two-sided yield; set two_sided: true")
        return self

    @model_serializer(mode="wrap")
    def _without_one_sided_defaults(self, handler):
        """Leave ``two_sided: false`` and ``sigma_th_minus: None`` out of the stored scene, so one-sided scenes
        are stored as before."""
        d = handler(self)
        if isinstance(d, dict):
            if d.get("two_sided", True) is False:
                del d["two_sided"]
            if "sigma_th_minus" in d and d["sigma_th_minus"] is None:
                del d["sigma_th_minus"]
        return d


class Picard(LatticeRule):
    """Picard's activation rule (paper eq. A4): delayed onset, continuous relaxation, fixed threshold.

    A site above its threshold activates at rate 1/τon, relaxes as ``ε̇ = Σ/τ`` (τ = 1) while active and
    deactivates at rate 1/τoff; switches in a step dt happen with probability ``1 − exp(−dt/τ)``
    (``numerics.scheme: euler``), or in continuous time with no dt (``exact``, the engine's
    ``ExactScheme``). The
    threshold ``sigma_th`` is the same on every site and never changes. State (engine): ``sigma``,
    ``sigma0``, ``threshold``, ``eps``, ``active``. With ``two_sided``: a site below ``−sigma_th_minus``
    is unstable too (state array ``threshold_minus``; Euler scheme only).
    """

    Config = PicardConfig

    def law(self, ctx):
        """The law's pieces: onset delayed at rate 1/τon (offered on both sides with ``two_sided``), offset at rate
        1/τoff, continuous relaxation and the fixed threshold ``sigma_th``."""
        c, dt = self.config, ctx.numerics.dt
        return {"onset": laws.delayed(c.tau_on, dt, two_sided=c.two_sided), "offset": laws.stops_at_rate(c.tau_off, dt),
                "relax": laws.continuous(), "renew": laws.fixed(c.sigma_th)}

    def initial_thresholds_minus(self, ctx):
        """``sigma_th_minus`` on every site when it is given (else the law's: ``sigma_th``)."""
        c = self.config
        return None if c.sigma_th_minus is None else np.full(ctx.n_sites, c.sigma_th_minus, dtype=ctx.dtype)
