"""θ against the fit window, and τ by maximum likelihood, on one real 2D Picard run (a demonstration of
``epframework.analysis.theta_windows`` and ``fit_tau_mle`` on small data).

Runs ``configs/picard2d.yaml`` at ``--L`` (default 128) with ``--avalanches`` steady avalanches after a
transient strain of 3 (or reuses ``--run FILE``), then writes ``docs/figures/theta_window.png`` (left:
P(x) with the plateau P0, the crossover x_c and the chosen window; right: θ of every window against its
lower edge, coloured by its upper edge, accepted windows filled) and ``docs/figures/theta_window.json``.

    NUMBA_NUM_THREADS=1 python docs/figures/make_theta_window.py
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import h5py
import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from epframework.analysis import fit_tau_mle, theta_windows  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--L", type=int, default=128)
    ap.add_argument("--avalanches", type=int, default=3000)
    ap.add_argument("--run", default="")
    a = ap.parse_args()
    run = Path(a.run or f"runs/theta_window_L{a.L}.h5")
    if not run.exists():
        subprocess.run([sys.executable, "-m", "epframework.cli", "run", str(ROOT / "configs/picard2d.yaml"), "-q",
                        "-o", str(run), "--set", f"lattice.shape=[{a.L}, {a.L}]", "--set", "driver.transient_strain=3.0",
                        "--set", "driver.prepare=null", "--set", "driver.transient_all_yielded=false",
                        "--set", f"driver.avalanches={a.avalanches}"], check=True,
                       env={**os.environ, "NUMBA_NUM_THREADS": os.environ.get("NUMBA_NUM_THREADS", "1")})
    with h5py.File(run) as f:
        h = f["observables/distance_histogram"]
        edges, counts, samples = h["log_edges"][()], h["log_counts"][()], float(h["samples"][0])
        xmin = f["observables/xmin/x_min"][()]
        sizes = f["observables/avalanches/size"][()]
        shape = json.loads(f.attrs["scene"])["lattice"]["shape"]
    x = np.sqrt(edges[:-1] * edges[1:])
    w = np.diff(edges)
    p, e = counts / (samples * w), np.sqrt(np.maximum(counts, 1)) / (samples * w)
    xm = float(xmin.mean())
    sel = (x >= 0.05 * xm) & (x <= 0.5 * xm)
    p0 = float(counts[sel].sum() / (samples * w[sel].sum()))  # the plateau, as ep fss defines it
    r = theta_windows(x, p, e, p0)
    s_c = float((sizes**2).mean() / sizes.mean())
    tau = fit_tau_mle(sizes, s_max=s_c / 2, bootstrap=20)
    fixed = [wd for wd in r["windows"] if abs(np.log10(wd["x_lo"] / (10 * xm))) < 0.06 and abs(np.log10(wd["x_hi"] / 0.1)) < 0.06]
    out = {"shape": shape, "avalanches": int(xmin.size), "xmin": xm, "P0": p0, "x_c": r["x_c"],
           "theta": r["theta"], "theta_err": r["theta_err"], "window": r["window"], "chi2_red": r["chi2_red"],
           "theta_fixed_window": fixed[0] if fixed else None,
           "theta_range_over_windows": [min(wd["theta"] for wd in r["windows"]), max(wd["theta"] for wd in r["windows"])],
           "accepted_windows": sum(wd["p_value"] >= 0.05 for wd in r["windows"]), "windows": len(r["windows"]),
           "tau": {k: v for k, v in tau.items()}, "S_c": s_c}
    (HERE / "theta_window.json").write_text(json.dumps(out, indent=1) + "\n")
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    ok = counts > 0
    ax1.errorbar(x[ok], p[ok], e[ok], fmt=".", ms=3, label=f"P(x), L = {shape[0]}, {xmin.size} avalanches")
    ax1.axhline(p0, color="gray", ls=":", label="plateau P0")
    ax1.axvline(r["x_c"], color="k", ls="--", lw=0.8, label="x_c")
    if np.isfinite(r["theta"]):
        lo, hi = r["window"]
        xs = np.logspace(np.log10(lo), np.log10(hi), 20)
        i = np.argmin(abs(np.log(x / lo)))
        ax1.plot(xs, p[i] * (xs / x[i]) ** r["theta"], "r-", lw=2, label=f"θ = {r['theta']:.3f} ± {r['theta_err']:.3f}")
    ax1.set(xscale="log", yscale="log", xlabel="x", ylabel="P(x)")
    ax1.legend(fontsize=8)
    lo = np.array([wd["x_lo"] for wd in r["windows"]])
    hi = np.array([wd["x_hi"] for wd in r["windows"]])
    th = np.array([wd["theta"] for wd in r["windows"]])
    acc = np.array([wd["p_value"] >= 0.05 for wd in r["windows"]])
    sc = ax2.scatter(lo[~acc], th[~acc], c=np.log10(hi[~acc]), s=8, marker="x", cmap="viridis")
    ax2.scatter(lo[acc], th[acc], c=np.log10(hi[acc]), s=14, cmap="viridis", vmin=sc.get_clim()[0], vmax=sc.get_clim()[1])
    plt.colorbar(sc, ax=ax2, label="log10 x_hi")
    ax2.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax2.axhline(0.75, color="gray", ls=":", label="paper θ ≈ 0.75 (L = 2048)")
    ax2.set(xscale="log", xlabel="x_lo of the window", ylabel="θ fitted on [x_lo, x_hi]",
            title="dots: straight line accepted (χ² p ≥ 0.05), x: rejected")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(HERE / "theta_window.png", dpi=110)
    print(json.dumps({k: v for k, v in out.items() if k != "windows"}, indent=1))


if __name__ == "__main__":
    main()
