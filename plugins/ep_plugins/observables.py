"""Observables shared by every system: x_min, P(x), avalanches, stress–strain."""
from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field, PositiveFloat, PositiveInt, model_serializer, model_validator

from epframework.api import (
    FSS_HISTOGRAM,
    FSS_SIZES,
    FSS_STRESS,
    FSS_XMIN,
    Curve,
    Observable,
    PlotSpec,
    PluginConfig,
    analysis,
    kernel_kappa,
    pinned_sites,
)

from ._histogram_loops import histogram_pass, log_table

_UINT = {4: np.uint32, 8: np.uint64}


def geometric_centres(edges: np.ndarray) -> np.ndarray:
    """``sqrt(e_k e_{k+1})`` of increasing positive edges; where the product overflows or underflows (edges near
    1e±300) as ``sqrt(e_k) sqrt(e_{k+1})``, so that every centre is finite and inside its bin."""
    e = np.asarray(edges, dtype=np.float64)
    with np.errstate(over="ignore", under="ignore"):
        c = np.sqrt(e[1:] * e[:-1])
    bad = ~np.isfinite(c) | (c <= e[:-1])
    c[bad] = np.sqrt(e[1:][bad]) * np.sqrt(e[:-1][bad])
    return c


def _series(group, name, mask=None):
    """A stored 1-d series (empty when absent), optionally masked."""
    if name not in group:
        return np.zeros(0)
    x = np.asarray(group[name][()])
    return x if mask is None else x[mask]


def _units(group, name, default):
    """The ``units`` attribute of a stored dataset (``default`` for files without descriptions)."""
    u = group[name].attrs.get("units", default) if name in group else default
    u = u.decode() if isinstance(u, bytes) else str(u)
    return default if u == "unknown" else u


def _index(group, n):
    """The avalanche number of each of the ``n`` rows of a per-event series (0, 1, ... in older files)."""
    idx = _series(group, "avalanche")
    return idx if idx.size == n else np.arange(n)


# --------------------------------------------------------------------------- x_min
class XMinConfig(PluginConfig):
    """Scene section of the ``xmin`` observable."""
    name: Literal["xmin"] = "xmin"


class XMin(Observable):
    """``x_min = min_i x_i`` of the stable configuration before each measured load (stored as the
    dataset ``x_min``, which the views call ``xmin``, as the summaries and tables do). Summary: mean,
    block-averaged sem, count, and 10 block means to judge stationarity."""

    Config = XMinConfig
    reads_stress = False  # the load's x_min
    view_names = {"x_min": "xmin"}
    summary_labels = {"mean": ("⟨x_min⟩", "mu")}

    def start(self, ctx, rec):
        """Declare the dataset ``x_min``."""
        super().start(ctx, rec)
        rec.describe("x_min", "mu", "x_min = min_i x_i of the stable configuration before the load")

    def after_load(self, state, load):
        """Record ``x_min`` of the configuration about to be loaded."""
        self.rec.append("x_min", load.x_min)

    @classmethod
    def fss_inputs(cls, data):
        """The ``x_min`` series."""
        return {FSS_XMIN: np.asarray(data["x_min"][()], dtype=np.float64)} if "x_min" in data else {}

    @classmethod
    def plots(cls, group):
        """The ``x_min`` series against the avalanche number, with its mean."""
        x = _series(group, "x_min")
        if not x.size:
            return []
        m = analysis.mean_sem(x)
        return [PlotSpec(title="$x_{\\min}$ series", x="\\mathrm{avalanche}", y="x_{\\min}",
                         y_units=_units(group, "x_min", "mu"), yscale="log" if np.all(x > 0) else "linear",
                         curves=[Curve(_index(group, x.size), x, style="line", label=f"{x.size} measured avalanches"),
                                 Curve(_index(group, x.size)[[0, -1]], np.full(2, m["mean"]), style="line",
                                       label=f"$\\langle x_{{\\min}}\\rangle = {m['mean']:.4g} \\pm {m['sem']:.2g}$")])]

    @classmethod
    def summarize(cls, group):
        """Mean, block-averaged standard error, count and 10 block means of ``x_min``."""
        x = _series(group, "x_min")
        out = analysis.mean_sem(x)
        out["block_means"] = analysis.block_means(x)
        return out


