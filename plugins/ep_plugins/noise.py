"""Mechanical noise on test sites (paper: "Effective mechanical noise of an interacting system and the
P(x) distribution"; docs/physics.md, section 4) and its random-walk analysis (docs/mechanical_noise.md).

The noise felt by site i is the stress it received from plastic activity elsewhere:

    noise_i = Σ_i − Σ(0)_i − γ + g0 ε_i = Σ_{j≠i} G_ij ε_j      (Σ = Σ(0) + γ + G ∗ ε, G_ii = −g0)

recorded after every measured avalanche for a fixed set of test sites. Seen as a walk in the avalanche
index n it is a Lévy flight: its Hurst exponent H is measured from the scaling of the *median* absolute
displacement ``med |noise(n+k) − noise(n)| ~ k^H`` (exact for any stable walk, Brownian or Lévy, and
insensitive to the heavy tail that makes the mean square displacement scale as k whatever μ), and the
tail of the single-avalanche kicks ``P(|ξ|) ~ |ξ|^{-(1+μ)}`` by the Hill estimator.
"""
from __future__ import annotations

import json
import math
from typing import Literal, Union

import numpy as np
from pydantic import Field, NonNegativeInt, PositiveInt, field_validator

from epframework.api import Observable, PluginConfig, RunError, kernel_kappa, pinned_sites
from epframework.api import spread_sites as _spread_sites

DATASET = "noise_{:03d}"  # one 1-d resizable dataset per test site, in the order of ``sites``


# --------------------------------------------------------------------------- test sites
def spread_sites(shape: tuple[int, ...], count: int) -> np.ndarray:
    """``count`` distinct flat site indices spread over the lattice (the core's rank-1 lattice rule,
    :func:`epframework.api.spread_sites`, the same set ``lattice.pinned: count`` pins)."""
    try:
        return _spread_sites(shape, count)
    except ValueError as e:
        raise RunError(f"observables.mechanical_noise.sites: {e}") from None


# --------------------------------------------------------------------------- analysis (plain numpy)
def lags_for(n: int, max_fraction: float = 0.1, count: int = 16) -> np.ndarray:
    """Log-spaced integer lags from 1 to ``max_fraction · n`` (at least 1)."""
    kmax = max(1, int(n * max_fraction))
    return np.unique(np.round(np.logspace(0.0, math.log10(kmax), count)).astype(np.int64))


def displacement_stats(series: np.ndarray, lags: np.ndarray) -> dict[str, np.ndarray]:
    """For walks ``series`` (shape (sites, n)): median and mean absolute displacement and mean squared
    displacement at each lag, pooled over sites and start times."""
    x = np.atleast_2d(np.asarray(series, dtype=np.float64))
    med, mad, msd = [], [], []
    for k in lags:
        d = np.abs(x[:, k:] - x[:, :-k]).ravel()
        med.append(np.median(d))
        mad.append(d.mean())
        msd.append(np.mean(d * d))
    return {"lags": np.asarray(lags), "median": np.asarray(med), "mean_abs": np.asarray(mad), "msd": np.asarray(msd)}


def _slope(lags, y) -> float:
    ok = y > 0
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(lags[ok]), np.log(y[ok]), 1)[0])


def _window(lags, lag_min, lag_max):
    keep = (lags >= lag_min) & ((lags <= lag_max) if lag_max else True)
    return lags[keep]


