"""θ of the Lin–Wyart mean-field model (paper eq. 8, ``configs/lin_wyart.yaml``) against the stress Σ, on both
sides of the yield stress Σ_Y.

Σ = 1 − <x> is fixed by the initial condition and conserved exactly (zero-sum kicks). Three protocols:

- **quench** (arrested states, Σ < Σ_Y): x uniform in (−w, 2(1 − Σ) + w) — a fraction w/(2(1 − Σ) + 2w) of the
  sites starts unstable (a quench from a flowing, "hot" state) — and one event (``rule.window: null``) relaxes it
  until no site has x ≤ 0. Each seed gives one arrested state of N sites; θ is fitted by maximum likelihood
  (``fit_tau_mle`` on the x values of all seeds inside the window, θ = −τ), its error by the jackknife over the
  seeds (the seeds are the independent samples). An event longer than ``cap × N`` yields counts as flowing; Σ_Y is the Σ at which
  half of the quenches flow (logistic fit over every seed's Σ and outcome), with the range where both occur.
- **forced** (the stationary ensemble of arrested states that the ``extremal`` driver without shift makes:
  when no site is unstable it forces the weakest to yield, then the avalanche runs to arrest): x uniform in
  (0, 2(1 − Σ)), ``--forced-events`` events after as many transient ones; P(x) from the ``distance_histogram``
  observable.
- **flowing** (Σ > Σ_Y): x uniform in (0, 2(1 − Σ)), events of N/10 yields, the flow goes on across events.

θ is the slope of P(x) ∝ x^θ on a fixed window (``--x-lo``, ``--x-hi``), and the table of θ against the window
is written too. The project's principled window (``epframework.analysis.theta_windows``) needs a plateau P0
that P(x) leaves at a crossover x_c; these P(x) have none (they are flat or nearly flat down to the smallest x
sampled), so a fixed window and the θ(window) table are used instead. Stationarity (forced, flowing): the
means of x_min in the two halves of each measured run, with block errors. Runs are cached under
``runs/lin_wyart_theta/`` (one small ``.npz`` per run: an interrupted script resumes). Writes
``docs/figures/lin_wyart_theta.png`` and ``docs/figures/lin_wyart_theta.json``.

    NUMBA_NUM_THREADS=1 python docs/figures/make_lin_wyart_theta.py            # ~25 min on one core
    NUMBA_NUM_THREADS=1 python docs/figures/make_lin_wyart_theta.py --quick    # a smoke test, ~1 min
"""
from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from epframework.analysis import block_sem, fit_power_law, fit_tau_mle  # noqa: E402
from epframework.config import load_scene  # noqa: E402
from epframework.simulation import Simulation  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
CACHE = Path("runs/lin_wyart_theta")
WINDOWS = [(1e-4, 1e-1), (1e-3, 1e-1), (1e-2, 1e-1), (1e-3, 1e-2)]
EDGES = np.logspace(-6, 0.5, 66)  # 10 bins per decade for the arrested snapshots' P(x)
HIST = {"name": "distance_histogram", "log_min": 1.0e-7, "log_max": 2.0, "bins_per_decade": 10, "lin_max": 2.0,
        "lin_bins": 20}


def simulate(n: int, values: dict, name: str) -> Simulation:
    """Run ``configs/lin_wyart.yaml`` at N = ``n`` with the dotted ``values`` set; the ``.h5`` goes to the cache."""
    sc = load_scene(ROOT / "configs/lin_wyart.yaml", values={"lattice.shape": [n], "output.path": str(CACHE / f"{name}.h5"),
                                                          **values})
    sim = Simulation(sc)
    sim.run(force=True)
    return sim


def quench_values(n: int, sigma: float, w: float, seed: int, cap: float) -> dict:
    """The scene values of one quench: x uniform in (−w, 2(1 − Σ) + w), one event to arrest, at most cap·N yields."""
    return {"rule.initial_min": -w, "rule.initial_max": 2 * (1 - sigma) + w, "rule.window": None,
            "rule.max_yields": int(cap * n), "driver.transient": 0, "driver.avalanches": 1, "seed": seed,
            "observables": []}


def initial_sigma(n: int, sigma: float, w: float, seed: int, cap: float) -> float:
    """Σ = 1 − <x> of the quench's initial draw (conserved by the run; at N = 1000 it scatters by ~0.02 about the
    target)."""
    sc = load_scene(ROOT / "configs/lin_wyart.yaml", values={"lattice.shape": [n], "output.path": str(CACHE / "b.h5"),
                                                          **quench_values(n, sigma, w, seed, cap)})
    sim = Simulation(sc)
    sim.build()
    return 1 - float(np.mean(sim.state["x"]))


