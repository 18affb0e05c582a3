"""Figures of docs/walkers.md and docs/meanfield.md from real runs of the scenes in configs/.

    PYTHONPATH=.:plugins python docs/figures/make_walker_figures.py [--quick]

Each curve is one run of a scene with overrides (the same as ``ep run SCENE --set ...``); run files go
to runs/figures/, PNGs and a JSON of the measured numbers to docs/figures/.
"""
from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path

import h5py
import numpy as np

os.environ.setdefault("EPFRAMEWORK_DISABLE_PLUGIN_AUTOLOAD", "1")
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from scipy import special  # noqa: E402

from epframework.config import load_scene  # noqa: E402
from epframework.simulation import Simulation  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "docs" / "figures"
RUNS = ROOT / "runs" / "figures"
ELL = -special.zeta(0.5) / math.sqrt(2 * math.pi)


def run(scene, tag, overrides):
    path = RUNS / f"{tag}.h5"
    sc = load_scene(ROOT / "configs" / scene, [*overrides, f"output.path={path}"])
    sim = Simulation(sc)
    sim.run(force=True)
    with h5py.File(path) as f:
        g = f["observables/distance_histogram"]
        d = {k: g[k][()] for k in g}
        xm = f["observables/xmin/x_min"][()]
    n = d["samples"][0]
    le, lc = d["log_edges"], d["log_counts"]
    ne, nc = d["lin_edges"], d["lin_counts"]
    return {"scene": sc, "wall_s": sim.wall_s, "xmin": xm, "samples": int(n),
            "lx": np.sqrt(le[1:] * le[:-1]), "lp": lc / (n * np.diff(le)), "lerr": np.sqrt(lc) / (n * np.diff(le)),
            "nx": 0.5 * (ne[1:] + ne[:-1]), "np": nc / (n * np.diff(ne)), "lc": lc, "le": le}


def p0_of(r, below):
    """Density of all x in the log bins whose upper edge is ≤ ``below`` (window [0, that edge];
    values under the lowest edge, 1e-6, are a negligible fraction) and its Poisson error."""
    from epframework.analysis import density_below

    return density_below(r["le"], r["lc"], r["samples"], below)


def fig3(quick, numbers):
    sigmas = (0.01, 0.03, 0.1)
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8))
    res = []
    for s in sigmas:
        tr = int(6 * 2 / (math.pi ** 2 * s ** 2))
        steps = 1000 if quick else 4000
        r = run("fig3_gaussian_walk.yaml", f"fig3_s{s}", [f"kernel.sigma={s}", f"driver.transient={tr}",
                                                          f"driver.avalanches={steps}"])
        ell = ELL * s
        p0, e0 = p0_of(r, s / 4)
        res.append({"sigma": s, "walkers": r["scene"].lattice.shape[0], "steps": steps, "transient": tr,
                    "P0": p0, "P0_err": e0, "wall_s": r["wall_s"]})
        line, = ax[0].plot(r["nx"], r["np"], ".", ms=3, label=f"σ = {s}")
        x = np.linspace(0, 1, 400)
        ax[0].plot(x, (x + ell) * (1 + ell - x) / (1 / 6 + ell + ell ** 2), "-", color=line.get_color(), lw=0.8)
        ok = r["lp"] > 0
        ax[1].loglog(r["lx"][ok], r["lp"][ok], ".", ms=3, color=line.get_color())
        ax[2].loglog(r["lx"][ok] / s, r["lp"][ok] / s, ".", ms=3, color=line.get_color(), label=f"σ = {s}")
    x = np.linspace(0, 1, 400)
    ax[0].plot(x, 6 * x * (1 - x), "k--", lw=0.8, label="6x(1−x)")
    xx = np.logspace(-4, 0, 50)
    ax[1].loglog(xx, 6 * xx * (1 - xx), "k--", lw=0.8)
    ax[2].axhline(6 / math.sqrt(2), color="k", ls=":", lw=0.8, label="6/√2")
    ax[0].set(xlabel="x", ylabel="P(x)", title="(a) lines: finite-step formula")
    ax[1].set(xlabel="x", ylabel="P(x)", ylim=(1e-4, 3), title="(b)")
    ax[2].set(xlabel="x/σ", ylabel="P(x)/σ", ylim=(1e-1, 1e2), title="(c) P0 ∝ σ")
    ax[0].legend(fontsize=7)
    ax[2].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(OUT / "fig3_gaussian_walk.png", dpi=110)
    numbers["fig3"] = res


