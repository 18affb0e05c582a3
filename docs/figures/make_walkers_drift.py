"""N walkers with drift (``configs/fig5_walkers_drift.yaml``, μ = 3/2) at growing N: does θ = μ/2 appear?

Without drift the plateau of P(x) below the kick width σ scales as ``P0 ∝ σ^θ`` with θ = μ/2
(docs/walkers.md). With drift the paper expects the same θ only at very large N (small σ), hidden at
moderate N by the "belly" of P(x). This script runs the drift scene at A = 0.1 and 0.75 for
N = 10³ … ``--n-max`` and measures, per run:

- ``<x_min>`` (block means of the two halves, a stationarity check) and σ = <|ξ|> at M_N = 1/<x_min>;
- ``P0``: the density of x below 0.1 σ (Poisson error; the seeds' spread where there are several);
- the local exponent of ``P0`` against σ between successive N (θ if ``P0 ∝ σ^θ``), with its error;
- the local log–log slope of P(x) at x = 3σ … min(30σ, 0.3) (where a power law x^θ would start).

The transient and the measured events are ``--renewals / <x_min>`` events each (one renewal of the walkers
takes about 1/<x_min> events: each walker drifts a distance of order 1 between reinjections), with
<x_min> extrapolated as ``c N^-2/3`` from the next smaller N, and at least ``--min-kicks / N``. Run files go to
``runs/walkers_drift/`` (kept: a rerun reuses them); the figure and a compact JSON to ``docs/figures/``, the
table between the markers ``<!-- walkers-drift:begin/end -->`` of docs/walkers.md.

    NUMBA_NUM_THREADS=1 python docs/figures/make_walkers_drift.py [--n-max 1000000]
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from epframework.analysis import fit_power_law  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
from fix_doc_symbols import fix_text  # noqa: E402  (<x_min> written as ⟨x_min⟩ outside code)

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
RUNS = ROOT / "runs" / "walkers_drift"
SCENE = ROOT / "configs" / "fig5_walkers_drift.yaml"
MU = 1.5
SIZES = [1000, 10_000, 100_000, 300_000, 1_000_000, 3_000_000, 10_000_000]


def events_for(N: int, done: list[dict], renewals: float, min_kicks: float) -> int:
    """``renewals / <x_min>`` events, <x_min> extrapolated as c N^-2/3 from the largest N already run, and at
    least ``min_kicks / N`` events (the statistics of the small-N runs)."""
    ev = min_kicks / N
    if done:
        last = done[-1]
        ev = max(ev, renewals / (last["xmin_mean"] * (N / last["N"]) ** (-2 / 3)))
    return int(math.ceil(ev / 1000.0) * 1000)


def run(A: float, N: int, seed: int, events: int) -> tuple[Path, float]:
    """Run one point unless its file is complete (as ``ep sweep`` does: into ``PATH.partial``, renamed when
    complete, an interrupted run continued, a file made with other parameters refused); return the path and
    the run's wall time over all its sessions."""
    from epframework.config import load_scene
    from epframework.sweep import point_state, run_point

    path = RUNS / f"A{A}_N{N}_s{seed}.h5"
    every = max(1, 100_000 // N) if N <= 100_000 else max(1, N // 200_000)
    scene = load_scene(SCENE, [f"lattice.shape=[{N}]", f"kernel.A={A}", f"seed={seed}", f"driver.transient={events}",
                               f"driver.avalanches={events}", f"observables.0.every={every}"])
    state, detail = point_state({"scene": scene, "path": str(path)})
    if state in ("stale", "unreadable"):
        raise SystemExit(f"{detail} (delete it to rerun)")
    if state != "done":
        out = run_point(scene.to_json(), str(path))
        print(f"  A = {A}, N = {N}, seed {seed}: {events} + {events} events in {out['seconds']:.0f} s", flush=True)
    with h5py.File(path) as f:
        wall = float(f["checkpoint"].attrs["wall_s"])
    return path, wall


def measure(path: Path, A: float) -> dict:
    """<x_min>, its halves, σ, P0 below 0.1σ and the histogram of one run."""
    from ep_plugins.walkers import TRUNCATED, KickSampler
    from epframework.analysis import block_sem, density_below

    with h5py.File(path) as f:
        g = f["observables/distance_histogram"]
        le, lc, n = g["log_edges"][()], g["log_counts"][()], float(g["samples"][0])
        xm = f["observables/xmin/x_min"][()]
    halves = [h for h in np.array_split(xm, 2)]
    s = KickSampler(TRUNCATED, "power_law_kicks", m_n="xmin", mu=MU, A=A).width(1.0 / float(xm.mean()))
    p0, p0_err = density_below(le, lc, n, 0.1 * s)
    x = np.sqrt(le[1:] * le[:-1])
    p = lc / (n * np.diff(le))
    return {"xmin_mean": float(xm.mean()), "xmin_halves": [float(h.mean()) for h in halves],
            "xmin_halves_err": [float(block_sem(h)) for h in halves], "sigma": s,
            "P0": p0, "P0_err": p0_err, "samples": n,
            "x": x, "p": p, "c": lc}


def local_slope(x, p, c, lo, hi) -> tuple[float, float]:
    """Weighted least-squares slope of log P on log x over [lo, hi] (Poisson errors) and its error."""
    sel = (x >= lo) & (x <= hi) & (c > 0)
    if sel.sum() < 3:
        return float("nan"), float("nan")
    return fit_power_law(x[sel], p[sel], p[sel] / np.sqrt(c[sel]))


def table(out: dict) -> str:
    """Markdown: one row per amplitude and N, from the JSON this script writes."""
    lines = ["| A | N | seeds | events (transient = measured) | <x_min> (first half, second half) | σ | P0 (x < 0.1σ) | "
             "d ln P0 / d ln σ from the previous N | slope of P on [3σ, min(30σ, 0.3)] | run time, s |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for fam in out["families"]:
        for r in fam["rows"]:
            halves = ", ".join("/".join(f"{h:.3g}" for h in hs) for hs in r["xmin_halves"])
            loc = (f"{r['P0_local_exponent']:.3f} ± {r['P0_local_exponent_err']:.3f}" if "P0_local_exponent" in r
                   else "—")
            sl = f"{r['slope_3_to_30_sigma']:.3f}" if r.get("slope_3_to_30_sigma") is not None else "—"
            lines.append(f"| {fam['A']:g} | {r['N']:.0e} | {len(r['seeds'])} | {r['events']} | {r['xmin_mean']:.3g} ({halves}) | "
                         f"{r['sigma']:.3g} | {r['P0']:.4g} ± {r['P0_err']:.2g} | {loc} | {sl} | {r['wall_s']:.0f} |")
    return "\n".join(lines)


def fill_doc(out: dict) -> None:
    """Write the table between the markers ``<!-- walkers-drift:begin/end -->`` of docs/walkers.md."""
    doc = ROOT / "docs" / "walkers.md"
    text = doc.read_text()
    begin, end = "<!-- walkers-drift:begin -->", "<!-- walkers-drift:end -->"
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    doc.write_text(fix_text(head + begin + "\n" + table(out) + "\n" + end + tail))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--amplitudes", type=float, nargs="+", default=[0.1, 0.75])
    ap.add_argument("--n-max", type=int, default=1_000_000)
    ap.add_argument("--renewals", type=float, default=3.0)
    ap.add_argument("--min-kicks", type=float, default=2e9, help="at least this many kicks (events × N) per run")
    ap.add_argument("--seeds-small", type=int, default=2, help="seeds for N ≤ 10⁵ (one above: the cost)")
    a = ap.parse_args()
    RUNS.mkdir(parents=True, exist_ok=True)
    out = {"mu": MU, "theta_expected": MU / 2, "renewals": a.renewals, "families": []}
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    for A in a.amplitudes:
        rows: list[dict] = []
        for N in [n for n in SIZES if n <= a.n_max]:
            ev = events_for(N, rows, a.renewals, a.min_kicks)
            seeds = list(range(1, a.seeds_small + 1)) if N <= 100_000 else [1]
            ms, walls = [], []
            for seed in seeds:
                path, wall = run(A, N, seed, ev)
                ms.append(measure(path, A))
                walls.append(wall)
            P0s = np.array([m["P0"] for m in ms])
            pois = math.sqrt(sum(m["P0_err"] ** 2 for m in ms)) / len(ms)
            spread = float(np.std(P0s, ddof=1) / math.sqrt(len(ms))) if len(ms) > 1 else float("nan")
            m0 = ms[0]
            p = np.mean([m["p"] for m in ms], axis=0)
            c = np.sum([m["c"] for m in ms], axis=0)
            s = float(np.mean([m["sigma"] for m in ms]))
            sl, sle = local_slope(m0["x"], p, c, 3 * s, min(30 * s, 0.3))
            rows.append({"A": A, "N": N, "seeds": seeds, "events": ev, "transient": ev,
                         "xmin_mean": float(np.mean([m["xmin_mean"] for m in ms])),
                         "xmin_halves": [m["xmin_halves"] for m in ms],
                         "xmin_halves_err": [m["xmin_halves_err"] for m in ms],
                         "sigma": s, "P0": float(P0s.mean()), "P0_err": max(pois, spread) if len(ms) > 1 else pois,
                         "P0_err_poisson": pois, "P0_err_seeds": spread,
                         "slope_3_to_30_sigma": sl, "slope_err": sle, "wall_s": float(np.nansum(walls))})
            ok = c > 0
            ax[0].loglog(m0["x"][ok], p[ok], ".-", ms=2, lw=0.5, label=f"A = {A}, N = {N:.0e}")
            ax[1].loglog(m0["x"][ok] / s, p[ok] / s ** (MU / 2), ".-", ms=2, lw=0.5, label=f"A = {A}, N = {N:.0e}")
            print(json.dumps({k: v for k, v in rows[-1].items() if k not in ("xmin_halves", "xmin_halves_err")}),
                  flush=True)
        for r0, r1 in zip(rows, rows[1:], strict=False):
            d = math.log(r1["sigma"] / r0["sigma"])
            r1["P0_local_exponent"] = math.log(r1["P0"] / r0["P0"]) / d
            r1["P0_local_exponent_err"] = math.hypot(r1["P0_err"] / r1["P0"], r0["P0_err"] / r0["P0"]) / abs(d)
        loc = [r for r in rows if "P0_local_exponent" in r]
        ax[2].errorbar([math.sqrt(r["sigma"] * r0["sigma"]) for r0, r in zip(rows, rows[1:], strict=False)],
                       [r["P0_local_exponent"] for r in loc], [r["P0_local_exponent_err"] for r in loc],
                       fmt="o-", label=f"A = {A}")
        out["families"].append({"A": A, "rows": rows})
    ax[0].set(xlabel="x", ylabel="P(x)", title="N walkers with drift, μ = 3/2", xlim=(1e-7, 3), ylim=(1e-3, 3))
    ax[0].legend(fontsize=6)
    ax[1].set(xlabel="x / σ", ylabel="P(x) / σ^0.75", title="rescaled by σ^(μ/2) = σ^0.75", xlim=(1e-4, 1e4))
    ax[2].axhline(MU / 2, color="k", ls="--", lw=0.8, label="μ/2")
    ax[2].set(xscale="log", xlabel="σ (geometric mean of the two sizes)", ylabel="d ln P0 / d ln σ",
              title="local plateau exponent")
    ax[2].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(HERE / "walkers_drift.png", dpi=110)
    from epframework.fss import strict_json

    (HERE / "walkers_drift.json").write_text(json.dumps(strict_json(out), indent=1, allow_nan=False) + "\n")
    fill_doc(strict_json(out))


if __name__ == "__main__":
    main()