# --------------------------------------------------------------------------- P(x)
class DistanceHistogramConfig(PluginConfig):
    """Scene section of the ``distance_histogram`` observable."""
    name: Literal["distance_histogram"] = "distance_histogram"
    log_min: PositiveFloat = Field(1e-6, description="lowest edge of the log-spaced bins")
    log_max: PositiveFloat = Field(10.0, description="highest edge of the log-spaced bins")
    bins_per_decade: PositiveInt = Field(20, description="log bins per decade of x")
    lin_max: PositiveFloat = Field(2.5, description="linear bins cover [0, lin_max]")
    lin_bins: PositiveInt = 250
    every: PositiveInt = Field(1, description="histogram every k-th measured event")
    side: Literal["loading", "nearest"] = Field("loading", description="two-sided rules: which distance x_i is "
                                                "histogrammed; loading: to the threshold the load moves the stress "
                                                "toward (Σth⁺ − Σ_i while the strain rises, Σth⁻ + Σ_i while it falls: "
                                                "the driver's loading_direction); nearest: min of the two. One-sided "
                                                "rules: Σth − Σ_i either way")

    @model_serializer(mode="wrap")
    def _without_default_side(self, handler):
        """Leave ``side: loading`` out of the stored scene, so scenes are stored as before."""
        d = handler(self)
        if isinstance(d, dict) and d.get("side") == "loading":
            del d["side"]
        return d

    @model_validator(mode="after")
    def _range(self):
        if self.log_min >= self.log_max:
            raise ValueError("log_min must be below log_max")
        return self


