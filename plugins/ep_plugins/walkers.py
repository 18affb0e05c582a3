"""Random-walk and mean-field systems (paper sections II–III, docs/physics.md, section 3): kick kernels, walker
rules and the drivers that go with them.

A walker system has no lattice: ``lattice.shape: [N]`` is the number of walkers, the state holds one
array ``x`` (the distances to threshold), and the "kernel" returns a :class:`KickSampler` — a kick
law with its parameters — instead of a lattice propagator. No FFT is planned, no lattice array is
allocated. The per-walker loops are compiled by numba on first use (``cache=True``), so ``import
epframework`` stays numba-free; random numbers come from the run's named xoshiro256** streams, so
the whole run state is ``state["x"]``, the counters and the streams.

Kick laws (``KickSampler.kind``):

- ``GAUSS``: ``ξ ~ N(0, s²)``, ``s = sigma`` or ``sigma · M_N^{-1/2}`` (Hébraud–Lequeux-like, μ = 2);
- ``PARETO``: symmetric, ``w(ξ) ∝ |ξ|^{-(1/H+1)}`` for ``|ξ| > ξ0``, 0 otherwise (heavy-tailed walk);
- ``TRUNCATED``: ``w(ξ) = (A/M_N) |ξ|^{-(μ+1)}`` for ``ξlo < |ξ| < ξup``, random sign,
  ``ξup = (2A/μ)^{1/μ}``, ``ξlo = ξup M_N^{-1/μ}``; the missing weight ``1/M_N`` is a zero kick.
"""
from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field, PositiveFloat, PositiveInt, model_validator

from epframework.api import ActivationRule, Driver, Event, Kernel, Load, PluginConfig, RunError

GAUSS, PARETO, TRUNCATED = 0, 1, 2

MNMode = Literal["xmin", "xmin_mean", "n_sites", "fixed"]

_compiled: dict[str, object] = {}


def compiled():
    """The compiled walker loops (compiled, or loaded from numba's cache, on first use)."""
    if not _compiled:
        from . import _walker_loops as w

        _compiled.update(free_step=w.free_step, reset_step=w.reset_step, lin_wyart_avalanche=w.lin_wyart_avalanche,
                         fill_uniform=w.fill_uniform, power_args=w.power_args,
                         power_apply_reset=w.power_apply_reset, power_apply_free=w.power_apply_free)
    return _compiled


CHUNK = 16384  # walkers per pass of the split power-law step (buffers stay in L2)


class _Scratch:
    """Per-rule scratch buffers of the split power-law step (no run data: rebuilt on resume)."""

    def __init__(self, n: int):
        m = min(n, CHUNK)
        self.y = np.empty(m)
        self.sg = np.empty(m, dtype=np.int8)


def _power_exponent(kind: int, q: np.ndarray) -> tuple[float, float]:
    return (float(q[1]), float(q[0])) if kind == PARETO else (float(q[2]), 1.0)


def reset_kicks(fn, x, k, kind, q, rng, x_reset, box, scratch):
    """The ``reset`` step (see ``reset_step``). Power-law kicks are split in three passes per chunk:
    compiled draws (one uniform each), numpy's vectorized (SIMD) ``np.power`` in place, compiled
    update. numba has no vector ``pow``; its scalar ``pow`` (~22 ns) was the cost of the fused loop.
    Gaussian kicks use the fused compiled loop."""
    if kind == GAUSS:
        return fn["reset_step"](x, k, kind, q, rng, x_reset, box)
    x[k] = x_reset
    p, scale = _power_exponent(kind, q)
    out = 0
    for start in range(0, x.size, CHUNK):
        m = min(CHUNK, x.size - start)
        y, sg = scratch.y[:m], scratch.sg[:m]
        fn["power_args"](kind, q, rng, y, sg)
        np.power(y, p, out=y)
        out += fn["power_apply_reset"](x, start, y, sg, scale, x_reset, box)
    return out


def free_kicks(fn, x, kind, q, rng, lo, hi, scratch):
    """The ``reinject_uniform`` step (see ``free_step``), split like :func:`reset_kicks`."""
    if kind == GAUSS:
        return fn["free_step"](x, kind, q, rng, lo, hi)
    p, scale = _power_exponent(kind, q)
    out = 0
    for start in range(0, x.size, CHUNK):
        m = min(CHUNK, x.size - start)
        y, sg = scratch.y[:m], scratch.sg[:m]
        fn["power_args"](kind, q, rng, y, sg)
        np.power(y, p, out=y)
        out += fn["power_apply_free"](x, start, y, sg, scale, rng, lo, hi)
    return out


