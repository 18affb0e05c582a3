"""Compare the three relaxation orders of the event-driven rule (docs/event_driven.md).

    python docs/figures/make_event_driven.py [--sizes 32 64] [--avalanches 20000] [--seeds 4]

Runs configs/event_driven2d.yaml (imposed strain, transient: two failures per site) at each L × L size
for each order and seed, and writes docs/figures/event_driven_orders.json, the table
docs/figures/event_driven_orders.md (included by hand in docs/event_driven.md) and the figure
docs/figures/event_driven_orders.png (P(x) and the distribution of avalanche sizes).
Error bars: block-averaged standard errors of each seed's series (epframework.analysis.block_sem),
combined over the seeds (sem of the mean of seeds).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("EPFRAMEWORK_DISABLE_PLUGIN_AUTOLOAD", "1")

import h5py  # noqa: E402
import numpy as np  # noqa: E402

from epframework import analysis  # noqa: E402
from epframework.config import load_scene  # noqa: E402
from epframework.simulation import Simulation  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
from fix_doc_symbols import fix_text  # noqa: E402  (<x_min> written as ⟨x_min⟩ outside code)

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "docs" / "figures"
ORDERS = ["random", "extremal", "synchronous"]


def run(order, seed, shape, avalanches, tmp):
    path = Path(tmp) / f"{order}_{seed}.h5"
    scene = load_scene(ROOT / "configs" / "event_driven2d.yaml",
                       [f"lattice.shape={list(shape)}", f"driver.avalanches={avalanches}", f"seed={seed}",
                        f"rule.order={order}", f"output.path={path}"])
    t0 = time.perf_counter()
    Simulation(scene).run(force=True)
    wall = time.perf_counter() - t0
    with h5py.File(path) as f:
        o = f["observables"]
        steady = o["stress/steady"][()].astype(bool)
        d = {
            "size": o["avalanches/size"][()],
            "plastic": o["avalanches/plastic_strain"][()],
            "n_sites": o["avalanches/n_sites"][()].astype(float),
            "steps": o["avalanches/steps"][()].astype(float),
            "stress": o["stress/stress"][()][steady],
            "xmin": o["xmin/x_min"][()],
            "log_edges": o["distance_histogram/log_edges"][()],
            "log_counts": o["distance_histogram/log_counts"][()],
            "samples": float(o["distance_histogram/samples"][0]),
            "transient": int((~steady).sum()),
            "wall_s": wall,
        }
    return d


def combine(series):
    """Mean over seeds of each seed's mean; error: sqrt(Σ sem²)/n_seeds."""
    means = [float(np.mean(s)) for s in series]
    sems = [analysis.block_sem(np.asarray(s)) for s in series]
    return float(np.mean(means)), float(np.sqrt(np.sum(np.square(sems))) / len(series))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="+", default=[32, 64])
    ap.add_argument("--avalanches", type=int, default=20000)
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--no-plot", action="store_true")
    args = ap.parse_args()
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for L in args.sizes:
            shape, n = (L, L), L * L
            for order in ORDERS:
                runs = [run(order, seed, shape, args.avalanches, tmp) for seed in range(1, args.seeds + 1)]
                r = {k: combine([x[k] for x in runs]) for k in ("size", "plastic", "n_sites", "steps", "stress", "xmin")}
                r["plastic_over_n"] = (r["plastic"][0] / n, r["plastic"][1] / n)
                edges = runs[0]["log_edges"]
                counts = sum(x["log_counts"] for x in runs)
                total = sum(x["samples"] for x in runs)
                r["P_x"] = {"edges": edges.tolist(), "density": analysis.density(counts, edges, total).tolist()}
                r["_sizes"] = np.concatenate([x["size"] for x in runs])
                r["transient_avalanches"] = [x["transient"] for x in runs]
                r["wall_s"] = sum(x["wall_s"] for x in runs)
                results[(L, order)] = r
    meta = {"sizes": args.sizes, "seeds": args.seeds, "avalanches_per_seed": args.avalanches,
            "scene": "configs/event_driven2d.yaml"}

    def f(v):
        return f"{v[0]:.4g} ± {v[1]:.2g}"

    lines = [f"L × L, L = {', '.join(map(str, args.sizes))}; {args.seeds} seeds × {args.avalanches} measured avalanches per "
             "size and order, imposed strain, transient: two failures per site (`python docs/figures/make_event_driven.py`).", "",
             "| L | order | <S> (failures) | <n_sites> | <steps> | <Σdσ>/N | <x_min> | flow stress <Σ> | run time |",
             "|---|---|---|---|---|---|---|---|---|"]
    for (L, order), r in results.items():
        lines.append(f"| {L} | {order} | {f(r['size'])} | {f(r['n_sites'])} | {f(r['steps'])} | {f(r['plastic_over_n'])} | "
                     f"{f(r['xmin'])} | {f(r['stress'])} | {r['wall_s']:.1f} s |")
    (OUT / "event_driven_orders.md").write_text(fix_text("\n".join(lines) + "\n"))
    js = {"meta": meta, "runs": [{"L": L, "order": o, **{k: v for k, v in r.items() if not k.startswith("_")}}
                                 for (L, o), r in results.items()]}
    (OUT / "event_driven_orders.json").write_text(json.dumps(js, indent=1))
    print("\n".join(lines))
    if args.no_plot:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    styles = ["o-", "s--", "^:"]
    for (L, order), r in results.items():
        sty = styles[args.sizes.index(L) % 3]
        lab = f"L = {L}, {order}"
        e = np.asarray(r["P_x"]["edges"])
        p = np.asarray(r["P_x"]["density"])
        c = np.sqrt(e[1:] * e[:-1])
        ok = p > 0
        a.loglog(c[ok], p[ok], sty, ms=3, color=f"C{ORDERS.index(order)}", label=lab)
        s = r["_sizes"]
        bins = np.unique(np.round(np.logspace(0, np.log10(max(s.max(), 2)) + 0.01, 30)))
        h, be = np.histogram(s, bins=np.append(bins, bins[-1] * 1.3))
        w = np.diff(be)
        ok = h > 0
        b.loglog(np.sqrt(be[:-1] * be[1:])[ok], (h / (w * s.size))[ok], sty, ms=3, color=f"C{ORDERS.index(order)}", label=lab)
    a.set_xlabel("x = σy − Σ")
    a.set_ylabel("P(x)")
    a.legend(fontsize=7)
    a.set_title("steady state")
    b.set_xlabel("S (failures)")
    b.set_ylabel("P(S)")
    b.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(OUT / "event_driven_orders.png", dpi=110)


if __name__ == "__main__":
    main()
