"""Mechanical noise on pinned test sites at the paper's scale (docs/mechanical_noise.md, section "Pinned
test sites"): the Hurst exponent of the noise as a walk in the avalanche index, from the campaign
configs/sweeps/noise_pinned_paper.yaml (2D Picard, L = 32 ... 256, 3 seeds, 10^4 avalanches, 16 test sites
kept from yielding), and its control configs/sweeps/noise_free_paper.yaml (the same steady states, free test
sites, L = 64 and 128).

    ep sweep configs/sweeps/noise_pinned_paper.yaml          # the runs (checkpointed; resumable), ~1.3 CPU-h
    ep sweep configs/sweeps/noise_free_paper.yaml            # the control, ~0.2 CPU-h
    PYTHONPATH=.:plugins python docs/figures/make_mechanical_noise_pinned.py

Writes docs/figures/mechanical_noise_pinned.{png,json} and the table between the markers in
docs/mechanical_noise.md. Sizes with no complete run are left out (and listed in the JSON); a size with fewer
than 3 seeds is marked.
"""
from __future__ import annotations

import json
import math
import os
import platform
from pathlib import Path

import h5py
import numpy as np

os.environ.setdefault("EPFRAMEWORK_DISABLE_PLUGIN_AUTOLOAD", "1")
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ep_plugins.noise import MechanicalNoise, detrend, displacement_stats, hill_tail, hurst  # noqa: E402
from epframework.sweep import plan  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "docs" / "figures"
SWEEP = ROOT / "configs" / "sweeps" / "noise_pinned_paper.yaml"
FREE = ROOT / "configs" / "sweeps" / "noise_free_paper.yaml"  # the control: free test sites, same steady states
# fit windows (lags in avalanches): the whole range, and windows that leave out the short-lag regime
# (lags below ~10: the median sees the steady motion between large kicks, local slope near 1) and the
# long-lag saturation of the smaller lattices; "10 … 1000" spans two decades, and a power law over it must
# have the same exponent in each decade, "10 … 100" and "100 … 1000"
WINDOWS = {"1 … 1000": (1, 1000), "10 … 1000": (10, 1000), "10 … 100": (10, 100), "100 … 1000": (100, 1000),
           "30 … 300": (30, 300)}
LAGS = np.unique(np.round(np.logspace(0, 3.4, 35)).astype(np.int64))  # 1 … 2500, for the local slopes