# =========================================================================== the kick sampler
class KickSampler:
    """The operator of a walker system: a kick law and its parameters. No lattice, no FFT.

    ``derived(m)`` gives the parameter vector the compiled loops use for ``M_N = m``;
    ``width(m)`` the width ``σ = <|ξ|>`` (zero kicks included); ``m_n(load, state)`` the value of
    ``M_N`` for the next event according to the kernel's ``m_n`` setting.
    """

    def __init__(self, kind: int, name: str, m_n: str | None = None, m_value: float = 1.0, **params: float):
        self.kind = kind
        self.name = name
        self.m_mode = m_n
        self.m_value = float(m_value)
        self.params = dict(params)
        self._cache_m = None
        self._cache_q = None

    def __repr__(self) -> str:
        return f"KickSampler({self.name}, m_n={self.m_mode}, {self.params})"

    # ------------------------------------------------------------------ M_N
    def m_n(self, x_min: float, state, n_sites: int) -> float:
        """``M_N`` for the next kick update (clamped to ≥ 1 so that ``ξlo ≤ ξup``)."""
        mode = self.m_mode
        if mode is None:
            return 1.0
        if mode == "fixed":
            m = self.m_value
        elif mode == "n_sites":
            m = float(n_sites)
        elif mode == "xmin":
            m = 1.0 / x_min if x_min > 0.0 else math.inf
        else:  # xmin_mean: running mean of x_min over every event so far (this one included)
            c = state.counters
            m = c["xmin_events"] / c["xmin_sum"] if c["xmin_sum"] > 0.0 else math.inf
        if not math.isfinite(m):
            raise RunError(f"kernel.{self.name}: M_N = 1/x_min is infinite (x_min = {x_min:g}); "
                           "two walkers at the minimum?")
        return max(m, 1.0)

    # ------------------------------------------------------------------ laws
    def derived(self, m: float = 1.0) -> np.ndarray:
        """The compiled sampler's parameters ``q`` (four floats) of the kick law for ``M_N = m``, cached for the last
        ``m``."""
        if m == self._cache_m:
            return self._cache_q
        p = self.params
        if self.kind == GAUSS:
            s = p["sigma"] * (m ** -0.5 if self.m_mode is not None else 1.0)
            q = np.array([s, 0.0, 0.0, 0.0])
        elif self.kind == PARETO:
            q = np.array([p["xi0"], -p["hurst"], 0.0, 0.0])
        else:
            # |ξ| = (a − v' (a − b))^{-1/μ}, a = ξlo^-μ, b = ξup^-μ, v' = (v − z)/(1 − z) uniform given
            # a non-zero kick (z = 1/M_N the zero-kick weight): folded into (a0 − v c)^{-1/μ}
            mu = p["mu"]
            xi_up, xi_lo = self.cutoffs(m)
            a, b, z = xi_lo ** -mu, xi_up ** -mu, 1.0 / m
            c = (a - b) / (1.0 - z) if z < 1.0 else 0.0
            q = np.array([a + z * c, c, -1.0 / mu, z])
        self._cache_m, self._cache_q = m, q
        return q

    def cutoffs(self, m: float) -> tuple[float, float]:
        """``(ξup, ξlo)`` of the truncated law for ``M_N = m``."""
        mu, A = self.params["mu"], self.params["A"]
        xi_up = (2.0 * A / mu) ** (1.0 / mu)
        return xi_up, xi_up * m ** (-1.0 / mu)

    def width(self, m: float = 1.0) -> float:
        """``σ = <|ξ|>`` of the law (for ``M_N = m``), zero kicks included."""
        p = self.params
        if self.kind == GAUSS:
            return float(self.derived(m)[0]) * math.sqrt(2.0 / math.pi)
        if self.kind == PARETO:
            return p["xi0"] / (1.0 - p["hurst"])
        mu, A = p["mu"], p["A"]
        xi_up, xi_lo = self.cutoffs(m)
        if abs(mu - 1.0) < 1e-12:
            return 2.0 * A / m * math.log(xi_up / xi_lo)
        return 2.0 * A / (m * (mu - 1.0)) * (xi_lo ** (1.0 - mu) - xi_up ** (1.0 - mu))

    def sample(self, n: int, rng: np.random.Generator, m: float = 1.0) -> np.ndarray:
        """``n`` kicks drawn with numpy (tests and plain-numpy benchmarks; runs use the compiled loops)."""
        p = self.params
        if self.kind == GAUSS:
            return self.derived(m)[0] * rng.standard_normal(n)
        sign = np.where(rng.random(n) < 0.5, -1.0, 1.0)
        if self.kind == PARETO:
            return sign * p["xi0"] * (1.0 - rng.random(n)) ** (-p["hurst"])
        q = self.derived(m)
        u = rng.random(n)
        zero = u < q[3]
        mag = np.abs(q[0] - u * q[1]) ** q[2]
        return np.where(zero, 0.0, sign * mag)


