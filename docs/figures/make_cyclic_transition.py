"""The yielding transition of the 2D Picard model under athermal quasistatic cyclic shear, at small sizes
(docs/cyclic.md): from the campaign configs/sweeps/cyclic2d_amplitude.yaml and its L = 64 and 128 parts
cyclic2d_amplitude_64.yaml and cyclic2d_amplitude_128.yaml (strain amplitude γmax × L × seeds, each run ending
at its first absorbing state or at the cycle cap), the fraction of runs absorbed, the cycles to absorption, the plastic activity of the runs
that kept yielding, and the amplitude where the absorbed fraction crosses 1/2.

    ep sweep configs/sweeps/cyclic2d_amplitude.yaml                             # the runs (resumable)
    ep sweep configs/sweeps/cyclic2d_amplitude_64.yaml                          # L = 64
    ep sweep configs/sweeps/cyclic2d_amplitude_128.yaml                         # L = 128
    PYTHONPATH=.:plugins python docs/figures/make_cyclic_transition.py --save-records   # run files → records
    PYTHONPATH=.:plugins python docs/figures/make_cyclic_transition.py          # records → table, figure

``--save-records`` writes one small JSON record per complete run (``NAME.run.json``, what the analysis needs)
under docs/figures/records/cyclic2d_amplitude/, which are committed; without it the script reads only those
records. It writes docs/figures/cyclic_transition.{png,json} and the table between the markers in
docs/cyclic.md. The analysis functions (:func:`cell_stats`, :func:`crossing`, :func:`critical_amplitude`) are
tested on synthetic records in tests/test_cyclic_transition.py.
"""
from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "docs" / "figures"
# the campaign: L = 16 and 32, and L = 64 and 128 at fewer amplitudes and seeds (same scene and cycle cap)
SWEEPS = tuple(ROOT / "configs" / "sweeps" / f"cyclic2d_amplitude{part}.yaml" for part in ("", "_64", "_128", "_256"))
RECORDS = OUT / "records" / "cyclic2d_amplitude"
DOC = ROOT / "docs" / "cyclic.md"
BEGIN, END = "<!-- cyclic-transition:begin -->", "<!-- cyclic-transition:end -->"
RECORD_FORMAT = "epframework-cyclic-record/1"
LAST = 20  # the activity of a run that did not absorb: the mean yielded sites over its last LAST cycles
N_BOOT = 2000  # bootstrap resamples of the runs of each cell for the error of the crossing
BOOT_SEED = 20261221  # fixed, so that the committed table is regenerated exactly from the committed records
Z1 = 1.0  # the Wilson interval of the absorbed fraction: 68 % (one standard deviation)


def strict(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by None, for strict JSON (null, not NaN)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict(v) for v in obj]
    return obj



def amp(a: float) -> str:
    """An amplitude with two decimals, more where the grid is finer (0.785, 0.7925)."""
    return f"{a:.2f}" if abs(round(a, 2) - a) < 1e-12 else f"{a:g}"


def record_from_run(path: Path) -> dict[str, Any]:
    """The compact record of one run file: scene parameters, cycle cap, whether and when it absorbed, and the
    sites that yielded in each of its last :data:`LAST` cycles."""
    import h5py

    from ep_plugins.cyclic import CyclicObservable

    with h5py.File(path, "r") as f:
        scene = json.loads(f.attrs["scene"])
        g = f["observables/cyclic"]
        summary = CyclicObservable.summarize(g)
        yielded = np.asarray(g["yielded_sites"][()], dtype=np.int64)
        wall = float(f["timing"].attrs["wall_s"]) if "timing" in f else float("nan")
        complete = bool(f.attrs.get("complete", False))
    drv = scene["driver"]
    return {"format": RECORD_FORMAT, "source": path.stem, "complete": complete,
            "L": int(scene["lattice"]["shape"][0]), "shape": list(scene["lattice"]["shape"]),
            "amplitude": float(drv["amplitude"]), "seed": int(scene["seed"]), "cycle_cap": int(drv["cycles"]),
            "tolerance": float(drv["tolerance"]), "cycles": int(summary["cycles"]),
            "absorbing": bool(summary["absorbing"]), "absorbing_cycle": summary["absorbing_cycle"],
            "detected_cycle": summary.get("detected_cycle"), "period": summary["period"],
            "yielded_last": yielded[-LAST:].tolist(), "mean_yielded_sites": float(yielded.mean()) if yielded.size else 0.0,
            "wall_s": wall}  # NaN (null in the record) when the run file has no timing