def quench(n: int, sigma: float, w: float, seed: int, cap: float) -> dict:
    """One arrested state reached from x uniform in (−w, 2(1 − Σ) + w); ``flowed`` if it took more than cap·N yields."""
    from epframework.api import RunError

    t = time.time()
    try:
        sim = simulate(n, quench_values(n, sigma, w, seed, cap), "quench")
    except RunError:
        return {"flowed": 1, "yields": cap * n, "sigma": initial_sigma(n, sigma, w, seed, cap), "wall_s": time.time() - t}
    x = sim.state["x"]
    counts, _ = np.histogram(x, EDGES)
    return {"flowed": 0, "yields": float(sim.state.counters["steps"]), "sigma": 1 - float(np.mean(x)),
            "x_low": np.sort(x[x < 0.2]), "counts": counts, "x_min": float(x.min()), "wall_s": time.time() - t}


def stationary(n: int, sigma: float, seed: int, window, transient: int, events: int, every: int) -> dict:
    """A forced (``window`` None) or flowing run at stress Σ from x uniform in (0, 2(1 − Σ)): P(x) and x_min."""
    import h5py

    t = time.time()
    sim = simulate(n, {"rule.initial_max": 2 * (1 - sigma), "rule.window": window, "rule.max_yields": 50 * n,
                       "driver.transient": transient, "driver.avalanches": events, "seed": seed,
                       "observables": [{**HIST, "every": every}, {"name": "xmin"}, {"name": "avalanches"},
                                       {"name": "stress"}]}, "stationary")
    with h5py.File(sim.scene.output.path) as f:
        h = f["observables/distance_histogram"]
        out = {"edges": h["log_edges"][()], "counts": h["log_counts"][()], "samples": float(h["samples"][0]),
               "xmin": f["observables/xmin/x_min"][()], "size": f["observables/avalanches/size"][()],
               "stress": f["observables/stress/stress"][()]}
    return {**out, "sigma": float(out["stress"][-1]), "yields": float(out["size"].sum()), "wall_s": time.time() - t}


def cached(key: str, fn, *args) -> dict:
    """``fn(*args)``, stored as ``runs/lin_wyart_theta/<key>.npz`` and read back from there on a rerun."""
    path = CACHE / f"{key}.npz"
    if not path.exists():
        r = fn(*args)
        np.savez(path, **{k: np.asarray(v) for k, v in r.items()})
        print(f"  {key}: {r['wall_s']:.1f} s", flush=True)
    with np.load(path) as z:
        return {k: z[k] if z[k].ndim else z[k].item() for k in z.files}


def theta_mle(x: np.ndarray, lo: float, hi: float) -> float:
    """θ of a density ∝ x^θ on [lo, hi] by maximum likelihood on the values inside (``fit_tau_mle``, θ = −τ)."""
    try:
        return -fit_tau_mle(x, s_min=lo, s_max=hi, min_tail=20)["tau"]
    except ValueError:
        return float("nan")


def theta_pooled(xs: list[np.ndarray], lo: float, hi: float) -> tuple[float, float]:
    """θ by maximum likelihood on the pooled values of every seed, with its jackknife error over the seeds (leave
    one seed out: the seeds are the independent samples, the sites of one arrested state are not)."""
    theta = theta_mle(np.concatenate(xs), lo, hi)
    if len(xs) < 3:
        return theta, float("nan")
    jack = np.array([theta_mle(np.concatenate(xs[:i] + xs[i + 1:]), lo, hi) for i in range(len(xs))])
    n = jack.size
    return theta, float(math.sqrt((n - 1) / n * np.sum((jack - jack.mean()) ** 2)))


def theta_hist(r: dict, lo: float, hi: float) -> float:
    """θ of the histogram of a forced or flowing run on [lo, hi]: least squares on the bins with Poisson weights."""
    e, c = r["edges"], r["counts"]
    x, wd = np.sqrt(e[:-1] * e[1:]), np.diff(e)
    sel = (x >= lo) & (x <= hi) & (c > 0)
    if sel.sum() < 3:
        return float("nan")
    return fit_power_law(x[sel], c[sel] / wd[sel], np.sqrt(c[sel]) / wd[sel])[0]