def fig4(quick, numbers):
    H, mu = 2 / 3, 1.5
    xi0s = (0.001, 0.003, 0.01, 0.03)
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8))
    res = []
    for xi0 in xi0s:
        s = xi0 / (1 - H)
        tr = int(3 * s ** -mu)
        steps = 1000 if quick else 4000
        r = run("fig4_heavy_tailed_walk.yaml", f"fig4_xi{xi0}", [f"kernel.xi0={xi0}", f"driver.transient={tr}",
                                                                 f"driver.avalanches={steps}"])
        p0, e0 = p0_of(r, s / 2)
        res.append({"xi0": xi0, "sigma": s, "walkers": r["scene"].lattice.shape[0], "steps": steps, "transient": tr,
                    "P0": p0, "P0_err": e0, "wall_s": r["wall_s"]})
        line, = ax[0].plot(r["nx"], r["np"], ".", ms=3, label=f"σ = {s:.3g}")
        ok = r["lp"] > 0
        ax[1].loglog(r["lx"][ok], r["lp"][ok], ".", ms=3, color=line.get_color())
        ax[2].loglog(r["lx"][ok] / s, r["lp"][ok] / s ** (1 / (2 * H)), ".", ms=3, color=line.get_color())
    x = np.linspace(0, 1, 400)
    cont = (x * (1 - x)) ** (mu / 2) / special.beta(1 + mu / 2, 1 + mu / 2)
    ax[0].plot(x, cont, "k--", lw=0.8, label="continuum")
    xx = np.logspace(-4, 0, 50)
    ax[1].loglog(xx, (xx * (1 - xx)) ** (mu / 2) / special.beta(1 + mu / 2, 1 + mu / 2), "k--", lw=0.8)
    ax[0].set(xlabel="x", ylabel="P(x)", title="(a) H = 2/3")
    ax[1].set(xlabel="x", ylabel="P(x)", ylim=(1e-3, 3), title="(b)")
    ax[2].set(xlabel="x/σ", ylabel="P(x)/σ^(1/2H)", ylim=(0.3, 1e2), title="(c) P0 ∝ σ^0.75")
    ax[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(OUT / "fig4_heavy_tailed_walk.png", dpi=110)
    s = np.array([r["sigma"] for r in res])
    p = np.array([r["P0"] for r in res])
    e = np.array([r["P0_err"] for r in res])
    from epframework.analysis import fit_power_law

    slope, err = fit_power_law(s[s < 0.05], p[s < 0.05], e[s < 0.05])
    numbers["fig4"] = {"runs": res, "P0_exponent_sigma_le_0.03": slope, "P0_exponent_err": err}


def levy_box_factor(x, mu, y=1.0):
    """G(x, y)/x^{μ/2} of the Lévy flight killed outside (0, 2) (as in tests/test_walkers.py)."""
    from scipy import integrate

    out = []
    for xx in np.atleast_1d(x):
        X, Y = xx - 1.0, y - 1.0
        r = (1 - X * X) * (1 - Y * Y) / (X - Y) ** 2
        out.append(abs(X - Y) ** (mu - 1) * integrate.quad(lambda t: t ** (mu / 2 - 1) / math.sqrt(t + 1), 0, r)[0]
                   / xx ** (mu / 2))
    return np.array(out)


def theta_fit(r, sigma, mu=1.5, lo=0.3, hi=0.5):
    """P = C (x+ℓ)^θ G(x,1)/x^{μ/2} on [lo σ, hi], Poisson errors: (θ, error, C, ℓ, χ²/dof)."""
    from scipy import optimize

    x, p, c = r["lx"], r["lp"], r["lc"]
    sel = (x > lo * sigma) & (x < hi) & (c > 0)
    g = levy_box_factor(x[sel], mu)
    err = p[sel] / np.sqrt(c[sel])
    f = lambda xx, C, ell, th: C * (xx + ell) ** th * g  # noqa: E731
    popt, pcov = optimize.curve_fit(f, x[sel], p[sel], p0=[0.5, sigma, mu / 2], sigma=err, absolute_sigma=True)
    chi2 = float(np.sum(((p[sel] - f(x[sel], *popt)) / err) ** 2) / max(sel.sum() - 3, 1))
    return float(popt[2]), math.sqrt(pcov[2, 2]), float(popt[0]), float(popt[1]), chi2


def fig5(quick, numbers):
    """Rows: A = 0.1 (the paper's figure 5) and A = 0.75 (ξup = 1, where θ = μ/2 is measurable);
    columns: raw P(x) without drift, with drift, and the no-drift curves rescaled by σ^0.75."""
    from ep_plugins.walkers import TRUNCATED, KickSampler

    Ns = (1000, 10000) if quick else (1000, 10000, 100000)
    evs = {1000: 100000, 10000: 40000, 100000: 15000}
    fig, ax = plt.subplots(2, 3, figsize=(14, 8))
    res = []
    for row, A in enumerate((0.1, 0.75)):
        ks = KickSampler(TRUNCATED, "power_law_kicks", m_n="xmin", mu=1.5, A=A)
        for col, (scene, label) in enumerate((("fig5_walkers_no_drift.yaml", "without drift"),
                                              ("fig5_walkers_drift.yaml", "with drift"))):
            for N in Ns:
                ev = evs[N] // (4 if quick else 1)
                r = run(scene, f"fig5_A{A}_{col}_{N}", [f"lattice.shape=[{N}]", f"kernel.A={A}",
                                                        f"driver.transient={ev}", f"driver.avalanches={ev}",
                                                        f"observables.0.every={max(1, 100000 // N)}"])
                xm = float(r["xmin"].mean())
                s = ks.width(1.0 / xm)
                p0, e0 = p0_of(r, 0.1 * s)
                item = {"A": A, "drift": col == 1, "N": N, "events": ev, "transient": ev, "xmin_mean": xm,
                        "sigma_at_mean_xmin": s, "P0_below_0.1sigma": p0, "P0_err": e0, "wall_s": r["wall_s"]}
                ok = r["lp"] > 0
                ax[row, col].loglog(r["lx"][ok], r["lp"][ok], ".-", ms=3, lw=0.5, label=f"N = {N}")
                if col == 0:
                    try:
                        th, dth, C, ell, chi2 = theta_fit(r, s)
                        item.update(theta_fit=th, theta_err=dth, ell_over_sigma=ell / s, chi2_dof=chi2)
                        xx = np.logspace(math.log10(0.3 * s), math.log10(0.5), 30)
                        ax[row, 0].loglog(xx, C * (xx + ell) ** th * levy_box_factor(xx, 1.5), "k:", lw=0.8)
                    except Exception as exc:  # a fit that does not converge is reported, not hidden
                        item.update(theta_fit=None, fit_error=str(exc))
                    ax[row, 2].loglog(r["lx"][ok] / s, r["lp"][ok] / s ** 0.75, ".-", ms=3, lw=0.5, label=f"N = {N}")
                res.append(item)
                print(json.dumps(item, default=float), flush=True)
            xx = np.logspace(-3, -0.5, 20)
            ax[row, col].loglog(xx, 1.2 * xx ** 0.75, "k--", lw=0.8, label="x^0.75")
            ax[row, col].set(xlabel="x", ylabel="P(x)", title=f"{label}, A = {A}", ylim=(1e-3, 3), xlim=(1e-6, 3))
            ax[row, col].legend(fontsize=7)
        ax[row, 2].set(xlabel="x/σ", ylabel="P(x)/σ^0.75", title=f"no drift rescaled, A = {A}", xlim=(1e-4, 1e3))
        ax[row, 2].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(OUT / "fig5_walkers.png", dpi=100)
    numbers["fig5"] = res


def lin_wyart(quick, numbers):
    """The scene's flowing state at fixed stress (events = windows of N yields)."""
    tr, ev = (300, 600) if quick else (1000, 3000)
    r = run("lin_wyart.yaml", "lin_wyart", [f"driver.transient={tr}", f"driver.avalanches={ev}"])
    with h5py.File(RUNS / "lin_wyart.h5") as f:
        size = f["observables/avalanches/size"][()]
        stress = f["observables/stress/stress"][()]
    from epframework.analysis import block_sem

    xm = r["xmin"]
    blocks = np.array_split(xm, 6)
    bm = [float(b.mean()) for b in blocks]
    be = [float(block_sem(b)) for b in blocks]
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.6))
    ok = r["lp"] > 0
    ax[0].plot(r["nx"], r["np"], ".", ms=3)
    ax[0].set(xlabel="x", ylabel="P(x)", title="Lin–Wyart flowing state, N = 1000, μ = 1")
    ax[1].loglog(r["lx"][ok], r["lp"][ok], ".", ms=3)
    ax[1].set(xlabel="x", ylabel="P(x) (x > 0 only)", ylim=(1e-3, 3))
    ax[2].errorbar(np.arange(len(bm)), bm, be, fmt="o")
    ax[2].set(xlabel=f"block ({ev // 6} windows of N yields)", ylabel="<x_min>", title="stationarity")
    fig.tight_layout()
    fig.savefig(OUT / "lin_wyart.png", dpi=110)
    numbers["lin_wyart"] = {"N": 1000, "windows": ev, "transient_windows": tr, "yields": float(size.sum()),
                            "xmin_mean": float(xm.mean()), "xmin_block_means": bm, "xmin_block_errs": be,
                            "stress": float(stress[0]), "stress_ptp": float(np.ptp(stress)), "wall_s": r["wall_s"]}


def main():
    quick = "--quick" in sys.argv
    OUT.mkdir(parents=True, exist_ok=True)
    RUNS.mkdir(parents=True, exist_ok=True)
    numbers = {"quick": quick}
    only = [a for a in sys.argv[1:] if not a.startswith("--")] or ["fig3", "fig4", "fig5", "lin_wyart"]
    for name in only:
        globals()[name](quick, numbers)
        print(json.dumps(numbers.get(name), default=float), flush=True)
    old = json.loads((OUT / "walker_numbers.json").read_text()) if (OUT / "walker_numbers.json").exists() else {}
    old.update(numbers)
    (OUT / "walker_numbers.json").write_text(json.dumps(old, indent=1, default=float))


if __name__ == "__main__":
    main()
