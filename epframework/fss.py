"""Finite-size-scaling analysis of a sweep (PHYSICS.md §4): ``<x_min>``, the plateau ``P0``,
``P(<x_min>)``, θ, and their scaling with N, with error bars.

Definitions (per run, from the stored histogram and series):

- ``xmin``: mean of ``x_min`` with its block-averaged sem;
- ``P0``: the density of ``x_i`` pooled over ``x ∈ [p0_window[0], p0_window[1]] × <x_min>`` (the plateau
  lies below ``<x_min>``; default 0.05–0.5);
- ``P_xmin``: the density pooled over ``x ∈ [<x_min>/√2, √2 <x_min>]``;
- ``theta``: slope of ``log P`` against ``log x`` over ``theta_range`` (default ``[10 <x_min>, 0.1]``);
- ``xmin_drift``: (mean of the last 3 − mean of the first 3 of 10 blocks of ``x_min``) / ``<x_min>``;
  per size ``xmin_drift_max`` and ``xmin_seed_chi2``, the reduced χ² of the seeds' ``<x_min>`` about
  their mean: values ≫ 1 say the seeds disagree beyond their error bars (transient not over);
- per size, values are averaged over seeds; the error is the spread between seeds (std/√n) when there
  are at least 2, else the single run's error (block sem for ``x_min``, Poisson for the densities —
  a lower bound, see docs/statistics.md).
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .analysis import block_means, block_sem, fit_power_law
from .storage import read_run


def _window(edges: np.ndarray, counts: np.ndarray, samples: float, lo: float, hi: float) -> tuple[float, float]:
    """Pooled density over the bins whose geometric centre lies in [lo, hi], with its Poisson error."""
    centre = np.sqrt(edges[:-1] * edges[1:])
    sel = (centre >= lo) & (centre <= hi)
    if not sel.any():
        return float("nan"), float("nan")
    c = float(counts[sel].sum())
    w = float((edges[1:] - edges[:-1])[sel].sum())
    return c / (samples * w), math.sqrt(max(c, 1.0)) / (samples * w)


def run_metrics(path: str | Path, p0_window: tuple[float, float] = (0.05, 0.5),
                theta_range: tuple[float, float] | None = None) -> dict[str, Any]:
    with read_run(path) as f:
        scene = json.loads(f.attrs["scene"])
        shape = scene["lattice"]["shape"]
        x = f["observables/xmin/x_min"][()]
        h = f["observables/distance_histogram"]
        edges, counts, samples = h["log_edges"][()], h["log_counts"][()], float(h["samples"][0])
    xm = float(x.mean())
    p0, p0e = _window(edges, counts, samples, p0_window[0] * xm, p0_window[1] * xm)
    px, pxe = _window(edges, counts, samples, xm / math.sqrt(2), xm * math.sqrt(2))
    lo, hi = theta_range or (10 * xm, 0.1)
    centre = np.sqrt(edges[:-1] * edges[1:])
    dens = counts / (samples * np.diff(edges))
    sel = (centre >= lo) & (centre <= hi) & (counts > 0)
    theta = theta_err = float("nan")
    if sel.sum() >= 3:
        theta, theta_err = fit_power_law(centre[sel], dens[sel], np.sqrt(counts[sel]) / (samples * np.diff(edges)[sel]))
    blocks = np.array(block_means(x, 10))
    drift = float((blocks[-3:].mean() - blocks[:3].mean()) / xm) if blocks.size == 10 else float("nan")
    return {"path": str(path), "shape": shape, "N": int(np.prod(shape)), "seed": scene["seed"], "xmin_drift": drift,
            "avalanches": int(x.size), "xmin": xm, "xmin_err": block_sem(x), "P0": p0, "P0_err": p0e,
            "P_xmin": px, "P_xmin_err": pxe, "theta": theta, "theta_err": theta_err,
            "theta_range": [lo, hi], "x": centre.tolist(), "P": dens.tolist()}


def _combine(vals: list[float], errs: list[float]) -> tuple[float, float]:
    v = np.asarray(vals, float)
    if v.size >= 2:
        return float(v.mean()), float(v.std(ddof=1) / math.sqrt(v.size))
    return float(v[0]), float(errs[0])


def sweep_table(directory: str | Path, **kw: Any) -> dict[str, Any]:
    """Metrics of every run of a sweep directory, grouped by lattice shape, with power-law fits in N."""
    directory = Path(directory)
    files = sorted(p for p in directory.glob("*.h5"))
    if not files:
        from .errors import RunError

        raise RunError(f"{directory}: no run files")
    runs = [run_metrics(p, **kw) for p in files]
    groups: dict[tuple, list[dict]] = {}
    for r in runs:
        groups.setdefault(tuple(r["shape"]), []).append(r)
    sizes = []
    for shape, rs in sorted(groups.items(), key=lambda kv: int(np.prod(kv[0]))):
        row: dict[str, Any] = {"shape": list(shape), "N": rs[0]["N"], "seeds": len(rs),
                               "avalanches": sum(r["avalanches"] for r in rs)}
        for k in ("xmin", "P0", "P_xmin", "theta"):
            row[k], row[k + "_err"] = _combine([r[k] for r in rs], [r[k + "_err"] for r in rs])
        # stationarity and seed-to-seed consistency of <x_min>: the largest relative drift between the
        # first and last 3 of 10 blocks, and the reduced chi² of the seeds about their mean (≫ 1: the seeds
        # disagree beyond their own error bars — transient not over, or quenched disorder)
        row["xmin_drift_max"] = float(max(abs(r["xmin_drift"]) for r in rs))
        if len(rs) >= 2:
            v = np.array([r["xmin"] for r in rs])
            e = np.array([r["xmin_err"] for r in rs])
            row["xmin_seed_chi2"] = float(np.sum((v - v.mean()) ** 2 / e**2) / (len(rs) - 1))
        else:
            row["xmin_seed_chi2"] = float("nan")
        row["xmin_P_xmin"] = row["xmin"] * row["P_xmin"]
        row["xmin_P_xmin_err"] = row["xmin_P_xmin"] * math.hypot(row["xmin_err"] / row["xmin"],
                                                                 row["P_xmin_err"] / row["P_xmin"])
        # the pooled P(x) of all seeds, for the figures
        row["x"] = rs[0]["x"]
        row["P"] = np.mean([r["P"] for r in rs], axis=0).tolist()
        sizes.append(row)
    fits = {}
    if len(sizes) >= 2:
        n = np.array([s["N"] for s in sizes], float)
        for k in ("xmin", "P0", "P_xmin", "xmin_P_xmin"):
            y = np.array([s[k] for s in sizes])
            e = np.array([s[k + "_err"] for s in sizes])
            if np.all(np.isfinite(y)) and np.all(y > 0):
                if len(sizes) == 2:
                    slope = float(np.log(y[1] / y[0]) / np.log(n[1] / n[0]))
                    err = float(math.hypot(e[0] / y[0], e[1] / y[1]) / np.log(n[1] / n[0]))
                else:
                    slope, err = fit_power_law(n, y, e)
                fits[k] = {"exponent": slope, "err": err}
    return {"directory": str(directory), "sizes": sizes, "fits": fits}


def plot_sweep(table: dict[str, Any], out: str | Path, title: str = "") -> str:
    """Four panels: P(x) per size, the collapse P N^β vs x N^α (fitted exponents), <x_min>, P0 and
    P(<x_min>) against N with fits."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sizes = table["sizes"]
    fits = table["fits"]
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.4))
    a = fits.get("xmin", {}).get("exponent", float("nan"))
    b = fits.get("P_xmin", {}).get("exponent", float("nan"))
    for s in sizes:
        x, p = np.array(s["x"]), np.array(s["P"])
        ok = p > 0
        lab = f"{'x'.join(map(str, s['shape']))} ({s['seeds']} seeds, {s['avalanches']} aval.)"
        ax[0].loglog(x[ok], p[ok], ".-", ms=3, label=lab)
        if np.isfinite(a) and np.isfinite(b):
            ax[1].loglog(x[ok] * s["N"] ** (-a), p[ok] * s["N"] ** (-b), ".-", ms=3)
    ax[0].set(xlabel="x", ylabel="P(x)", title="P(x)")
    ax[0].legend(fontsize=7)
    ax[1].set(xlabel=f"x N^{-a:.3f}", ylabel=f"P N^{-b:.3f}", title="collapse with the fitted exponents")
    n = np.array([s["N"] for s in sizes])
    for k, m, lab in (("xmin", "o", "<x_min>"), ("P0", "s", "P0"), ("P_xmin", "^", "P(<x_min>)")):
        y = np.array([s[k] for s in sizes])
        e = np.array([s[k + "_err"] for s in sizes])
        f = fits.get(k)
        text = f"{lab} ~ N^{f['exponent']:.3f}±{f['err']:.3f}" if f else lab
        line = ax[2].errorbar(n, y, yerr=e, fmt=m, capsize=3, label=text)
        if f:  # the fitted power law through the geometric means of the points
            c = np.exp(np.mean(np.log(y)) - f["exponent"] * np.mean(np.log(n)))
            ax[2].plot(n, c * n ** f["exponent"], "-", color=line[0].get_color(), lw=0.8)
    ax[2].set(xscale="log", yscale="log", xlabel="N", title="finite-size scaling")
    ax[2].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return str(out)