def mean_err(v) -> tuple[float, float]:
    """Mean and standard error over the seeds (NaN values dropped)."""
    v = np.asarray([a for a in v if np.isfinite(a)], float)
    if v.size == 0:
        return float("nan"), float("nan")
    return float(v.mean()), float(v.std(ddof=1) / math.sqrt(v.size)) if v.size > 1 else float("nan")


def halves(xm: np.ndarray) -> dict:
    """Means of x_min in the two halves of a run, their block errors and the difference in combined errors."""
    a, b = xm[: xm.size // 2], xm[xm.size // 2:]
    ea, eb = block_sem(a), block_sem(b)
    return {"first": float(a.mean()), "second": float(b.mean()), "z": float((b.mean() - a.mean()) / math.hypot(ea, eb))}


def r4(v):
    """Rounded for a compact JSON (4 significant digits; NaN → None)."""
    if isinstance(v, (list, tuple)):
        return [r4(a) for a in v]
    return None if not np.isfinite(v) else float(f"{v:.4g}")


def density_of(counts: np.ndarray, edges: np.ndarray, total: float) -> tuple[np.ndarray, np.ndarray]:
    """Bin centres and probability density of pooled counts (``total`` values histogrammed); NaN in bins with fewer
    than 5 counts (a density read from one or two values is noise on a log scale)."""
    p = np.where(counts >= 5, counts / (total * np.diff(edges)), np.nan)
    return np.sqrt(edges[:-1] * edges[1:]), p


def run_quench(a, n: int, sigmas: list[float], w: float, seeds: list[int]) -> tuple[list[dict], dict]:
    """The arrested states at each Σ (N = ``n``, width ``w``): θ per window, yields, fraction flowed; pooled P(x)."""
    rows, curves = [], {}
    for s in sigmas:
        rs = [cached(f"q_N{n}_S{s}_w{w}_c{a.cap}_s{k}", quench, n, s, w, k, a.cap) for k in seeds]
        for r, k in zip(rs, seeds, strict=True):
            if "sigma" not in r:  # a flowing run cached by an earlier version of this script
                r["sigma"] = initial_sigma(n, s, w, k, a.cap)
        ok = [r for r in rs if not r["flowed"]]
        row = {"N": n, "Sigma_target": s, "w": w, "seeds": len(rs), "flowed": len(rs) - len(ok),
               "per_seed": [[r4(float(r["sigma"])), int(r["flowed"])] for r in rs]}
        if ok:
            row["Sigma"] = r4(float(np.mean([r["sigma"] for r in ok])))
            row["yields_per_N"] = r4(mean_err([r["yields"] / n for r in ok]))
            row["x_min"] = r4(float(np.mean([r["x_min"] for r in ok])))
            for lo, hi in WINDOWS:
                row[f"theta_{lo:g}_{hi:g}"] = r4(theta_pooled([r["x_low"] for r in ok], lo, hi))
            counts = np.sum([r["counts"] for r in ok], axis=0)
            curves[s] = density_of(counts, EDGES, n * len(ok))
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows, curves


def run_stationary(a, kind: str, n: int, sigmas: list[float], seeds: list[int]) -> tuple[list[dict], dict]:
    """Forced or flowing runs at each Σ: θ per window, x_min and its halves, yields per event; pooled P(x)."""
    rows, curves = [], {}
    for s in sigmas:
        if kind == "forced":
            ev, every, win = a.forced_events * n // 1000, max(1, n // 100), None
        else:
            win = n // 10
            ev, every = a.flow_events * n // win, 1
        rs = [cached(f"{kind}_N{n}_S{s}_e{ev}_s{k}", stationary, n, s, k, win, ev, ev, every) for k in seeds]
        h = [halves(r["xmin"]) for r in rs]
        row = {"N": n, "Sigma": r4(float(np.mean([r["sigma"] for r in rs]))), "seeds": len(rs), "events": ev,
               "transient": ev, "yields_per_event": r4(float(np.mean([r["size"].mean() for r in rs]))),
               "x_min": r4(mean_err([r["xmin"].mean() for r in rs])), "halves_z_max": r4(max(abs(v["z"]) for v in h)),
               "stress_ptp": r4(max(float(np.ptp(r["stress"])) for r in rs))}
        for lo, hi in WINDOWS:
            row[f"theta_{lo:g}_{hi:g}"] = r4(mean_err([theta_hist(r, lo, hi) for r in rs]))
        counts = np.sum([r["counts"] for r in rs], axis=0)
        curves[s] = density_of(counts, rs[0]["edges"], sum(r["samples"] for r in rs))  # samples: values
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows, curves


def bracket(rows: list[dict]) -> dict:
    """Σ_Y of the quench at one N from every seed's (Σ, flowed): the range of Σ in which both outcomes occur, and
    the Σ at which half of the quenches flow, from a logistic fit by maximum likelihood (error from its Hessian)."""
    from scipy.optimize import minimize

    pts = np.array([p for r in rows for p in r["per_seed"]], float)
    sig, fl = pts[:, 0], pts[:, 1]
    out = {"arrested_max": float(sig[fl == 0].max()) if np.any(fl == 0) else None,
           "flowed_min": float(sig[fl == 1].min()) if np.any(fl == 1) else None, "quenches": int(fl.size)}
    if not (np.any(fl == 0) and np.any(fl == 1)) or out["arrested_max"] < out["flowed_min"]:
        return out  # no seed flowed, none arrested, or they are separated: then the bracket is all there is

    def nll(p):
        z = (sig - p[0]) / abs(p[1])
        return float(np.sum(np.logaddexp(0, -z) * fl + np.logaddexp(0, z) * (1 - fl)))

    res = minimize(nll, [0.5 * (out["arrested_max"] + out["flowed_min"]), 0.005], method="Nelder-Mead",
                   options={"xatol": 1e-7, "fatol": 1e-9})
    h, p0 = 1e-5, res.x
    hess = np.array([[(nll(p0 + h * (ei + ej)) - nll(p0 + h * (ei - ej)) - nll(p0 - h * (ei - ej)) + nll(p0 - h * (ei + ej)))
                      / (4 * h * h) for ej in np.eye(2)] for ei in np.eye(2)])
    try:
        err = float(math.sqrt(np.linalg.inv(hess)[0, 0]))
    except (np.linalg.LinAlgError, ValueError):
        err = float("nan")
    out.update(half=float(p0[0]), half_err=err, width=float(abs(p0[1])))
    return out


def shape_of_theta(rows: list[dict], key: str) -> dict:
    """Does θ(Σ) of the arrested states vary, and is it monotonic? ``p_degree0``, ``p_degree1``: χ² p-values of a
    weighted constant and straight line through θ ± err against Σ. ``max_rise_sigma`` (``max_drop_sigma``): the
    largest increase (decrease) θ_j − θ_i (θ_i − θ_j) from a smaller Σ_i to a larger Σ_j, in units of the combined
    error. A monotonic θ(Σ) cannot show both; it is called non-monotonic when both exceed 3 (a fit of a parabola
    is no test: it beats the line for any convex curve, monotonic or not)."""
    from scipy.stats import chi2

    q = sorted([r for r in rows if r.get(key) and r[key][1]], key=lambda r: r["Sigma"])
    s, t, e = (np.array(v, float) for v in zip(*[(r["Sigma"], r[key][0], r[key][1]) for r in q], strict=True))
    out = {"Sigma": [float(s.min()), float(s.max())], "theta": [float(t.min()), float(t.max())], "points": len(q)}
    for deg in (0, 1):
        coef = np.polyfit(s, t, deg, w=1 / e)
        out[f"p_degree{deg}"] = float(chi2.sf(np.sum(((np.polyval(coef, s) - t) / e) ** 2), len(q) - deg - 1))
    d = (t[None, :] - t[:, None]) / np.hypot(e[None, :], e[:, None])  # d[i, j]: from Σ_i to Σ_j
    later = np.triu(np.ones_like(d, dtype=bool), 1)
    out["max_rise_sigma"], out["max_drop_sigma"] = float(d[later].max()), float(-d[later].min())
    out["varies"] = out["p_degree0"] < 0.01
    out["non_monotonic"] = min(out["max_rise_sigma"], out["max_drop_sigma"]) > 3
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a smoke test: N = 1000 and 2000, few seeds and events; "
                    "writes into runs/lin_wyart_theta/")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000])
    ap.add_argument("--arrested", type=float, nargs="+",
                    default=[0.1, 0.2, 0.3, 0.35, 0.4, 0.44, 0.47, 0.49, 0.495, 0.497])
    ap.add_argument("--yield-scan", type=float, nargs="+", default=[0.5, 0.505],
                    help="Σ near Σ_Y for the bracket (fewer seeds: most of them flow, which costs cap·N yields)")
    ap.add_argument("--yield-scan-small", type=float, nargs="+", default=[0.46, 0.48, 0.5, 0.52, 0.54, 0.56],
                    help="the same at the smallest N, where the transition is wider")
    ap.add_argument("--forced", type=float, nargs="+", default=[0.3, 0.4, 0.45, 0.48],
                    help="forced Σ (at N = 1000 a draw scatters by ~0.01 about it: stay clear of Σ_Y)")
    ap.add_argument("--forced-large", type=float, nargs="+", default=[0.4, 0.47], help="forced Σ at the larger N")
    ap.add_argument("--flowing", type=float, nargs="+", default=[0.55, 0.65, 0.8])
    ap.add_argument("--seeds", type=int, default=48, help="seeds per Σ for the arrested states")
    ap.add_argument("--scan-seeds", type=int, default=8)
    ap.add_argument("--run-seeds", type=int, default=3, help="seeds per Σ for the forced and flowing runs")
    ap.add_argument("--w", type=float, default=0.5, help="the quench's initial x start at −w")
    ap.add_argument("--w-other", type=float, nargs="+", default=[0.25, 1.0], help="other widths (preparation)")
    ap.add_argument("--w-sigmas", type=float, nargs="+", default=[0.3, 0.47])
    ap.add_argument("--cap", type=float, default=4.0, help="a quench with more than cap·N yields flows")
    ap.add_argument("--forced-events", type=int, default=4000, help="forced events per 1000 sites (as many transient)")
    ap.add_argument("--flow-events", type=int, default=10, help="measured yields per site in a flowing run "
                    "(as many transient)")
    ap.add_argument("--x-lo", type=float, default=1e-3)
    ap.add_argument("--x-hi", type=float, default=1e-1)
    a = ap.parse_args()
    if a.quick:
        a.sizes, a.arrested, a.yield_scan, a.yield_scan_small = [1000, 2000], [0.3, 0.47], [0.5], [0.5, 0.54]
        a.forced, a.forced_large, a.flowing, a.seeds, a.scan_seeds, a.w_other, a.w_sigmas = [0.45], [0.45], [0.65], 4, 2, [1.0], [0.3]
        a.forced_events, a.flow_events = 1000, 4
    if (a.x_lo, a.x_hi) not in WINDOWS:
        WINDOWS.insert(0, (a.x_lo, a.x_hi))
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    CACHE.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    key = f"theta_{a.x_lo:g}_{a.x_hi:g}"
    out = {"model": "Lin–Wyart eq. 8, A = 0.1, mu = 1, M_N = N, x_reset = 1, zero-sum kicks",
           "window": [a.x_lo, a.x_hi], "windows": [list(w) for w in WINDOWS], "cap_yields_per_N": a.cap,
           "quench_w": a.w, "arrested": [], "preparation": [], "yield_stress": {}, "forced": [], "flowing": []}
    curves = {}
    for i, n in enumerate(a.sizes):
        small = i == 0 and len(a.sizes) > 1
        seeds = list(range(1, a.seeds + 1))
        rows, c = run_quench(a, n, a.arrested, a.w, seeds)
        scan, cs = run_quench(a, n, a.yield_scan_small if small else a.yield_scan, a.w, list(range(1, a.scan_seeds + 1)))
        out["arrested"] += rows + scan
        out["yield_stress"][str(n)] = bracket(rows + scan)
        curves[("quench", n)] = {**c, **cs}
        if n == a.sizes[-1]:
            for w in a.w_other:
                out["preparation"] += run_quench(a, n, a.w_sigmas, w, list(range(1, a.seeds // 2 + 1)))[0]
        for kind, sig in (("forced", a.forced), ("flowing", a.flowing)):
            if kind == "forced" and n != a.sizes[0]:
                sig = a.forced_large  # fewer at the larger N: near Σ_Y the forced avalanches make them costly
            rows, c = run_stationary(a, kind, n, sig, list(range(1, a.run_seeds + 1)))
            out[kind] += rows
            curves[(kind, n)] = c
    n = a.sizes[-1]
    out["summary"] = {"N": n, "arrested": shape_of_theta([r for r in out["arrested"] if r["N"] == n and r["w"] == a.w
                                                          and r["Sigma_target"] in a.arrested], key),
                      "flowing": {"Sigma": [min(r["Sigma"] for r in out["flowing"] if r["N"] == n),
                                            max(r["Sigma"] for r in out["flowing"] if r["N"] == n)],
                                  "theta_abs_max": max(abs(r[key][0]) + (r[key][1] or 0)
                                                       for r in out["flowing"] if r["N"] == n)},
                      "yield_stress": out["yield_stress"][str(n)]}
    out["minutes"] = round((time.time() - t0) / 60, 1)
    dest = CACHE if a.quick else HERE  # the smoke test leaves the committed figure alone
    (dest / "lin_wyart_theta.json").write_text(json.dumps(out, separators=(",", ":")) + "\n")
    figure(a, out, curves, key, dest)
    print(f"done in {out['minutes']} min (with the cached runs)")


def figure(a, out: dict, curves: dict, key: str, dest: Path) -> None:
    """P(x) of the arrested, forced and flowing states at the largest N; θ against Σ; θ against the window."""
    n = a.sizes[-1]
    fig, ax = plt.subplots(2, 2, figsize=(11, 8.5))
    shown = a.arrested[::2] + a.arrested[-1:] if len(a.arrested) > 3 else a.arrested
    for s in shown:
        if s in curves.get(("quench", n), {}):
            x, p = curves[("quench", n)][s]
            ax[0, 0].loglog(x, p, ".-", ms=3, label=f"Σ ≈ {s:g}")
    for kind, style in (("forced", ".-"), ("flowing", ".--")):
        for s, (x, p) in sorted(curves.get((kind, n), {}).items()):
            ax[0, 1].loglog(x, p, style, ms=3, label=f"{kind} Σ ≈ {s:g}")
    for axx in ax[0]:
        axx.axvspan(a.x_lo, a.x_hi, color="gray", alpha=0.12)
        axx.set(xlabel="x", ylabel="P(x)")
        axx.legend(fontsize=7, ncol=2)
    ax[0, 0].set_title(f"arrested states after a quench, N = {n}, {a.seeds} seeds (bins with ≥ 5 values)", fontsize=9)
    ax[0, 1].set_title(f"forced-yield ensemble (gapped) and flowing state, N = {n}", fontsize=9)
    axt = ax[1, 0]
    for n_, mk in zip(a.sizes, "os^", strict=False):
        q = [r for r in out["arrested"] if r["N"] == n_ and r["Sigma_target"] in a.arrested and r.get(key)
             and r[key][1] is not None]
        line = axt.errorbar([r["Sigma"] for r in q], [r[key][0] for r in q], [r[key][1] for r in q], fmt=mk + "-",
                            ms=4, capsize=2, label=f"arrested (quench), N = {n_}")
        col = line.lines[0].get_color()
        f = [r for r in out["flowing"] if r["N"] == n_]
        axt.errorbar([r["Sigma"] for r in f], [r[key][0] for r in f], [r[key][1] or 0 for r in f], fmt=mk + "--",
                     mfc="none", ms=5, color=col, label=f"flowing, N = {n_}")
        ys = out["yield_stress"].get(str(n_), {})
        if ys.get("arrested_max") is not None and ys.get("flowed_min") is not None:
            lo, hi = sorted([ys["arrested_max"], ys["flowed_min"]])
            axt.axvspan(lo, max(hi, lo + 0.001), color=col, alpha=0.2)
    axt.axhline(0, color="k", lw=0.5)
    axt.set(xlabel="Σ", ylabel=f"θ on [{a.x_lo:g}, {a.x_hi:g}]",
            title="θ(Σ); band: Σ_Y (where quenches of both outcomes occur)")
    axt.legend(fontsize=7)
    axw = ax[1, 1]
    for (lo, hi), mk in zip(WINDOWS, "osd^v", strict=False):
        k = f"theta_{lo:g}_{hi:g}"
        q = [r for r in out["arrested"] if r["N"] == n and r["Sigma_target"] in a.arrested and r.get(k)
             and r[k][1] is not None]
        axw.errorbar([r["Sigma"] for r in q], [r[k][0] for r in q], [r[k][1] for r in q], fmt=mk + "-", ms=4,
                     capsize=2, label=f"[{lo:g}, {hi:g}]")
    axw.axhline(0, color="k", lw=0.5)
    axw.set(xlabel="Σ", ylabel="θ", title=f"arrested states, N = {n}: θ against the window")
    axw.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(dest / "lin_wyart_theta.png", dpi=100)


if __name__ == "__main__":
    main()
