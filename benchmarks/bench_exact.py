"""Benchmark of the exact continuous-time scheme against forward Euler at dt = 0.01 and dt = 0.05.

    python benchmarks/bench_exact.py            # ~10 min on 2 shared cores; writes results/bench_exact.json
    python benchmarks/bench_exact.py --quick    # L = 32, 64 and 3D L = 16 only

2D Picard (Eshelby, κ = 1) at L = 32…512 and 3D at L = 16, 32, quasistatic steady state. Per size, in
one process: the exact scheme runs the transient (to the loaded strain below, capped in wall time),
then its state (stress, initial stress, plastic strain, loaded strain) is copied into two Euler runs
(dt = 0.01 and 0.05) of the same scene. The three then run M avalanches each, interleaved in 8 chunks
(exact, Euler 0.01, Euler 0.05, exact, ...) so that the machine's load falls on all three alike; from
the same state each follows its own trajectory. Reported: ms per avalanche (load + relax, no
observables), events per avalanche (exact: activations, deactivations and syncs; Euler: integration
steps), µs per event, thinning proposals per avalanche, and the ratios Euler / exact of the time per
avalanche. The avalanche size distribution is broad, so the per-avalanche means have a statistical
error of several % at the smaller M (printed: the standard error of the exact scheme's mean
avalanche size, relative).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, Driven, scene  # noqa: E402

# (dim, L, transient strain, measured avalanches per scheme, transient wall-time cap in s)
SIZES = [
    (2, 32, 2.0, 4000, 60),
    (2, 64, 1.5, 1500, 60),
    (2, 128, 1.0, 400, 90),
    (2, 256, 0.9, 120, 120),
    (2, 512, 0.9, 24, 150),
    (3, 16, 1.5, 1000, 60),
    (3, 32, 1.0, 80, 120),
]
QUICK = [(2, 32, 2.0, 1000, 30), (2, 64, 1.5, 300, 30), (3, 16, 1.5, 300, 30)]
COPY = ("sigma", "sigma0", "eps", "threshold", "active")


def bench_size(dim, L, transient, m, cap):
    shape = (L,) * dim
    runs = {"exact": Driven(scene(shape, scheme="exact")),
            "euler_0.01": Driven(scene(shape, dt=0.01)),
            "euler_0.05": Driven(scene(shape, dt=0.05))}
    ex = runs["exact"]
    t_tr = ex.to_strain(transient, max_s=cap)
    strain_tr = float(ex.c["strain"])  # reached by the transient (less than asked if the cap stopped it)
    for d in runs.values():
        if d is not ex:
            for k in COPY:
                d.state[k][...] = ex.state[k]
            d.c["strain"] = ex.c["strain"]
    res = {k: {"s": 0.0, "events": 0, "sizes": []} for k in runs}
    props0 = ex.sim.rule.scheme.av.counts["proposals"]
    chunk = max(1, m // 8)
    done = 0
    while done < m:
        n = min(chunk, m - done)
        for name, d in runs.items():
            r = res[name]
            for _ in range(n):
                t0 = time.perf_counter()
                _, ev = d.step()
                r["s"] += time.perf_counter() - t0
                r["events"] += ev.steps
                r["sizes"].append(ev.size)
        done += n
    row = {"dim": dim, "L": L, "N": int(np.prod(shape)), "avalanches": m, "transient_strain": strain_tr,
           "transient_asked": transient, "transient_s": t_tr}
    for name, r in res.items():
        row[name] = {"ms_per_aval": 1e3 * r["s"] / m, "events_per_aval": r["events"] / m,
                     "us_per_event": 1e6 * r["s"] / max(r["events"], 1), "mean_size": float(np.mean(r["sizes"]))}
    sizes = np.asarray(res["exact"]["sizes"])
    row["exact"]["size_rel_sem"] = float(sizes.std(ddof=1) / np.sqrt(m) / sizes.mean())
    row["exact"]["proposals_per_aval"] = (ex.sim.rule.scheme.av.counts["proposals"] - props0) / m
    for name in ("euler_0.01", "euler_0.05"):
        row[f"speedup_vs_{name}"] = row[name]["ms_per_aval"] / row["exact"]["ms_per_aval"]
        # per unit of plastic strain: the cost of an avalanche grows with its size, and the three runs
        # draw different avalanches, so this ratio is less noisy than the one per avalanche
        row[f"speedup_per_size_vs_{name}"] = ((row[name]["ms_per_aval"] / row[name]["mean_size"])
                                              / (row["exact"]["ms_per_aval"] / row["exact"]["mean_size"]))
    return row


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--sizes", default="", help="only these, e.g. 2:256,3:16")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "bench_exact.json"))
    a = ap.parse_args()
    sizes = QUICK if a.quick else SIZES
    if a.sizes:
        want = {tuple(int(v) for v in s.split(":")) for s in a.sizes.split(",")}
        sizes = [s for s in sizes if (s[0], s[1]) in want]
    Driven(scene((8, 8), scheme="exact")).to_strain(0.5)  # load the compiled code first
    Driven(scene((8, 8))).to_strain(0.5)
    print(f"{'sys':>3} {'L':>4} {'ms exact':>8} {'ev/av':>7} {'us/ev':>6} {'prop/av':>7} | {'ms E.01':>8} {'st/av':>6} "
          f"{'us/st':>6} | {'ms E.05':>8} {'st/av':>6} | {'x E.01':>6} {'x E.05':>6} {'±size':>6}", flush=True)
    rows = []
    t0 = time.perf_counter()
    for dim, L, tr, m, cap in sizes:
        r = bench_size(dim, L, tr, m, cap)
        rows.append(r)
        e, a1, a5 = r["exact"], r["euler_0.01"], r["euler_0.05"]
        print(f"{dim:>2}D {L:>4} {e['ms_per_aval']:>8.3f} {e['events_per_aval']:>7.1f} {e['us_per_event']:>6.1f} "
              f"{e['proposals_per_aval']:>7.1f} | {a1['ms_per_aval']:>8.3f} {a1['events_per_aval']:>6.0f} "
              f"{a1['us_per_event']:>6.1f} | {a5['ms_per_aval']:>8.3f} {a5['events_per_aval']:>6.0f} | "
              f"{r['speedup_vs_euler_0.01']:>6.1f} {r['speedup_vs_euler_0.05']:>6.2f} {100 * e['size_rel_sem']:>5.1f}% | "
              f"{'':>10} {r['speedup_per_size_vs_euler_0.01']:>6.1f} {r['speedup_per_size_vs_euler_0.05']:>6.2f}", flush=True)
    out = {"rows": rows, "wall_s": time.perf_counter() - t0}
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(out, indent=1))
    print(f"wrote {a.out} ({out['wall_s']:.0f} s)")


if __name__ == "__main__":
    main()