def save_records(sweeps: tuple[Path, ...] = SWEEPS, dest: Path = RECORDS) -> list[str]:
    """Write the record of every complete run of the sweeps; return the names of the points with no complete run."""
    from epframework.sweep import plan

    points = [p for sweep in sweeps for p in plan(sweep)[1]]
    dest.mkdir(parents=True, exist_ok=True)
    missing = []
    for p in points:
        path = Path(p["path"])
        if not path.exists():
            missing.append(p["name"])
            continue
        rec = record_from_run(path)
        (dest / f"{p['name']}.run.json").write_text(json.dumps(strict(rec), indent=1, allow_nan=False) + "\n")
    return missing


def load_records(src: Path = RECORDS) -> list[dict[str, Any]]:
    """The records under ``src`` (complete runs only), sorted by name."""
    out = []
    for f in sorted(src.glob("*.run.json")):
        r = json.loads(f.read_text())
        if r.get("format") == RECORD_FORMAT and r.get("complete", True):
            out.append(r)
    return out


# ---- analysis --------------------------------------------------------------------------------------------
def absorbed_by(r: dict[str, Any], cap: int | None = None) -> bool:
    """Whether the run was found absorbed within ``cap`` cycles (its own cycle cap when None): the recurrence is
    detected at ``detected_cycle`` (the absorbing cycle + the period)."""
    if not r["absorbing"]:
        return False
    return cap is None or int(r["detected_cycle"]) <= cap


def wilson(k: int, n: int, z: float = Z1) -> tuple[float, float]:
    """The Wilson score interval of a binomial fraction k/n (z standard deviations)."""
    if n == 0:
        return float("nan"), float("nan")
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def cell_stats(records: list[dict[str, Any]], cap: int | None = None) -> dict[int, list[dict[str, Any]]]:
    """Per L, one row per amplitude: runs, absorbed fraction (with its binomial standard error and Wilson 68 %
    interval), the cycles to absorption (``absorbing_cycle``) of the absorbed runs, and the mean yielded sites
    per cycle over the last :data:`LAST` cycles of the others. ``cap`` censors at fewer cycles than run."""
    cells: dict[tuple[int, float], list[dict[str, Any]]] = {}
    for r in records:
        cells.setdefault((int(r["L"]), float(r["amplitude"])), []).append(r)
    out: dict[int, list[dict[str, Any]]] = {}
    for (L, a) in sorted(cells):
        rs = cells[(L, a)]
        n = len(rs)
        ab = [r for r in rs if absorbed_by(r, cap)]
        alive = [r for r in rs if not absorbed_by(r, cap)]
        k = len(ab)
        f = k / n
        t = np.array([r["absorbing_cycle"] for r in ab], dtype=float)
        act = np.array([np.mean(r["yielded_last"]) for r in alive if cap is None and r["yielded_last"]], dtype=float)
        lo, hi = wilson(k, n)
        out.setdefault(L, []).append({
            "amplitude": a, "runs": n, "absorbed": k, "fraction": f, "fraction_err": math.sqrt(f * (1 - f) / n),
            "wilson_lo": lo, "wilson_hi": hi,
            "cycle_cap": int(cap if cap is not None else min(r["cycle_cap"] for r in rs)),
            "median_cycles": float(np.median(t)) if t.size else float("nan"),
            "mean_cycles": float(t.mean()) if t.size else float("nan"),
            "max_cycles": float(t.max()) if t.size else float("nan"),
            "active_runs": len(alive),
            "yielded_last_mean": float(act.mean()) if act.size else float("nan"),
            "yielded_last_sem": float(act.std(ddof=1) / math.sqrt(act.size)) if act.size >= 2 else float("nan"),
            "yielded_last_per_site": float(act.mean() / L ** 2) if act.size else float("nan")})
    return out