# =========================================================================== kernels
def _m_n_field(default: str):
    return Field(default, description="M_N: xmin = 1/x_min (the latest, before the event), xmin_mean = "
                 "1/<x_min> (running mean over every event so far), n_sites = N, fixed = m_value")


class GaussianKicksConfig(PluginConfig):
    """Scene options of the ``gaussian_kicks`` kernel."""
    name: Literal["gaussian_kicks"] = "gaussian_kicks"
    sigma: PositiveFloat = Field(0.01, description="standard deviation of a kick (times M_N^-1/2 if m_n is set)")
    m_n: MNMode | None = Field(None, description="null: fixed width sigma (free Gaussian walk); otherwise the "
                               "variance is sigma²/M_N (Hébraud–Lequeux-like, μ = 2), M_N as in power_law_kicks")
    m_value: PositiveFloat = Field(1.0, description="M_N when m_n = fixed")


class GaussianKicks(Kernel):
    """Gaussian kicks ``ξ ~ N(0, s²)`` (paper figure 3; appendix B's Hébraud–Lequeux-like noise, μ = 2):
    ``s = sigma``, or ``s = sigma/√M_N`` when ``m_n`` is set. Walker systems only: no lattice, no FFT."""

    Config = GaussianKicksConfig

    def operator(self, ctx):
        """The KickSampler of Gaussian kicks with this scene's ``sigma`` and ``M_N`` mode."""
        c = self.config
        return KickSampler(GAUSS, self.plugin_name(), m_n=c.m_n, m_value=c.m_value, sigma=c.sigma)


class HeavyTailedKicksConfig(PluginConfig):
    """Scene options of the ``heavy_tailed_kicks`` kernel."""
    name: Literal["heavy_tailed_kicks"] = "heavy_tailed_kicks"
    hurst: float = Field(2.0 / 3.0, gt=0.5, lt=1.0, description="Hurst exponent H (Lévy index μ = 1/H), 1/2 < H < 1")
    xi0: PositiveFloat = Field(0.01, description="lower cutoff ξ0: w(ξ) = 0 for |ξ| < ξ0; width σ = <|ξ|> = ξ0/(1−H)")


class HeavyTailedKicks(Kernel):
    """Heavy-tailed kicks (paper figure 4, eq. 2): symmetric, ``w(ξ) ∝ |ξ|^{-(1/H+1)}`` for
    ``|ξ| > ξ0`` and 0 below, drawn as ``|ξ| = ξ0 U^{-H}``. Width ``σ = <|ξ|> = ξ0/(1−H)``."""

    Config = HeavyTailedKicksConfig

    def operator(self, ctx):
        """The KickSampler of Pareto kicks with this scene's ``xi0`` and ``hurst``."""
        c = self.config
        return KickSampler(PARETO, self.plugin_name(), xi0=c.xi0, hurst=c.hurst)


class PowerLawKicksConfig(PluginConfig):
    """Scene options of the ``power_law_kicks`` kernel."""
    name: Literal["power_law_kicks"] = "power_law_kicks"
    mu: float = Field(1.5, ge=0.1, lt=2.5, description="exponent μ of w(ξ) ∝ |ξ|^-(μ+1) (μ = 1/H; 1 for Lin–Wyart); "
                      "at least 0.1, below which ξlo = ξup M_N^(-1/μ) underflows")
    A: PositiveFloat = Field(0.1, description="amplitude: w(ξ) = (A/M_N)|ξ|^-(μ+1), ξup = (2A/μ)^(1/μ)")
    m_n: MNMode = _m_n_field("xmin")
    m_value: PositiveFloat = Field(1.0, description="M_N when m_n = fixed")

    @model_validator(mode="after")
    def _finite_cutoff(self):
        """Refuse an amplitude and exponent whose upper cutoff ``ξup = (2A/μ)^(1/μ)`` is not a normal float."""
        try:
            xi_up = (2.0 * self.A / self.mu) ** (1.0 / self.mu)
        except OverflowError:
            xi_up = math.inf
        if not (1e-100 < xi_up < 1e100):
            raise ValueError(f"the upper cutoff ξup = (2A/μ)^(1/μ) = {xi_up:.3g} is out of range (1e-100, 1e100); "
                             "choose A and mu so that it is a reasonable kick size")
        return self