def hurst(series: np.ndarray, blocks: int = 8, max_fraction: float = 0.1, lag_min: int = 1,
          lag_max: int = 0) -> dict[str, float]:
    """Hurst exponent of walks ``series`` (shape (sites, n) or (n,)) in their index.

    ``hurst``: slope of log median|Δ_k| against log k, pooled over sites, log-spaced lags from 1 to
    ``max_fraction``·n kept within [``lag_min``, ``lag_max``] (``lag_max`` 0: no upper limit);
    ``hurst_err``: standard error of the same estimate over ``blocks`` consecutive time blocks (lags up
    to ``max_fraction`` of a block); ``hurst_mean_abs`` and ``hurst_msd``: the mean-absolute and
    (half the) mean-square slopes over the same lags, for comparison (for a Lévy flight of index μ the
    first is 1/μ only for μ > 1 and slowly, the second goes to 1/2 whatever μ)."""
    x = np.atleast_2d(np.asarray(series, dtype=np.float64))
    n = x.shape[1]
    out = {"hurst": float("nan"), "hurst_err": float("nan"), "hurst_mean_abs": float("nan"),
           "hurst_msd": float("nan"), "fit_lag_max": 0, "blocks": 0}
    if n < 20:
        return out
    lags = _window(lags_for(n, max_fraction), lag_min, lag_max)
    if lags.size < 2:
        return out
    st = displacement_stats(x, lags)
    out.update(hurst=_slope(lags, st["median"]), hurst_mean_abs=_slope(lags, st["mean_abs"]),
               hurst_msd=0.5 * _slope(lags, st["msd"]), fit_lag_max=int(lags[-1]))
    nb = n // blocks
    if blocks >= 2 and nb >= 20:
        bl = _window(lags_for(nb, max_fraction), lag_min, lag_max)
        hs = [] if bl.size < 2 else [_slope(bl, displacement_stats(x[:, b * nb:(b + 1) * nb], bl)["median"]) for b in range(blocks)]
        hs = np.asarray([h for h in hs if math.isfinite(h)])
        if hs.size >= 2:
            out["hurst_err"] = float(hs.std(ddof=1) / math.sqrt(hs.size))
            out["blocks"] = int(hs.size)
    return out


def hill_tail(values: np.ndarray, fraction: float = 0.02, min_tail: int = 20) -> dict[str, float]:
    """Hill estimate of μ in ``P(|ξ| > t) ~ t^{-μ}`` (density ``|ξ|^{-(1+μ)}``) from the largest
    ``fraction`` of the ``|values|``; ``mu_err = μ/√k`` is its asymptotic error for k independent values
    (kicks of different sites in one avalanche are correlated: a lower bound)."""
    a = np.sort(np.abs(np.asarray(values, dtype=np.float64)))[::-1]
    a = a[a > 0]
    k = int(a.size * fraction)
    if k < min_tail:
        return {"mu": float("nan"), "mu_err": float("nan"), "tail_count": int(k)}
    mu = 1.0 / float(np.mean(np.log(a[:k] / a[k])))
    return {"mu": mu, "mu_err": mu / math.sqrt(k), "tail_count": k, "tail_from": float(a[k])}


def detrend(x: np.ndarray) -> tuple[np.ndarray, float]:
    """The walks minus their mean drift: ``x(n) − n <ξ>`` with ``<ξ>`` the mean kick pooled over sites."""
    x = np.atleast_2d(np.asarray(x, dtype=np.float64))
    v = float(np.mean(np.diff(x, axis=1))) if x.shape[1] > 1 else 0.0
    return x - v * np.arange(x.shape[1]), v