class DistanceHistogram(Observable):
    """Histogram of all ``x_i`` after each measured avalanche, on log-spaced and on linear bins. Under a
    two-sided rule ``x_i`` is the distance in the direction of loading (``side: loading``: Σth⁺ − Σ_i or
    Σth⁻ + Σ_i, as the driver's :meth:`~epframework.interfaces.Driver.loading_direction` says) or to the
    nearer threshold (``side: nearest``).

    Datasets: ``log_edges``, ``log_counts``, ``lin_edges``, ``lin_counts`` and ``samples`` (the number
    of values histogrammed, those outside the bins included; sites of ``lattice.pinned``, at x = +∞, are
    not). A value falls in log bin k when ``log_edges[k] <= x < log_edges[k + 1]`` and in linear bin
    ``floor(x / width)``; both histograms are filled in one compiled pass over the distances. Densities are
    ``counts / (samples × width)``; realizations merge by adding counts and samples.
    """

    Config = DistanceHistogramConfig
    reads_stress = False  # through the rule's distances (which settle), every `every`-th avalanche
    pooled = ("log_edges", "log_counts", "lin_edges", "lin_counts", "samples", "log_bin", "lin_bin")

    def start(self, ctx, rec):
        """Set up the bins and declare the datasets."""
        super().start(ctx, rec)
        c = self.config
        self.distances = ctx.rule.distances
        self.two_sided = "threshold_minus" in ctx.state  # then the distance depends on the side (config.side)
        self.direction = getattr(ctx.driver, "loading_direction", None)
        # sites kept from yielding (lattice.pinned) have x = +∞: in no bin, and not counted as samples
        self.n_pinned = int(pinned_sites(ctx.shape, ctx.lattice.pinned).size) if ctx.lattice is not None else 0
        for kind in ("log", "lin"):
            rec.describe(f"{kind}_edges", "mu", f"edges of the {kind}arithmically spaced bins of x"
                         if kind == "log" else "edges of the linearly spaced bins of x", (f"{kind}_edges",))
            rec.describe(f"{kind}_counts", "count", f"number of x_i in each {kind} bin, all measured configurations",
                         (f"{kind}_bin",))
        rec.describe("log_bin", "mu", "geometric centre of each log bin", ("log_bin",))
        rec.describe("lin_bin", "mu", "centre of each linear bin", ("lin_bin",))
        rec.describe("samples", "count", "number of x_i histogrammed (those outside the bins included)", ("one",))
        self.lo = math.log10(c.log_min)
        decades = math.log10(c.log_max) - self.lo
        self.nlog = max(1, int(round(decades * c.bins_per_decade)))
        self.per = self.nlog / decades
        self.log_edges = np.logspace(self.lo, math.log10(c.log_max), self.nlog + 1)
        self.lin_edges = np.linspace(0.0, c.lin_max, c.lin_bins + 1)
        self.log_counts = np.zeros(self.nlog, dtype=np.int64)
        self.lin_counts = np.zeros(c.lin_bins, dtype=np.int64)
        self.samples = np.zeros(1, dtype=np.int64)
        self.seen = 0
        self._tables: dict = {}

    def after_avalanche(self, state, load, event):
        """Add the ``x_i`` of the stable configuration to the histograms."""
        self.seen += 1
        if (self.seen - 1) % self.config.every:
            return
        x = np.asarray(self.distances(state))
        if x.dtype not in (np.float32, np.float64):
            x = x.astype(np.float64)
        if self.two_sided:
            back = np.asarray(state["threshold_minus"] + state["sigma"], dtype=np.float64)  # loading backward
            if self.config.side == "nearest":
                x = np.minimum(x, back)
            elif self.direction is not None and self.direction(state) < 0:
                x = back
        self.samples[0] += x.size - self.n_pinned
        x = np.ascontiguousarray(x).reshape(-1)
        table = self._tables.get(x.dtype)
        if table is None:  # once per run and dtype: the log bins' lookup table (_histogram_loops.py)
            table = self._tables[x.dtype] = log_table(self.log_edges, x.dtype)
        tab, key0, shift = table
        histogram_pass(x, x.view(_UINT[x.itemsize]), self.log_edges, tab, key0, shift, self.log_counts,
                       self.config.lin_bins / self.config.lin_max, self.lin_counts)

    def finish(self, state):
        """Write the histograms."""
        self._write()

    def _write(self):
        for k in ("log_edges", "log_counts", "lin_edges", "lin_counts", "samples"):
            self.rec.write(k, getattr(self, k))
        # bin centres: the coordinates of the counts (geometric on the log bins)
        self.rec.write("log_bin", geometric_centres(self.log_edges))
        self.rec.write("lin_bin", 0.5 * (self.lin_edges[1:] + self.lin_edges[:-1]))

    def state_dict(self):
        """The counts so far (checkpointed)."""
        return {"log_counts": self.log_counts.copy(), "lin_counts": self.lin_counts.copy(),
                "samples": self.samples.copy(), "seen": np.array([self.seen])}

    def load_state_dict(self, d):
        """Put checkpointed counts back."""
        self.log_counts[:] = d["log_counts"]
        self.lin_counts[:] = d["lin_counts"]
        self.samples[:] = d["samples"]
        self.seen = int(d["seen"][0])

    @classmethod
    def summarize(cls, group):
        """The density P(x) on both binnings, with Poisson error bars on the log bins; the keys are the
        names of the xarray view (``log_edges``, ``P``, ``P_err``, ``lin_edges``, ``lin_P``)."""
        if "samples" not in group:
            return {}
        total = float(group["samples"][0])
        le, lc = group["log_edges"][()], group["log_counts"][()]
        ne, nc = group["lin_edges"][()], group["lin_counts"][()]
        # Poisson error of each bin (the histogram adds many correlated values: a lower bound)
        return {
            "samples": int(total),
            "log_edges": le.tolist(),
            "P": analysis.density(lc, le, total).tolist(),
            "P_err": analysis.density(np.sqrt(lc), le, total).tolist(),
            "lin_edges": ne.tolist(),
            "lin_P": analysis.density(nc, ne, total).tolist(),
        }

    @classmethod
    def plots(cls, group):
        """P(x) on the log bins with Poisson error bars (a lower bound: the x_i are correlated), ⟨x_min⟩ marked."""
        if not all(k in group for k in ("log_edges", "log_counts", "samples")):
            return []
        total = float(group["samples"][0])
        le, lc = group["log_edges"][()], group["log_counts"][()]
        p = analysis.density(lc, le, total)
        err = analysis.density(np.sqrt(lc), le, total)
        empty = int(np.sum(lc == 0))
        du = _units(group, "log_edges", "mu")
        return [PlotSpec(title="$P(x)$, distance to threshold", x="x", y="P(x)", x_units=du,
                         y_units=f"1/{du}" if du != "1" else "1", xscale="log", yscale="log",
                         curves=[Curve(np.sqrt(le[1:] * le[:-1])[lc > 0], p[lc > 0], err[lc > 0], style="steps",
                                       label=f"{int(lc.sum())} of {int(total)} values, {int((lc > 0).sum())} bins"
                                       + (f"\n{empty} empty bins not shown" if empty else ""))],
                         mark_means=(FSS_XMIN,), note="error bars: Poisson (a lower bound)")]

    @classmethod
    def fss_inputs(cls, data):
        """The log-binned histogram ``(log_edges, log_counts, samples)`` once it is written (at the end)."""
        if not all(k in data for k in ("log_edges", "log_counts", "samples")):
            return {}
        return {FSS_HISTOGRAM: (np.asarray(data["log_edges"][()]), np.asarray(data["log_counts"][()]),
                                np.asarray(data["samples"][()]))}

    @classmethod
    def xarray_variables(cls, group):
        """The counts on their bin centres (coordinates ``log_bin``, ``lin_bin``: values of x, labelled
        ``x`` for plots), the edges, the density ``P`` with its Poisson error ``P_err`` on the log bins and
        ``lin_P`` on the linear bins."""
        if "log_counts" not in group or "samples" not in group:
            return {}
        import xarray as xr

        def meta(ds):
            return {k: str(ds.attrs[k]) for k in ("units", "description") if k in ds.attrs} or \
                {"units": "unknown", "description": f"{ds.name} (file without descriptions)"}

        total = float(group["samples"][0])
        out = {"log_bin": None, "lin_bin": None}
        for kind in ("log", "lin"):
            edges, counts = group[f"{kind}_edges"][()], group[f"{kind}_counts"][()]
            centre = geometric_centres(edges) if kind == "log" else 0.5 * (edges[1:] + edges[:-1])
            coords = {f"{kind}_bin": (f"{kind}_bin", centre, {"units": "mu", "long_name": "x",
                                                              "description": f"x = Σth − Σ at the centre of the {kind} bins"})}
            out[f"{kind}_counts"] = xr.DataArray(counts, dims=(f"{kind}_bin",), coords=coords,
                                                 attrs=meta(group[f"{kind}_counts"]))
            out[f"{kind}_edges"] = xr.DataArray(edges, dims=(f"{kind}_edge",), attrs=meta(group[f"{kind}_edges"]))
        le, lc = group["log_edges"][()], group["log_counts"][()]
        c = {"log_bin": out["log_counts"].log_bin}
        out["P"] = xr.DataArray(analysis.density(lc, le, total), dims=("log_bin",), coords=c, attrs={
            "units": "1/mu", "description": "P(x): density of the x_i on the log bins (all measured configurations)"})
        out["P_err"] = xr.DataArray(analysis.density(np.sqrt(lc), le, total), dims=("log_bin",), coords=c, attrs={
            "units": "1/mu", "description": "Poisson error of P(x) (a lower bound: the x_i are correlated)"})
        ne, nc = group["lin_edges"][()], group["lin_counts"][()]
        out["lin_P"] = xr.DataArray(analysis.density(nc, ne, total), dims=("lin_bin",),
                                    coords={"lin_bin": out["lin_counts"].lin_bin}, attrs={
            "units": "1/mu", "description": "P(x): density of the x_i on the linear bins (all measured configurations)"})
        return out

    @classmethod
    def merge(cls, groups):
        """Add the counts and samples of several runs (same bins: edges equal to round-off, since
        ``np.logspace`` can differ by an ulp between machines and numpy builds; the first run's edges
        are kept)."""
        out = {k: np.asarray(groups[0][k][()]) for k in ("log_edges", "lin_edges")}
        for g in groups[1:]:
            for k in ("log_edges", "lin_edges"):
                e = np.asarray(g[k][()])
                if e.shape != out[k].shape or not np.allclose(e, out[k], rtol=1e-12, atol=0.0):
                    raise ValueError(f"distance_histogram: cannot merge runs with different {k}")
        for k in ("log_counts", "lin_counts", "samples"):
            out[k] = sum(np.asarray(g[k][()]) for g in groups)
        return out