class PowerLawKicks(Kernel):
    """Truncated power-law kicks (paper eq. 3): ``w(ξ) = (A/M_N) |ξ|^{-(μ+1)}`` for ``ξlo < |ξ| < ξup``,
    random sign, ``ξup = (2A/μ)^{1/μ}``, ``ξlo = ξup M_N^{-1/μ}``; the missing weight ``1/M_N`` is a
    zero kick. ``M_N`` is ``1/x_min`` (latest or running mean), ``N``, or fixed; it is clamped to ≥ 1."""

    Config = PowerLawKicksConfig

    def operator(self, ctx):
        """The KickSampler of truncated power-law kicks with this scene's ``mu``, ``A`` and ``M_N`` mode."""
        c = self.config
        return KickSampler(TRUNCATED, self.plugin_name(), m_n=c.m_n, m_value=c.m_value, mu=c.mu, A=c.A)


# =========================================================================== rules
class WalkerRule(ActivationRule):
    """Common part of the walker rules: the state is ``x`` (one value per walker, ``lattice.shape = [N]``)."""

    provides = ("x",)
    initial_hi: float = 1.0
    initial_lo: float = 0.0

    def _check(self, ctx, op) -> None:
        if not isinstance(op, KickSampler):
            raise RunError(f"rule.{self.plugin_name()} needs a kick kernel (gaussian_kicks, heavy_tailed_kicks, "
                           f"power_law_kicks), got {type(op).__name__}")
        if len(ctx.shape) != 1:
            raise RunError(f"rule.{self.plugin_name()}: walkers need lattice.shape: [N], got {list(ctx.shape)}")

    def setup(self, ctx, op):
        """Check the kernel and the lattice shape, draw the initial ``x`` uniform in (initial_lo, initial_hi) and add
        the ``x_min`` counters."""
        self._check(ctx, op)
        self.fn = compiled()
        self.rng = ctx.streams.compiled("rule")
        x = np.empty(ctx.n_sites, dtype=np.float64)
        self.fn["fill_uniform"](x, self.initial_lo, self.initial_hi, ctx.streams.compiled("initial"))
        ctx.state.add("x", x)
        ctx.state.counters.setdefault("xmin_sum", 0.0)
        ctx.state.counters.setdefault("xmin_events", 0)
        self.n = ctx.n_sites

    def distances(self, state):
        """The walkers' positions ``x`` (their distances to threshold)."""
        return state["x"]

    def mean_stress(self, state) -> float:
        """Walkers carry no stress; ``x_i = Σth − Σ_i`` with ``Σth = 1`` gives ``⟨Σ⟩ = 1 − ⟨x⟩``."""
        return 1.0 - float(np.mean(state["x"]))


class FreeWalkConfig(PluginConfig):
    """Scene options of the ``reinject_uniform`` rule."""
    name: Literal["reinject_uniform"] = "reinject_uniform"
    box: PositiveFloat = Field(1.0, description="walkers live in (0, box); leaving it they are absorbed")


class FreeWalk(WalkerRule):
    """Independent random walks in (0, box) with absorbing walls and uniform reinjection (paper
    section II, footnote 2). One event is one step of every walker: ``x_i += ξ_i``; a walker that
    leaves (0, box) is reinjected uniformly in (0, box). Initial ``x_i`` uniform. Event size: the
    number of walkers absorbed in the step."""

    Config = FreeWalkConfig

    def setup(self, ctx, op):
        """Set up the walkers in (0, box) and fix the kick law at ``M_N = 1``."""
        self.initial_hi = self.config.box
        super().setup(ctx, op)
        self.q = op.derived(1.0)
        self.kind = op.kind
        self.scratch = _Scratch(self.n)

    def relax(self, state, op, load):
        """Kick every walker once, reinject those that left (0, box) uniformly, and return the number absorbed as the
        event size."""
        n = free_kicks(self.fn, state["x"], self.kind, self.q, self.rng, 0.0, self.config.box, self.scratch)
        return Event(size=float(n), steps=1, duration=1.0, n_sites=int(n))