def analyse(series: np.ndarray, lattice_mean: np.ndarray | None = None, lag_min: int = 1,
            lag_max: int = 0) -> dict[str, object]:
    """Everything ``summarize`` reports, from the (sites, n) array of recorded noise (and the lattice
    average of the noise after each avalanche, when recorded).

    The noise drifts: every avalanche adds ``(g0 − κ) S/N`` to the lattice average (the load γ, not
    part of the noise, compensates it). ``hurst`` is measured on the walk minus its mean drift
    (``drift``: the mean kick); ``hurst_raw`` without detrending (→ 1 at lags where the drift
    dominates); ``hurst_relative`` on ``noise − lattice average`` (no uniform part at all)."""
    x = np.atleast_2d(np.asarray(series, dtype=np.float64))
    out: dict[str, object] = {"sites": int(x.shape[0]), "count": int(x.shape[1])}
    if x.shape[1] < 2:
        return out
    raw = x
    x, out["drift"] = detrend(raw)
    win = {"lag_min": lag_min, "lag_max": lag_max}
    out.update(hurst(x, **win))
    out["hurst_raw"] = hurst(raw, blocks=1, **win)["hurst"]
    # effective exponents: displacement statistics at log-spaced lags up to n/4 (for plots)
    sc = displacement_stats(x, lags_for(x.shape[1], 0.25, 24))
    out["scaling"] = {k: v.tolist() for k, v in sc.items()}
    if lattice_mean is not None and np.size(lattice_mean) >= x.shape[1]:
        rel = raw - np.asarray(lattice_mean, dtype=np.float64)[None, : x.shape[1]]
        hr = hurst(rel, **win)
        out["hurst_relative"], out["hurst_relative_err"] = hr["hurst"], hr["hurst_err"]
    # spread of the per-site estimates (sites feel the same avalanches: not independent)
    per = [hurst(s, blocks=1, **win)["hurst"] for s in x]
    per = np.asarray([h for h in per if math.isfinite(h)])
    if per.size >= 2:
        out["hurst_sites_std"] = float(per.std(ddof=1))
    kicks = np.diff(x, axis=1).ravel()
    out["kick_std"] = float(kicks.std())
    out["kick_median_abs"] = float(np.median(np.abs(kicks)))
    tail = hill_tail(kicks)
    out["kick_tail_mu"], out["kick_tail_mu_err"], out["kick_tail_count"] = tail["mu"], tail["mu_err"], tail["tail_count"]
    out["mu_from_hurst"] = 1.0 / out["hurst"] if out.get("hurst") else float("nan")
    a = np.abs(kicks)
    a = a[a > 0]
    if a.size:
        edges = np.logspace(math.log10(a.min()), math.log10(a.max()) + 1e-12, 31)
        c, _ = np.histogram(a, edges)
        out["kick_histogram"] = {"edges": edges.tolist(), "density": (c / (a.size * np.diff(edges))).tolist()}
    return {k: v for k, v in out.items() if not (isinstance(v, float) and not math.isfinite(v))}


# --------------------------------------------------------------------------- observable
class MechanicalNoiseConfig(PluginConfig):
    """Scene section of the ``mechanical_noise`` observable."""
    name: Literal["mechanical_noise"] = "mechanical_noise"
    sites: Union[PositiveInt, list[int], Literal["pinned"]] = Field(
        16, description="test sites: a count (spread over the lattice), an explicit list of flat site indices, or "
        "'pinned': the sites of lattice.pinned, kept from yielding (their stress follows the kicks only)")

    lag_min: PositiveInt = Field(1, description="analysis: smallest lag (avalanches) of the Hurst fit")
    lag_max: NonNegativeInt = Field(
        0, description="analysis: largest lag of the Hurst fit (0: a tenth of the series, or of a block for the error)")

    @field_validator("sites")
    @classmethod
    def _distinct(cls, v):
        if isinstance(v, list):
            if not v:
                raise ValueError("give at least one site")
            if len(set(v)) != len(v):
                raise ValueError("sites must be distinct")
            if min(v) < 0:
                raise ValueError("site indices must be ≥ 0")
        return v


