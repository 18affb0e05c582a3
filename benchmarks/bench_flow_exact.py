"""Speed against error of the finite-strain-rate protocol: the exact scheme against forward Euler in dt.

    python benchmarks/bench_flow_exact.py            # 2–4 min (2 on idle cores, 3.5 on shared ones); writes results/bench_flow_exact.json
    python benchmarks/bench_flow_exact.py --quick    # ~20 s: L = 16, one rate, shorter runs; writes nothing

2D Picard, Eshelby kernel (κ = 1), L = 32, driver ``strain_rate`` at γ̇ = 0.01 and 0.001: a transient
of strain 2, then ``STRAIN`` measured, in segments of strain 0.02. For each scheme (exact; Euler at
each dt) and seed, the steady flow stress (mean stress over the measured segments, with its block
standard error from the ``flow`` observable) and the engine's wall time (the whole run, in this
process, one after the other, so every row is timed at the same machine load). The error of a row is
its flow stress minus the exact scheme's (same seeds), with the two error bars combined: Euler's bias
is first order in dt. The table printed is the one in docs/rheology.md.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT  # noqa: E402

from epframework.config import validate_scene  # noqa: E402
from epframework.simulation import Simulation  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results" / "bench_flow_exact.json"


def run(path, scheme, dt, rate, L, strain, seed):
    from ep_plugins.rheology import Flow

    d = {"lattice": {"shape": [L, L], "initial_stress": "compatible", "initial_std": 0.1},
         "kernel": {"name": "eshelby", "kappa": 1.0}, "rule": {"name": "picard"},
         "numerics": {"dt": dt, "scheme": scheme}, "seed": seed,
         "driver": {"name": "strain_rate", "rate": rate, "strain": strain, "transient_strain": 2.0,
                    "sample_strain": 0.02},
         "observables": [{"name": "flow"}], "output": {"path": str(path), "checkpoint_every_s": 0}}
    sim = Simulation(validate_scene(d))
    t0 = time.perf_counter()
    sim.run(force=True)
    wall = time.perf_counter() - t0
    import h5py

    with h5py.File(path, "r") as f:
        s = Flow.summarize(f["observables/flow"])
        a = f["numerics"].attrs
        counts = {k: int(a[k]) for k in ("activations", "proposals", "events", "syncs") if k in a}
    return s["stress"]["mean"], s["stress"]["sem"], wall, counts


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    L, strain, rates, seeds = (16, 4.0, [0.01], [1, 2]) if a.quick else (32, 10.0, [0.01, 0.001], [1, 2, 3])
    dts = [0.1, 0.05, 0.02, 0.01, 0.005]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        # compile every loop once before anything is timed
        run(Path(tmp) / "w.h5", "exact", 0.05, rates[0], 8, 0.1, 1)
        run(Path(tmp) / "w.h5", "euler", 0.05, rates[0], 8, 0.1, 1)
        for rate in rates:
            ref = None
            for scheme, dt in [("exact", None)] + [("euler", dt) for dt in dts]:
                res = [run(Path(tmp) / "r.h5", scheme, dt or 0.05, rate, L, strain, s) for s in seeds]
                mean = float(np.mean([r[0] for r in res]))
                sem = float(math.sqrt(sum(r[1] ** 2 for r in res)) / len(res))
                wall = float(sum(r[2] for r in res))
                row = {"rate": rate, "scheme": scheme, "dt": dt, "stress": mean, "sem": sem, "wall_s": wall}
                if scheme == "exact":  # what the exact scheme spends: its counters, summed over the seeds
                    row["counts"] = {k: sum(r[3][k] for r in res) for k in res[0][3]}
                if ref is None:
                    ref = row
                row["error"] = mean - ref["stress"]
                row["error_sem"] = math.hypot(sem, ref["sem"]) if row is not ref else 0.0
                row["time_ratio"] = wall / ref["wall_s"]
                rows.append(row)
                print(json.dumps(row), flush=True)
    out = {"L": L, "strain": strain, "seeds": seeds, "transient_strain": 2.0, "sample_strain": 0.02, "rows": rows}
    if not a.quick:
        RESULTS.write_text(json.dumps(out, indent=1) + "\n")
    print(f"\nL = {L}, strain {strain:g} measured per seed, seeds {seeds}\n")
    print("| γ̇ | scheme | flow stress | − exact | wall (s) | time / exact |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        name = "exact" if r["scheme"] == "exact" else f"Euler dt = {r['dt']:g}"
        err = "—" if r["scheme"] == "exact" else f"{r['error']:+.4f} ± {r['error_sem']:.4f}"
        print(f"| {r['rate']:g} | {name} | {r['stress']:.4f} ± {r['sem']:.4f} | {err} | {r['wall_s']:.1f} | "
              f"{r['time_ratio']:.2f} |")
    for r in rows:
        if "counts" in r:
            c = r["counts"]
            print(f"\nγ̇ = {r['rate']:g}, exact: {c['activations']} activations, "
                  f"{c['proposals'] / c['activations']:.1f} thinning proposals and "
                  f"{c['syncs'] / c['activations']:.2f} syncs per activation")


if __name__ == "__main__":
    main()