def local_slopes(lags: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """d log y / d log k between successive lags, at their geometric mid points."""
    return np.sqrt(lags[1:] * lags[:-1]), np.diff(np.log(y)) / np.diff(np.log(lags))


def sem(v) -> float:
    v = np.asarray(v, float)
    return float(v.std(ddof=1) / math.sqrt(v.size)) if v.size >= 2 else float("nan")


DOC = ROOT / "docs" / "mechanical_noise.md"
BEGIN, END = "<!-- noise-pinned:begin -->", "<!-- noise-pinned:end -->"


def write_table(numbers: dict) -> None:
    """The measured numbers as a markdown table between the markers in docs/mechanical_noise.md."""
    lines = ["| L | test sites | seeds × avalanches | <S> | H, lags 10 … 1000 | H, 1 … 1000 | H, 10 … 100 | H, 100 … 1000 | H, 30 … 300 "
             "| mean \\|Δ\\|, 10 … 1000 | μ (Hill, kicks) | CPU time |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]

    def h(e, w):
        v = e[w]
        err = max(x for x in (v["hurst_seed_sem"], v["hurst_block_err_mean"]) if math.isfinite(x))
        return f"{v['hurst']:.3f} ± {err:.3f}"

    rows = [(L, "pinned", e) for L, e in numbers["sizes"].items()] + [(L, "free", e) for L, e in numbers["free"].items()]
    for L, kind, e in rows:
        m = e["10 … 1000"]
        mu_err = e["kick_tail_mu_seed_sem"] if math.isfinite(e["kick_tail_mu_seed_sem"]) else e["kick_tail_mu_err"]
        lines.append(f"| {L} | {kind} | {e['seeds']} × {e['avalanches_per_seed']} | {e['mean_avalanche_size']:.1f} | "
                     f"{h(e, '10 … 1000')} | {h(e, '1 … 1000')} | {h(e, '10 … 100')} | {h(e, '100 … 1000')} | {h(e, '30 … 300')} | "
                     f"{m['hurst_mean_abs']:.3f} | {e['kick_tail_mu']:.2f} ± {mu_err:.2f} | {e['cpu_s'] / 60:.1f} min |")
    text = DOC.read_text()
    if BEGIN in text and END in text:
        head, rest = text.split(BEGIN, 1)
        DOC.write_text(head + BEGIN + "\n" + "\n".join(lines) + "\n" + END + rest.split(END, 1)[1])


def measure(sweep: Path) -> tuple[dict, dict, list[str]]:
    """Per lattice size L of the sweep's complete runs: the numbers (``entry``) and what the figure draws."""
    _, points = plan(sweep)
    by_shape: dict[int, list[Path]] = {}
    missing = []
    for p in points:
        path = Path(p["path"])
        if path.exists():
            by_shape.setdefault(int(p["scene"].lattice.shape[0]), []).append(path)
        else:
            missing.append(path.name)
    out, draw = {}, {}
    for L in sorted(by_shape):
        series, walls, sizes = [], [], []
        for path in sorted(by_shape[L]):
            with h5py.File(path, "r") as f:
                series.append(MechanicalNoise.series(f["observables/mechanical_noise"]))
                sizes.append(np.asarray(f["observables/avalanches/size"][()], float))
                walls.append(float(f["checkpoint"].attrs.get("wall_s", np.nan)) if "checkpoint" in f else np.nan)
        det = [detrend(x)[0] for x in series]
        entry: dict = {"seeds": len(det), "avalanches_per_seed": int(det[0].shape[1]),
                       "mean_avalanche_size": float(np.mean(np.concatenate(sizes))),
                       "cpu_s": float(np.nansum(walls))}
        for wname, (lo, hi) in WINDOWS.items():
            hs = [hurst(x, lag_min=lo, lag_max=hi, max_fraction=0.25) for x in det]
            h = [r["hurst"] for r in hs]
            entry[wname] = {"hurst_per_seed": h, "hurst": float(np.mean(h)), "hurst_seed_sem": sem(h),
                            "hurst_block_err_mean": float(np.nanmean([r["hurst_err"] for r in hs])),
                            "hurst_mean_abs": float(np.mean([r["hurst_mean_abs"] for r in hs])),
                            "hurst_mean_abs_seed_sem": sem([r["hurst_mean_abs"] for r in hs]),
                            "hurst_msd": float(np.mean([r["hurst_msd"] for r in hs]))}
        lags = LAGS[LAGS <= det[0].shape[1] // 4]
        st = [displacement_stats(x, lags) for x in det]
        curves = {}
        for key in ("median", "mean_abs", "msd"):
            per = [local_slopes(lags, s_[key])[1] * (0.5 if key == "msd" else 1.0) for s_ in st]
            curves[key] = {"slope": np.mean(per, axis=0).tolist(), "slope_seed_sem": [sem(c) for c in np.array(per).T]}
        mid = local_slopes(lags, st[0]["median"])[0]
        entry["local_slopes"] = {"lag_mid": mid.tolist(), **curves}
        kicks = np.concatenate([np.diff(x, axis=1).ravel() for x in det])
        tail = hill_tail(kicks)
        entry["kick_tail_mu"], entry["kick_tail_mu_err"] = tail["mu"], tail["mu_err"]
        entry["kick_tail_mu_seed_sem"] = sem([hill_tail(np.diff(x, axis=1).ravel())["mu"] for x in det])
        out[str(L)] = entry
        draw[L] = (mid, curves, kicks)
    return out, draw, missing


def main() -> None:
    os.chdir(ROOT)
    pinned, draw, missing = measure(SWEEP)
    free, draw_free, missing_free = measure(FREE) if FREE.exists() else ({}, {}, [])
    numbers: dict = {"source": str(SWEEP.relative_to(ROOT)), "control": str(FREE.relative_to(ROOT)), "test_sites": 16,
                     "windows": list(WINDOWS), "missing": missing + missing_free,
                     "machine": f"{platform.machine()}, {os.cpu_count()} cores", "sizes": pinned, "free": free}
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.3))
    for L, (mid, curves, kicks) in draw.items():
        n = pinned[str(L)]["seeds"]
        tag = f"L = {L}" + ("" if n >= 3 else f" ({n} seed{'s' if n > 1 else ''})")
        c = curves["median"]
        line = ax[0].errorbar(mid, c["slope"], yerr=c["slope_seed_sem"], fmt="o-", ms=3, capsize=2, label=tag)
        ax[1].semilogx(mid, curves["mean_abs"]["slope"], "s-", ms=3, label=tag)
        if L in draw_free:
            fm, fc, _ = draw_free[L]
            ax[0].semilogx(fm, fc["median"]["slope"], ":", color=line[0].get_color(), label=f"L = {L}, free sites")
        a = np.abs(kicks)
        a = a[a > 0]
        edges = np.logspace(math.log10(a.min()), math.log10(a.max()), 50)
        cnt, _ = np.histogram(a, edges)
        ok = cnt > 0
        ax[2].loglog(np.sqrt(edges[1:] * edges[:-1])[ok], (cnt / (a.size * np.diff(edges)))[ok], ".-", label=tag)
    for a_ in ax[:2]:
        a_.set_xscale("log")
        a_.axhline(2 / 3, color="k", lw=0.8, label="2/3 (paper)")
        a_.axhline(0.5, color="k", ls=":", lw=0.8, label="1/2")
        a_.set(xlabel="lag k (avalanches)", ylim=(0.0, 1.2))
    ax[0].axvspan(10, 1000, color="0.9", zorder=0, label="fit window 10 … 1000")
    ax[0].set(ylabel="d log median|Δ_k| / d log k", title="local Hurst exponent, median |Δ| (± seed sem)")
    ax[1].set(ylabel="d log mean|Δ_k| / d log k", title="local exponent, mean |Δ|")
    ax[2].set(xlabel="|ξ| (one-avalanche kick)", ylabel="density", title="kicks on pinned sites")
    for a_ in ax:
        a_.legend(fontsize=7)
    fig.suptitle("2D Picard, 16 pinned test sites, 10⁴ avalanches per seed, transient strain 60 "
                 "(configs/sweeps/noise_pinned_paper.yaml; dotted: free test sites, noise_free_paper.yaml)", fontsize=9)
    fig.tight_layout()
    fig.savefig(OUT / "mechanical_noise_pinned.png", dpi=110)
    (OUT / "mechanical_noise_pinned.json").write_text(json.dumps(numbers, indent=1) + "\n")
    write_table(numbers)
    for kind, rows in (("pinned", pinned), ("free", free)):
        for L, e in rows.items():
            print(kind, L, e["seeds"], {w: f"{e[w]['hurst']:.3f} ± {e[w]['hurst_seed_sem']:.3f} (block "
                                           f"{e[w]['hurst_block_err_mean']:.3f}); mean|Δ| {e[w]['hurst_mean_abs']:.3f}"
                                        for w in WINDOWS}, f"μ {e['kick_tail_mu']:.2f}")


if __name__ == "__main__":
    main()