class MechanicalNoise(Observable):
    """Mechanical noise ``Σ_{j≠i} G_ij ε_j = Σ_i − Σ(0)_i − γ + g0 ε_i`` on test sites after each
    measured avalanche. Datasets: ``sites`` (int64 flat indices) and one series ``noise_000``,
    ``noise_001``, ... per site (1-d, resizable), ``lattice_mean`` (the noise averaged over all sites,
    ``(g0 − κ)<ε>``), attrs ``g0``, ``kappa``. Needs the state arrays ``sigma``, ``sigma0``, ``eps``
    and the operator's ``g0`` (the Picard lattice rule). Summary: Hurst exponent of the walk (median
    absolute displacement, block error bar), kick tail exponent (Hill), see :func:`analyse`."""

    Config = MechanicalNoiseConfig
    needs = ("sigma", "sigma0", "eps")

    def start(self, ctx, rec):
        """Choose the test sites and declare the datasets."""
        super().start(ctx, rec)
        missing = [k for k in ("sigma", "sigma0", "eps") if k not in ctx.state]
        g0 = getattr(ctx.op, "g0", None)
        if missing or g0 is None:
            what = ", ".join(f"state array {k!r}" for k in missing) + (", " if missing and g0 is None else "") + \
                ("the operator's g0 (a lattice kernel)" if g0 is None else "")
            raise RunError(f"observables.mechanical_noise needs {what}: the rule "
                           f"{type(ctx.rule).__name__} does not provide it (use rule picard)")
        self.kappa = kernel_kappa(ctx.op) or 0.0
        n = ctx.n_sites
        s = self.config.sites
        if s == "pinned":
            sites = pinned_sites(ctx.shape, ctx.lattice.pinned)
            if not sites.size:
                raise RunError("observables.mechanical_noise.sites: 'pinned' needs pinned sites (lattice.pinned)")
        else:
            sites = spread_sites(ctx.shape, s) if isinstance(s, int) else np.asarray(s, dtype=np.int64)
        if sites.max() >= n:
            raise RunError(f"observables.mechanical_noise.sites: site {int(sites.max())} outside the lattice of {n} sites")
        self.sites = sites
        self.g0 = float(g0)
        self.names = [DATASET.format(k) for k in range(sites.size)]
        rec.describe("sites", "1", "flat indices of the test sites", ("test_site",))
        for k, name in enumerate(self.names):
            rec.describe(name, "mu", f"mechanical noise Σ_(j≠i) G_ij ε_j on test site {int(sites[k])} after the avalanche")
        rec.describe("lattice_mean", "mu", "the mechanical noise averaged over all sites, (g0 − κ)<ε>")
        rec.write("sites", sites)
        rec.group.attrs["g0"] = self.g0
        rec.group.attrs["kappa"] = self.kappa
        rec.group.attrs["pinned"] = bool(np.isin(sites, pinned_sites(ctx.shape, ctx.lattice.pinned)).all())

    def values(self, state) -> np.ndarray:
        """The current noise on the test sites (float64; reads the state only)."""
        i = self.sites
        return (state["sigma"][i].astype(np.float64) - state["sigma0"][i].astype(np.float64)
                - float(state.counters["strain"]) + self.g0 * state["eps"][i])

    def after_avalanche(self, state, load, event):
        """Record the noise on every test site and its lattice mean."""
        for name, v in zip(self.names, self.values(state), strict=True):
            self.rec.append(name, float(v))
        # lattice average of the noise: mean_j (G ∗ ε)_j + g0 <ε> = (g0 − κ) <ε>
        self.rec.append("lattice_mean", (self.g0 - self.kappa) * float(np.mean(state["eps"])))

    # no accumulators: the recorded values are functions of the state (state_dict stays empty)

    @staticmethod
    def series(group) -> np.ndarray:
        """The recorded noise as a (sites, n) array."""
        names = sorted(k for k in group.keys() if k.startswith("noise_"))
        if not names:
            return np.zeros((0, 0))
        arrs = [np.asarray(group[k][()], dtype=np.float64) for k in names]
        n = min(a.size for a in arrs)
        return np.stack([a[:n] for a in arrs])

    @classmethod
    def summarize(cls, group):
        """Hurst exponent and kick tail exponent of the recorded noise (see :func:`analyse`)."""
        x = cls.series(group)
        if x.size == 0:
            return {"count": 0}
        m = np.asarray(group["lattice_mean"][()]) if "lattice_mean" in group else None
        cfg = json.loads(group.attrs.get("config", "{}"))
        return analyse(x, m, lag_min=int(cfg.get("lag_min", 1)), lag_max=int(cfg.get("lag_max", 0)))

    @classmethod
    def merge(cls, groups):
        """Realizations continue one another: each series is shifted to start where the previous one
        ended (one zero kick per junction), so the walk has no artificial jumps."""
        sites = np.asarray(groups[0]["sites"][()])
        for g in groups[1:]:
            if not np.array_equal(sites, g["sites"][()]):
                raise ValueError("mechanical_noise: cannot merge runs with different test sites")
        out: dict[str, np.ndarray] = {"sites": sites}
        for k in (k for k in groups[0].keys() if k.startswith("noise_") or k == "lattice_mean"):
            parts, last = [], 0.0
            for g in groups:
                a = np.asarray(g[k][()], dtype=np.float64)
                if a.size:
                    parts.append(a - a[0] + last)
                    last = parts[-1][-1]
            out[k] = np.concatenate(parts) if parts else np.zeros(0)
        return out