class ResetConfig(PluginConfig):
    """Scene options of the ``reset`` rule."""
    name: Literal["reset"] = "reset"
    box: PositiveFloat = Field(2.0, description="walkers live in (0, box): landing at x ≤ 0 or x ≥ box they are reinjected")
    x_reset: PositiveFloat = Field(1.0, description="reinjection point")

    @model_validator(mode="after")
    def _inside(self):
        if self.x_reset >= self.box:
            raise ValueError("x_reset must be inside (0, box)")
        return self


class Reset(WalkerRule):
    """N walkers with kicks (paper section II.A, figure 5): the triggered walker (the minimum, at 0
    after the driver's shift) is reinjected at ``x_reset``; then every walker gets an independent kick
    with the kernel's ``M_N``; walkers that land at ``x ≤ 0`` or ``x ≥ box`` are reinjected at
    ``x_reset`` without further kicks. With the ``extremal`` driver and ``shift: true`` this is the
    system with drift, with ``shift: false`` the one without. Initial ``x_i`` uniform in (0, box).
    Event size: walkers reinjected (the trigger included)."""

    Config = ResetConfig

    def setup(self, ctx, op):
        """Set up the walkers in (0, box) and their scratch buffers."""
        self.initial_hi = self.config.box
        super().setup(ctx, op)
        self.scratch = _Scratch(self.n)

    def relax(self, state, op, load):
        """Reinject the trigger at ``x_reset``, kick every walker with the current ``M_N``, reinject those that left
        (0, box), and return the number reinjected (the trigger included) as the event size."""
        c = state.counters
        c["xmin_sum"] += load.x_min
        c["xmin_events"] += 1
        m = op.m_n(load.x_min, state, self.n)
        q = op.derived(m)
        out = reset_kicks(self.fn, state["x"], load.trigger, op.kind, q, self.rng, self.config.x_reset,
                          self.config.box, self.scratch)
        return Event(size=float(out + 1), steps=1, duration=1.0, n_sites=int(out + 1), extra={"m_n": m})


# =========================================================================== drivers
class FreeWalkDriverConfig(PluginConfig):
    """Scene options of the ``free_walk`` driver."""
    name: Literal["free_walk"] = "free_walk"
    avalanches: PositiveInt = Field(1000, description="number of measured steps (every walker moves once per step)")
    transient: int = Field(1000, ge=0, description="steps discarded before measuring")


class FreeWalkDriver(Driver):
    """Free walk: nothing is loaded; each event is one step of every walker (rule ``reinject_uniform``).
    The first ``transient`` steps are not measured. ``x_min`` is reported for the observables."""

    Config = FreeWalkDriverConfig

    def steady(self, state):
        """Whether the first ``transient`` steps are done."""
        return state.counters["avalanches"] >= self.config.transient

    def load(self, state, rule):
        """A Load that loads nothing and triggers no walker, reporting the current ``x_min``."""
        x = rule.distances(state)
        return Load(amount=0.0, trigger=-1, steady=self.steady(state), x_min=float(x.min()))


class ExtremalConfig(PluginConfig):
    """Scene options of the ``extremal`` driver."""
    name: Literal["extremal"] = "extremal"
    shift: bool = Field(True, description="true: shift every x_i by −x_min (global drift); false: no shift")
    avalanches: PositiveInt = Field(10_000, description="number of measured events")
    transient: int = Field(10_000, ge=0, description="events discarded before measuring")


class Extremal(Driver):
    """Extremal driving of walker systems (paper section II.A): find the minimum ``x_min`` and its
    walker ``k``; with ``shift`` subtract ``x_min`` from every ``x_i`` (the global drift; counter
    ``strain`` += x_min), without it leave them; then the rule yields walker ``k``. The first
    ``transient`` events are not measured."""

    Config = ExtremalConfig

    def setup(self, ctx, rule, op):
        """Refuse a rule that is not a walker rule."""
        if not isinstance(rule, WalkerRule):
            raise RunError(f"driver.extremal needs a walker rule (reset, reset_lin_wyart), got rule.{rule.plugin_name()}")

    def steady(self, state):
        """Whether the first ``transient`` events are done."""
        return state.counters["avalanches"] >= self.config.transient

    def load(self, state, rule):
        """Find the minimum walker, shift every ``x_i`` by ``−x_min`` if ``shift`` (adding it to ``strain``), and return
        the Load that triggers it."""
        x = state["x"]
        k = int(np.argmin(x))
        xm = float(x[k])
        if self.config.shift:
            x -= xm
            x[k] = 0.0
            state.counters["strain"] += xm
        return Load(amount=xm if self.config.shift else 0.0, trigger=k, steady=self.steady(state), x_min=xm)
