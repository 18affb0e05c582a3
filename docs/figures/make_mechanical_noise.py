"""Figure and numbers of docs/mechanical_noise.md: the mechanical noise on 16 test sites of the 2D
Picard model (configs/mechanical_noise2d.yaml) at L = 32, 64 and 128, several seeds.

    PYTHONPATH=.:plugins python docs/figures/make_mechanical_noise.py [--quick]

Run files go to runs/figures/, the PNG and a JSON of the measured numbers to docs/figures/.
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

from ep_plugins.noise import MechanicalNoise, detrend, displacement_stats, lags_for  # noqa: E402
from epframework.config import load_scene  # noqa: E402
from epframework.simulation import Simulation  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "docs" / "figures"
RUNS = ROOT / "runs" / "figures"
QUICK = "--quick" in sys.argv
SIZES = [32, 64, 128]
SEEDS = [1, 2, 3] if not QUICK else [1, 2]
AVALANCHES = 10000 if not QUICK else 2000
WINDOWS = {"default (1 … n/10)": (1, 0), "10 … 100": (10, 100)}


def run(L, seed, window):
    path = RUNS / f"noise_L{L}_s{seed}.h5"
    lo, hi = window
    sc = load_scene(ROOT / "configs" / "mechanical_noise2d.yaml",
                    [f"lattice.shape=[{L},{L}]", f"driver.avalanches={AVALANCHES}", f"seed={seed}",
                     f"output.path={path}"])
    if not path.exists():
        Simulation(sc).run(force=True)
    with h5py.File(path) as f:
        g = f["observables/mechanical_noise"]
        x = MechanicalNoise.series(g)
        sizes = f["observables/avalanches/size"][()]
    return path, x, sizes


def summary(path, lo, hi):
    from ep_plugins.noise import analyse

    with h5py.File(path) as f:
        g = f["observables/mechanical_noise"]
        return analyse(MechanicalNoise.series(g), g["lattice_mean"][()], lag_min=lo, lag_max=hi)


def main():
    RUNS.mkdir(parents=True, exist_ok=True)
    numbers: dict = {"avalanches": AVALANCHES, "seeds": SEEDS, "sites": 16, "sizes": {}}
    fig, ax = plt.subplots(2, 2, figsize=(10, 8))
    for L in SIZES:
        data = [run(L, s, (1, 0)) for s in SEEDS]
        s_mean = float(np.mean(np.concatenate([d[2] for d in data])))
        entry = {"mean_avalanche_size": s_mean}
        for wname, (lo, hi) in WINDOWS.items():
            per = [summary(d[0], lo, hi) for d in data]
            h = np.array([p["hurst"] for p in per])
            entry[wname] = {
                "hurst_per_seed": h.tolist(),
                "hurst_mean": float(h.mean()),
                "hurst_seed_sem": float(h.std(ddof=1) / math.sqrt(h.size)),
                "hurst_block_err_mean": float(np.mean([p["hurst_err"] for p in per])),
                "hurst_mean_abs": float(np.mean([p["hurst_mean_abs"] for p in per])),
                "hurst_msd": float(np.mean([p["hurst_msd"] for p in per])),
                "hurst_relative": float(np.mean([p["hurst_relative"] for p in per])),
                "kick_tail_mu": float(np.mean([p["kick_tail_mu"] for p in per])),
                "kick_tail_mu_seed_sem": float(np.std([p["kick_tail_mu"] for p in per], ddof=1) / math.sqrt(len(per))),
            }
        numbers["sizes"][str(L)] = entry
        # trajectories (first seed, 4 sites, drift removed)
        x, _ = detrend(data[0][1])
        if L == SIZES[-1]:
            for k in range(4):
                ax[0, 0].plot(x[k], lw=0.6, label=f"site {k}")
        # median |Δ| against lag, pooled over seeds
        lags = lags_for(x.shape[1], 0.25, 24)
        st = [displacement_stats(detrend(d[1])[0], lags) for d in data]
        med = np.mean([s["median"] for s in st], axis=0)
        mab = np.mean([s["mean_abs"] for s in st], axis=0)
        msd = np.mean([s["msd"] for s in st], axis=0)
        ax[0, 1].loglog(lags, med, "o-", ms=3, label=f"L = {L}: median |Δ|")
        ax[0, 1].loglog(lags, mab, "s--", ms=3, label=f"L = {L}: mean |Δ|")
        ax[0, 1].loglog(lags, np.sqrt(msd), "^:", ms=3, label=f"L = {L}: √MSD")
        ll = np.log(lags)
        mid = np.sqrt(lags[1:] * lags[:-1])
        ax[1, 0].semilogx(mid, np.diff(np.log(med)) / np.diff(ll), "o-", ms=3, label=f"L = {L}: median")
        ax[1, 0].semilogx(mid, np.diff(np.log(mab)) / np.diff(ll), "s--", ms=3, label=f"L = {L}: mean |Δ|")
        ax[1, 0].semilogx(mid, 0.5 * np.diff(np.log(msd)) / np.diff(ll), "^:", ms=3, label=f"L = {L}: MSD/2")
        kicks = np.abs(np.concatenate([np.diff(d[1], axis=1).ravel() for d in data]))
        kicks = kicks[kicks > 0]
        edges = np.logspace(math.log10(kicks.min()), math.log10(kicks.max()), 50)
        c, _ = np.histogram(kicks, edges)
        ok = c > 0
        ax[1, 1].loglog(np.sqrt(edges[1:] * edges[:-1])[ok], (c / (kicks.size * np.diff(edges)))[ok], ".-",
                        label=f"L = {L}")
    k = np.array([1.0, 1e3])
    ax[0, 1].loglog(k, 0.01 * k ** (2 / 3), "k-", lw=0.8, label="k^(2/3)")
    ax[0, 1].loglog(k, 0.01 * k ** 0.5, "k:", lw=0.8, label="k^(1/2)")
    ax[1, 0].axhline(2 / 3, color="k", lw=0.8)
    ax[1, 0].axhline(0.5, color="k", ls=":", lw=0.8)
    mu = numbers["sizes"][str(SIZES[-1])]["default (1 … n/10)"]["kick_tail_mu"]
    t = np.array([0.05, 1.0])
    ax[1, 1].loglog(t, 0.2 * t ** (-(1 + mu)), "k-", lw=0.8, label=f"|ξ|^-(1+μ), μ = {mu:.2f} (Hill)")
    ax[0, 0].set(xlabel="avalanche n", ylabel="noise − drift·n", title=f"L = {SIZES[-1]}, 4 test sites")
    ax[0, 1].set(xlabel="lag k (avalanches)", ylabel="displacement", title="noise as a walk")
    ax[1, 0].set(xlabel="lag k (avalanches)", ylabel="local slope d log/d log k", title="effective H", ylim=(0.2, 1.6))
    ax[1, 1].set(xlabel="|ξ| (one-avalanche kick)", ylabel="density", title="kick distribution")
    for a in ax.flat:
        a.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(OUT / "mechanical_noise.png", dpi=110)
    (OUT / "mechanical_noise.json").write_text(json.dumps(numbers, indent=1) + "\n")
    print(json.dumps(numbers, indent=1))


if __name__ == "__main__":
    main()