def isotonic_decreasing(y: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The weighted least-squares non-increasing fit of y (pool adjacent violators)."""
    blocks: list[list[float]] = []  # [value, weight, count]
    for yi, wi in zip(y.astype(float), w.astype(float), strict=True):
        blocks.append([yi, wi, 1])
        while len(blocks) > 1 and blocks[-2][0] < blocks[-1][0]:
            v2, w2, c2 = blocks.pop()
            v1, w1, c1 = blocks.pop()
            blocks.append([(v1 * w1 + v2 * w2) / (w1 + w2), w1 + w2, c1 + c2])
    return np.concatenate([np.full(int(c), v) for v, _, c in blocks])


def crossing(amps, fraction, weights=None, level: float = 0.5) -> float:
    """The amplitude where the absorbed fraction crosses ``level`` going up in γmax: the fraction is first made
    non-increasing (weighted isotonic fit, weights = runs per cell), then interpolated linearly between the
    last amplitude above the level and the first at or below it. NaN when the grid does not bracket it."""
    a = np.asarray(amps, float)
    order = np.argsort(a)
    a = a[order]
    f = np.asarray(fraction, float)[order]
    w = np.ones_like(f) if weights is None else np.asarray(weights, float)[order]
    g = isotonic_decreasing(f, w) - level
    for i in range(len(a) - 1):
        if g[i] > 0 >= g[i + 1]:
            return float(a[i] + (a[i + 1] - a[i]) * g[i] / (g[i] - g[i + 1]))
    return float("nan")


def critical_amplitude(records: list[dict[str, Any]], cap: int | None = None, n_boot: int = N_BOOT,
                       seed: int = BOOT_SEED) -> dict[int, dict[str, Any]]:
    """Per L: the crossing of the absorbed fraction through 1/2 and its bootstrap error (the runs of every
    amplitude resampled with replacement, ``n_boot`` times; the standard deviation, the 16–84 % range, and the
    share of resamples whose crossing the grid does not bracket)."""
    rng = np.random.default_rng(seed)
    by: dict[int, dict[float, list[bool]]] = {}
    for r in records:
        by.setdefault(int(r["L"]), {}).setdefault(float(r["amplitude"]), []).append(absorbed_by(r, cap))
    out = {}
    for L in sorted(by):
        amps = sorted(by[L])
        flags = [np.asarray(by[L][a], dtype=float) for a in amps]
        n = [x.size for x in flags]
        gc = crossing(amps, [x.mean() for x in flags], n)
        boot = np.empty(n_boot)
        for b in range(n_boot):
            boot[b] = crossing(amps, [x[rng.integers(0, x.size, x.size)].mean() for x in flags], n)
        ok = boot[np.isfinite(boot)]
        out[L] = {"gamma_c": gc, "boot_std": float(ok.std(ddof=1)) if ok.size >= 2 else float("nan"),
                  "boot_p16": float(np.percentile(ok, 16)) if ok.size else float("nan"),
                  "boot_p84": float(np.percentile(ok, 84)) if ok.size else float("nan"),
                  "boot_unbracketed": float(1 - ok.size / n_boot) if n_boot else float("nan"), "runs": int(sum(n)),
                  "amplitudes": [float(a) for a in amps]}
    return out


def bracket_width(amps: list[float], gc: float) -> float:
    """The width of the grid interval ``[a_k, a_{k+1}]`` that holds the crossing ``gc`` (0 on a grid point or
    outside the grid, NaN for a NaN crossing)."""
    if not math.isfinite(gc):
        return float("nan")
    for lo, hi in zip(amps, amps[1:], strict=False):
        if lo < gc < hi:
            return float(hi - lo)
    return 0.0


def crossing_error(v: dict[str, Any]) -> float:
    """The error of one size's crossing for the finite-size fit: the larger of the bootstrap's standard
    deviation and the grid's resolution. A crossing that every resample puts in the same grid interval (all runs
    on one side at each of its two amplitudes) has a bootstrap spread of 0 but is only known to lie in that
    interval, of width h: uniform there, a standard deviation h/√12."""
    h = bracket_width(v["amplitudes"], v["gamma_c"])
    boot = v["boot_std"] if math.isfinite(v["boot_std"]) else 0.0
    return float(max(boot, h / math.sqrt(12.0)))


def finite_size_fit(crit: dict[int, dict[str, Any]]) -> dict[str, Any]:
    """Weighted least squares of ``γc(L) = γ∞ + a L^(−b)`` over the sizes (errors :func:`crossing_error`):
    the parameters with their errors (the covariance scaled by the reduced χ² where it exceeds 1), χ²/dof, and
    the sizes. None of the three is fixed; with fewer than four sizes no fit is made."""
    from scipy.optimize import curve_fit

    Ls = np.array(sorted(int(L) for L in crit), dtype=float)
    y = np.array([crit[int(L)]["gamma_c"] for L in Ls])
    e = np.array([crossing_error(crit[int(L)]) for L in Ls])
    ok = np.isfinite(y) & (e > 0)
    Ls, y, e = Ls[ok], y[ok], e[ok]
    if Ls.size < 4:
        return {"sizes": [int(L) for L in Ls], "fitted": False}

    def model(L, g, a, b):
        return g + a * L ** (-b)

    p, cov = curve_fit(model, Ls, y, p0=(float(y[-1]), float((y[0] - y[-1]) * Ls[0]), 1.0), sigma=e,
                       absolute_sigma=True, maxfev=20000)
    dof = Ls.size - 3
    chi2 = float(np.sum(((y - model(Ls, *p)) / e) ** 2) / dof) if dof > 0 else float("nan")
    cov = cov * max(chi2, 1.0) if math.isfinite(chi2) else cov
    err = np.sqrt(np.diag(cov))
    return {"sizes": [int(L) for L in Ls], "fitted": True, "gamma_inf": float(p[0]), "gamma_inf_err": float(err[0]),
            "a": float(p[1]), "a_err": float(err[1]), "b": float(p[2]), "b_err": float(err[2]), "chi2_dof": chi2,
            "errors": [float(x) for x in e]}


def analyse(records: list[dict[str, Any]], caps: tuple[int, ...] = (50, 100, 200)) -> dict[str, Any]:
    """Everything the table, the figure and the JSON need: per-cell numbers, the crossing per L at the cycle
    cap run and, censoring the same runs at fewer cycles, at each of ``caps`` (how the estimate moves with the
    cap)."""
    cap_run = min(int(r["cycle_cap"]) for r in records)
    cells = cell_stats(records)
    crit = critical_amplitude(records)
    by_cap = {str(c): {str(L): v["gamma_c"] for L, v in critical_amplitude(records, cap=c, n_boot=0).items()}
              for c in caps if c < cap_run}
    by_cap[str(cap_run)] = {str(L): v["gamma_c"] for L, v in crit.items()}
    return {"cycle_cap": cap_run, "runs": len(records), "last_cycles": LAST, "n_boot": N_BOOT,
            "cells": {str(L): rows for L, rows in cells.items()}, "critical": {str(L): v for L, v in crit.items()},
            "critical_by_cap": by_cap, "fit": finite_size_fit(crit),
            "wall_s": {str(L): float(np.nansum([np.nan if r["wall_s"] is None else r["wall_s"] for r in records
                                                 if r["L"] == L])) for L in cells}}


# ---- output ----------------------------------------------------------------------------------------------
def fmt(x: float, nd: int = 1) -> str:
    return "–" if not math.isfinite(x) else f"{x:.{nd}f}"


def table(res: dict[str, Any]) -> str:
    """The markdown written between the markers in docs/cyclic.md."""
    cap = res["cycle_cap"]
    lines = [f"Cycle cap {cap}; activity: mean distinct sites yielding per cycle over the last {res['last_cycles']} "
             "cycles of the runs not absorbed (± standard error over runs). Absorbed fraction ± its binomial "
             "standard error √(f(1−f)/n), and the Wilson 68 % interval.", "",
             "| L | γmax | runs | absorbed | fraction | Wilson 68 % | median cycles to absorption | mean | max "
             "| not absorbed | activity (sites/cycle) | per site |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for L, rows in res["cells"].items():
        for c in rows:
            act = "–" if not math.isfinite(c["yielded_last_mean"]) else (
                f"{c['yielded_last_mean']:.1f} ± {fmt(c['yielded_last_sem'])}")
            lines.append(f"| {L} | {amp(c['amplitude'])} | {c['runs']} | {c['absorbed']} | {c['fraction']:.2f} ± "
                         f"{c['fraction_err']:.2f} | [{c['wilson_lo']:.2f}, {c['wilson_hi']:.2f}] | "
                         f"{fmt(c['median_cycles'])} | {fmt(c['mean_cycles'])} | {fmt(c['max_cycles'], 0)} | "
                         f"{c['active_runs']} | {act} | {fmt(c['yielded_last_per_site'], 3)} |")
    lines += ["", f"Crossing of the absorbed fraction through 1/2 (isotonic fit, linear interpolation; bootstrap over "
              f"runs, {res['n_boot']} resamples):", "",
              "| L | runs | γc (cap " + str(cap) + ") | bootstrap std | 16–84 % | resamples not bracketed | "
              + " | ".join(f"γc (cap {c})" for c in res["critical_by_cap"] if int(c) != cap) + " | run time (wall, sum) |",
              "|---|---|---|---|---|---|" + "---|" * (len(res["critical_by_cap"]) - 1) + "---|"]
    for L, v in res["critical"].items():
        other = " | ".join(fmt(res["critical_by_cap"][c][L], 3) for c in res["critical_by_cap"] if int(c) != cap)
        lines.append(f"| {L} | {v['runs']} | {fmt(v['gamma_c'], 3)} | {fmt(v['boot_std'], 3)} | "
                     f"[{fmt(v['boot_p16'], 3)}, {fmt(v['boot_p84'], 3)}] | {v['boot_unbracketed']:.3f} | {other} | "
                     f"{res['wall_s'][L] / 60:.1f} min |")
    f = res.get("fit", {})
    if f.get("fitted"):
        lines += ["", f"Finite-size fit γc(L) = γ∞ + a L^(−b) over L = {f['sizes'][0]}…{f['sizes'][-1]} (weighted least "
                  "squares; each crossing's error is the larger of its bootstrap spread and h/√12, h the width of the "
                  "grid interval holding it, which is all that bounds it where every run on each side agrees: "
                  + ", ".join(f"{e:.4f}" for e in f["errors"]) + "): "
                  f"γ∞ = {f['gamma_inf']:.4f} ± {f['gamma_inf_err']:.4f}, b = {f['b']:.2f} ± {f['b_err']:.2f}, "
                  f"a = {f['a']:.3g} ± {f['a_err']:.2g}, χ²/dof = {f['chi2_dof']:.2f} "
                  f"({len(f['sizes']) - 3} degrees of freedom)."]
    return "\n".join(lines)


def write_table(res: dict[str, Any], doc: Path = DOC) -> None:
    text = doc.read_text()
    if BEGIN not in text or END not in text:
        raise SystemExit(f"{doc}: no markers {BEGIN} … {END}")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    doc.write_text(f"{head}{BEGIN}\n{table(res)}\n{END}{tail}")


def figure(res: dict[str, Any], path: Path) -> None:
    os.environ.setdefault("EPFRAMEWORK_DISABLE_PLUGIN_AUTOLOAD", "1")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2, ax3) = plt.subplots(1, 3, figsize=(15, 4))
    for L, rows in res["cells"].items():
        a = np.array([c["amplitude"] for c in rows])
        f = np.array([c["fraction"] for c in rows])
        err = np.array([[c["fraction"] - c["wilson_lo"] for c in rows], [c["wilson_hi"] - c["fraction"] for c in rows]])
        line = ax1.errorbar(a, f, yerr=err, marker="o", capsize=3, label=f"L = {L} ({rows[0]['runs']} runs/point)")
        gc = res["critical"][L]["gamma_c"]
        if math.isfinite(gc):
            ax1.axvline(gc, color=line[0].get_color(), ls=":", lw=1)
        med = np.array([c["median_cycles"] for c in rows])
        mean = np.array([c["mean_cycles"] for c in rows])
        ok = np.isfinite(med)
        # an absorbed run at cycle 0 (the first cycle already elastic) is drawn at 0.5 on the log axis
        ax2.plot(a[ok], np.maximum(med[ok], 0.5), marker="o", color=line[0].get_color(), label=f"L = {L}, median")
        ax2.plot(a[ok], np.maximum(mean[ok], 0.5), marker="s", ls="--", mfc="none", color=line[0].get_color(),
                 label=f"L = {L}, mean")
    ax1.axhline(0.5, color="0.6", lw=0.8)
    ax1.set_xlabel("strain amplitude γmax")
    ax1.set_ylabel(f"fraction absorbed within {res['cycle_cap']} cycles")
    ax1.legend(fontsize=8)
    ax2.axhline(res["cycle_cap"], color="0.5", ls=":", lw=1, label="cycle cap")
    ax2.set_yscale("log")
    ax2.set_xlabel("strain amplitude γmax")
    ax2.set_ylabel("cycles to absorption (absorbed runs)")
    ax2.legend(fontsize=8)
    fit = res.get("fit", {})
    Ls = [int(L) for L in res["critical"]]
    gcs = [res["critical"][str(L)]["gamma_c"] for L in Ls]
    errs = [crossing_error(res["critical"][str(L)]) for L in Ls]
    ax3.errorbar(Ls, gcs, yerr=errs, marker="o", ls="none", capsize=3, color="k", label="crossing of 1/2")
    if fit.get("fitted"):
        xs = np.geomspace(min(Ls), 4 * max(Ls), 100)
        ax3.plot(xs, fit["gamma_inf"] + fit["a"] * xs ** (-fit["b"]), color="C3",
                 label=f"γ∞ + a L^(−b): γ∞ = {fit['gamma_inf']:.3f} ± {fit['gamma_inf_err']:.3f}, b = {fit['b']:.2f} ± "
                       f"{fit['b_err']:.2f}")
        ax3.axhline(fit["gamma_inf"], color="C3", ls=":", lw=1)
    ax3.set_xscale("log", base=2)
    ax3.set_xlabel("L")
    ax3.set_ylabel("γc(L)")
    ax3.legend(fontsize=8)
    fig.suptitle("2D Picard, athermal quasistatic cyclic shear: absorbing states")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--save-records", action="store_true", help="first write the records from the sweep's run files")
    args = ap.parse_args()
    if args.save_records:
        missing = save_records()
        if missing:
            print(f"{len(missing)} points with no complete run: {', '.join(missing[:5])} ...")
    records = load_records()
    if not records:
        raise SystemExit(f"no records under {RECORDS}")
    res = analyse(records)
    (OUT / "cyclic_transition.json").write_text(json.dumps(strict(res), indent=1, allow_nan=False) + "\n")
    figure(res, OUT / "cyclic_transition.png")
    write_table(res)
    print(table(res))


if __name__ == "__main__":
    main()
