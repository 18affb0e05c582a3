"""Event-driven instantaneous yielding: the rescaled Eshelby kernel and the ``event_driven`` rule.

The model of GooseEPM and of Lin et al. 2014, Tyukodi et al. 2019; see docs/event_driven.md.
"""
from __future__ import annotations

from typing import Literal, Optional

from pydantic import Field, NonNegativeFloat, PositiveFloat, model_validator

from epframework.api import FourierKernel, PluginConfig, SceneError
from epframework.engine import EventDrivenRule, laws

from .kernels import Eshelby


# --------------------------------------------------------------------------- kernel
class EshelbyNormalizedConfig(PluginConfig):
    """Scene options of the ``eshelby_normalized`` kernel."""
    name: Literal["eshelby_normalized"] = "eshelby_normalized"
    mode: Literal["strain", "stress"] = Field(
        "strain", description="strain: imposed strain, G_{q=0} = −1 (Σ_j G_ij = −1); stress: imposed stress, "
        "G_{q=0} = 0 (a failure conserves Σ_i Σ_i)"
    )
    kappa: Optional[float] = Field(
        None, ge=0.0, description="G_{q=0} = −κ for any κ < N (overrides mode; strain is κ = 1, stress κ = 0); "
        "G_ii = −1 still"
    )


class EshelbyNormalized(FourierKernel):
    """The Eshelby kernel (2D or 3D, as ``eshelby``) rescaled for event-driven yielding.

    Its ``q ≠ 0`` part multiplied by ``c > 0`` so that ``G_ii = −1`` exactly, and ``G_{q=0} = −1``
    (``mode: strain``) or 0 (``mode: stress``). ``G_ii = (G_0 + c Σ_{q≠0} G_q)/N`` gives
    ``c = −(N + G_0)/Σ_{q≠0} G_q``: in strain mode the ``q ≠ 0`` part divided by (minus) its mean over
    the ``N − 1`` modes; in stress mode by ``(N − 1)/N`` of it, so that ``G_ii = −1`` there too.
    ``kappa`` (optional) sets ``G_0 = −κ`` directly, with the same rule for ``c``."""

    Config = EshelbyNormalizedConfig

    def fourier(self, shape, rng):
        """The rescaled Eshelby kernel ``G_q`` on the FFT grid of ``shape``, with ``G_ii = −1`` and ``G_{q=0}`` set by
        ``mode`` or ``kappa``."""
        if len(shape) not in (2, 3):
            raise SceneError(f"kernel.eshelby_normalized: needs a 2D or 3D lattice, got {len(shape)} dimension(s)")
        g = Eshelby(kappa=0.0).fourier(shape, rng)
        n = g.size
        s = float(g.sum())  # the q ≠ 0 modes (G_0 = 0 here)
        if not s < 0.0:
            raise SceneError(f"kernel.eshelby_normalized: the Eshelby kernel of lattice.shape {list(shape)} "
                             "has no non-zero mode")
        c = self.config
        g0 = -float(c.kappa) if c.kappa is not None else (-1.0 if c.mode == "strain" else 0.0)
        if n + g0 <= 0.0:
            raise SceneError(f"kernel.eshelby_normalized.kappa: must be below N = {n} for G_ii = −1")
        g = g * (-(n + g0) / s)
        g.flat[0] = g0
        return g


# --------------------------------------------------------------------------- rule
class EventDrivenConfig(PluginConfig):
    """Scene options of the ``event_driven`` rule."""
    name: Literal["event_driven"] = "event_driven"
    order: Literal["random", "extremal", "synchronous"] = Field(
        "random", description="relaxation order: random (one unstable site at a time, chosen uniformly; "
        "GooseEPM's default), extremal (the most unstable, largest |Σ_i| − σy_i, first), synchronous "
        "(all unstable sites at once)"
    )
    threshold_mean: PositiveFloat = Field(1.0, description="thresholds σy_i ~ Normal(mean, std), redrawn at each failure")
    threshold_std: NonNegativeFloat = Field(0.3, description="std of the thresholds (draws ≤ 0 are redrawn)")
    noise_std: NonNegativeFloat = Field(
        0.01, description="a failure drops the stress by dσ = Σ_i + Normal(0, noise_std) (the site lands near 0); "
        "below threshold_mean"
    )

    @model_validator(mode="after")
    def _noise_below_thresholds(self):
        """Refuse a landing noise as large as the thresholds: failing sites would land beyond their new
        threshold about as often as not, and avalanches need not end."""
        if self.noise_std >= self.threshold_mean:
            raise ValueError(f"noise_std = {self.noise_std} must be below threshold_mean = {self.threshold_mean} "
                             "(a failing site must land well inside its threshold, or avalanches need not end)")
        return self


class EventDriven(EventDrivenRule):
    """Instantaneous yielding without time integration (docs/event_driven.md): the engine's event scheme.

    Site i is unstable if ``|Σ_i| ≥ σy_i``. Its failure: ``dσ = Σ_i + Normal(0, noise_std)``,
    ``ε_i += dσ``, ``Σ_j += G_ij dσ`` for every j (with ``G_ii = −1`` site i lands at ``−noise``),
    ``σy_i`` redrawn from ``Normal(threshold_mean, threshold_std)`` (truncated to > 0 by redrawing).
    Hence ``Σ = Σ(0) + γ + G ∗ ε`` exactly (``resync``). The load's trigger site fails first whatever its
    last ulps say (without touching the stress). State: ``sigma``, ``sigma0``, ``threshold``, ``eps``
    (float64); counter ``failures``. Random draws: compiled stream ``rule`` (thresholds at setup: numpy
    stream ``thresholds``). Events: see :class:`~epframework.engine.EventScheme`.
    ``distances`` (the default ``σy_i − Σ_i``): the distance in the loading direction.
    """

    Config = EventDrivenConfig

    def law(self, ctx):
        """The law's pieces: threshold-crossing onset, a drop to ``−Normal(0, noise_std)`` and thresholds redrawn from
        ``Normal(threshold_mean, threshold_std)``."""
        c = self.config
        return {**laws.threshold_crossing(), "drop": laws.drop_with_noise(c.noise_std),
                "renew": laws.redrawn(c.threshold_mean, c.threshold_std)}

    def initial_thresholds(self, ctx):
        """Initial thresholds drawn from ``Normal(threshold_mean, threshold_std)`` (draws ≤ 0 redrawn) from the numpy
        stream ``thresholds``."""
        cfg = self.config
        rng = ctx.streams.numpy("thresholds")
        thr = rng.normal(cfg.threshold_mean, cfg.threshold_std, size=ctx.n_sites)
        bad = thr <= 0.0
        while bad.any():  # truncated at 0, as the redraws of the compiled loop
            thr[bad] = rng.normal(cfg.threshold_mean, cfg.threshold_std, size=int(bad.sum()))
            bad = thr <= 0.0
        return thr