# --------------------------------------------------------------------------- avalanches
class AvalanchesConfig(PluginConfig):
    """Scene section of the ``avalanches`` observable."""
    name: Literal["avalanches"] = "avalanches"


class Avalanches(Observable):
    """Per measured avalanche: ``size`` (S = Σ_i ε_i accumulated), ``steps``, ``duration`` and
    ``n_sites`` (distinct sites that yielded). The group's attributes ``n_sites_total`` and ``kappa``
    give the steady-state identity ``⟨x_min⟩ = κ ⟨S⟩ / N`` in the summary. Rules whose ``size`` is not the
    plastic strain (``event_driven``: the number of failures) give it as ``extra["plastic_strain"]``;
    it is then recorded as ``plastic_strain`` and used for the identity."""

    Config = AvalanchesConfig
    reads_stress = False  # the event
    pooled = ("size",)
    summary_labels = {"kappa_size_over_n": ("κ⟨S⟩/N (= ⟨x_min⟩ in the steady state)", "mu")}

    def start(self, ctx, rec):
        """Store ``n_sites_total`` and ``kappa``; declare the datasets."""
        super().start(ctx, rec)
        rec.describe("size", "1", "avalanche size S = Σ_i Δε_i (event-driven rule: number of failures)")
        rec.describe("steps", "count", "integration steps (or failures, sweeps) of the avalanche")
        rec.describe("duration", "tau", "duration of the avalanche (steps × dt, or steps for event-driven rules)")
        rec.describe("n_sites", "count", "distinct sites that yielded during the avalanche")
        rec.describe("plastic_strain", "1", "plastic strain Σ dσ of the avalanche (rules whose size is not it)")
        rec.group.attrs["n_sites_total"] = ctx.n_sites
        kappa = kernel_kappa(ctx.op)
        if kappa is not None:
            rec.group.attrs["kappa"] = kappa

    def after_avalanche(self, state, load, event):
        """Record size, steps, duration and sites of the avalanche."""
        r = self.rec
        r.append("size", event.size)
        r.append("steps", event.steps, np.int64)
        r.append("duration", event.duration)
        r.append("n_sites", event.n_sites, np.int64)
        ps = event.extra.get("plastic_strain")
        if ps is not None:
            r.append("plastic_strain", ps)

    @classmethod
    def plots(cls, group):
        """P(S), the density of avalanche sizes on log bins (8 per decade), with Poisson error bars."""
        s = _series(group, "size")
        pos = s[s > 0]
        if pos.size < 2 or pos.min() == pos.max():
            return []
        lo, hi = np.log10(pos.min()), np.log10(pos.max())
        edges = np.logspace(lo, hi + 1e-9, max(2, int(np.ceil((hi - lo) * 8))) + 1)
        c, _ = np.histogram(pos, edges)
        w = np.diff(edges) * s.size
        ok = c > 0
        label = f"{s.size} avalanches" + (f"\n{s.size - pos.size} of size 0 not shown" if pos.size < s.size else "") \
            + (f"\n{int((~ok).sum())} empty bins not shown" if not ok.all() else "")
        return [PlotSpec(title="$P(S)$, avalanche sizes", x="S", y="P(S)", x_units=_units(group, "size", "1"),
                         xscale="log", yscale="log",
                         curves=[Curve(np.sqrt(edges[:-1] * edges[1:])[ok], (c / w)[ok], (np.sqrt(c) / w)[ok],
                                       style="steps", label=label)], note="error bars: Poisson")]

    @classmethod
    def fss_inputs(cls, data):
        """The avalanche sizes."""
        return {FSS_SIZES: np.asarray(data["size"][()], dtype=np.float64)} if "size" in data else {}

    @classmethod
    def summarize(cls, group):
        """Mean size (with error), duration and sites, and the identity ``κ<S>/N`` (= ``<x_min>``)."""
        s = _series(group, "size")
        out = {"count": int(s.size), "size_mean": float(s.mean()) if s.size else float("nan"),
               "size_sem": analysis.block_sem(s)}
        for k in ("duration", "n_sites"):
            v = _series(group, k)
            out[f"{k}_mean"] = float(v.mean()) if v.size else float("nan")
            out[f"{k}_sem"] = analysis.block_sem(v)
        if "kappa" in group.attrs and s.size:
            f = float(group.attrs["kappa"]) / float(group.attrs["n_sites_total"])
            if "plastic_strain" in group:
                p = _series(group, "plastic_strain")
                out["plastic_strain_mean"] = float(p.mean())
                out["plastic_strain_sem"] = analysis.block_sem(p)
                out["kappa_size_over_n"] = {"mean": f * float(p.mean()), "sem": f * analysis.block_sem(p)}
            else:
                out["kappa_size_over_n"] = {"mean": f * out["size_mean"], "sem": f * out["size_sem"]}
        return out


# --------------------------------------------------------------------------- stress
class StressConfig(PluginConfig):
    """Scene section of the ``stress`` observable."""
    name: Literal["stress"] = "stress"


class Stress(Observable):
    """Stress–strain curve over the whole run, transient included: per avalanche the loaded strain
    ``strain``, the mean stress after the load ``stress_loaded`` and after the avalanche ``stress``,
    and ``steady`` (1 for measured avalanches). Summary statistics use the steady part only."""

    Config = StressConfig
    reads_stress = False  # the rule's mean_stress
    steady_only = False
    summary_labels = {"mean": ("⟨Σ⟩", "mu")}

    def start(self, ctx, rec):
        """Keep the rule (it defines the mean stress); declare the datasets."""
        super().start(ctx, rec)
        rec.describe("strain", "1", "loaded strain Σ Δγ after the load")
        rec.describe("stress_loaded", "mu", "mean stress after the load, before the avalanche")
        rec.describe("stress", "mu", "mean stress after the avalanche")
        rec.describe("steady", "1", "1 for measured (steady-state) avalanches, 0 in the transient")
        self.rule = ctx.rule  # the rule says what the mean stress is (walkers: 1 − <x>)

    def after_load(self, state, load):
        """Record the strain and the stress after the load."""
        self.rec.append("strain", state.counters["strain"])
        self.rec.append("stress_loaded", self.rule.mean_stress(state))
        self.rec.append("steady", load.steady, np.uint8)

    def after_avalanche(self, state, load, event):
        """Record the stress after the avalanche."""
        self.rec.append("stress", self.rule.mean_stress(state))

    @classmethod
    def plots(cls, group):
        """The stress–strain curve: the mean stress after each avalanche against the loaded strain, transient and
        steady state apart, with the steady mean."""
        st, s = _series(group, "strain"), _series(group, "stress")
        steady = _series(group, "steady").astype(bool)
        n = min(st.size, s.size, steady.size)
        if n == 0:
            return []
        st, s, steady = st[:n], s[:n], steady[:n]
        curves = []
        if (~steady).any():
            curves.append(Curve(st[~steady], s[~steady], style="line", label=f"transient ({int((~steady).sum())})"))
        if steady.any():
            m = analysis.mean_sem(s[steady])
            curves.append(Curve(st[steady], s[steady], style="line", label=f"steady ({int(steady.sum())})"))
            curves.append(Curve(st[steady][[0, -1]], np.full(2, m["mean"]), style="line",
                                label=f"steady mean $\\Sigma = {m['mean']:.4g} \\pm {m['sem']:.2g}$"))
        return [PlotSpec(title="stress–strain", x="\\gamma", y="\\Sigma", x_units=_units(group, "strain", "1"),
                         y_units=_units(group, "stress", "mu"), curves=curves,
                         note="mean stress after each avalanche")]

    @classmethod
    def fss_inputs(cls, data):
        """The mean stress after each measured avalanche (the flow stress's samples)."""
        if "stress" not in data or "steady" not in data:
            return {}
        sig = np.asarray(data["stress"][()], dtype=np.float64)
        steady = np.asarray(data["steady"][()]).astype(bool)
        return {FSS_STRESS: sig[steady]} if sig.size == steady.size else {}

    @classmethod
    def summarize(cls, group):
        """Mean steady-state stress (with error), total strain, transient length."""
        steady = _series(group, "steady").astype(bool)
        s = _series(group, "stress")
        n = min(s.size, steady.size)
        out = analysis.mean_sem(s[:n][steady[:n]])
        st = _series(group, "strain")
        out["strain_total"] = float(st[-1]) if st.size else 0.0
        out["transient_avalanches"] = int((~steady).sum())
        return out
