"""Thermal kinetic Monte Carlo: the engine's scheme against a plain-numpy KMC, in the same run.

Scene: configs/thermal2d.yaml (thermal event-driven law, T = 0.1, imposed stress 0.5) at L = 32, 64,
128. From one state (after a warm-up of the engine) each implementation runs the same model for a
fixed CPU budget:

- engine: the rule's compiled KMC (one pass per failure: add the kernel column, recompute every
  rate and the row sums; pick from the row sums);
- numpy: N exponential waiting times per failure (``rng.exponential(size=N) / rates``; the first
  one fails), the column added with ``np.roll`` of the real-space kernel, the rates recomputed with
  vectorized numpy.

Reported: failures per CPU second of each and their ratio, and the plastic strain rate each
measured (a check that both run the same physics). CPU time (``time.process_time``) because the
machine is shared; wall-clock numbers would be noisier. ``python benchmarks/bench_thermal.py
[--budget SECONDS]`` writes benchmarks/results/bench_thermal.json.
"""
from __future__ import annotations

import argparse
import json
import time

import common  # noqa: F401  (paths, plugin autoload off)
import numpy as np
import yaml
from common import ROOT

from epframework.config import validate_scene
from epframework.engine import TimedLoad
from epframework.simulation import Simulation


def build(L: int) -> Simulation:
    d = yaml.safe_load((ROOT / "configs" / "thermal2d.yaml").read_text())
    d["lattice"]["shape"] = [L, L]
    d["observables"] = []
    sim = Simulation(validate_scene(d))
    sim.build()
    return sim


def engine_run(sim: Simulation, budget: float) -> dict:
    st, rule, c = sim.state, sim.rule, sim.state.counters
    f0, t0, e0 = c["failures"], c["time"], float(st["eps"].sum())
    cpu0 = time.process_time()
    while time.process_time() - cpu0 < budget:
        rule.relax(st, sim.op, TimedLoad(amount=0.0, trigger=-1, steady=True, rate=0.0, duration=0.5))
        c["avalanches"] += 1
    cpu = time.process_time() - cpu0
    n = c["failures"] - f0
    return {"failures": int(n), "cpu_s": cpu, "failures_per_s": n / cpu,
            "strain_rate": (float(st["eps"].sum()) - e0) / st["eps"].size / (c["time"] - t0)}


def numpy_run(sim: Simulation, budget: float, seed: int = 7) -> dict:
    """Plain-numpy KMC of the same law from a copy of the engine's state."""
    cfg = sim.scene.rule
    f0, T, alpha = cfg.failure_rate, cfg.temperature, cfg.alpha
    mean, std, noise = cfg.threshold_mean, cfg.threshold_std, cfg.noise_std
    s = sim.state["sigma"].astype(np.float64).copy()
    thr = sim.state["threshold"].astype(np.float64).copy()
    g = sim.op.greal.astype(np.float64)
    L0, L1 = g.shape
    rng = np.random.default_rng(seed)
    t, strain, n = 0.0, 0.0, 0
    cpu0 = time.process_time()
    while time.process_time() - cpu0 < budget:
        x = np.maximum(thr - np.abs(s), 0.0)
        rates = f0 * np.exp(-(x ** alpha) / T)
        w = rng.exponential(size=s.size) / rates
        i = int(np.argmin(w))
        t += float(w[i])
        a = s[i] + noise * rng.normal()
        v = rng.normal(mean, std)
        while v <= 0.0:
            v = rng.normal(mean, std)
        thr[i] = v
        s += a * np.roll(g, (i // L1, i % L1), axis=(0, 1)).ravel()
        strain += a
        n += 1
    cpu = time.process_time() - cpu0
    return {"failures": n, "cpu_s": cpu, "failures_per_s": n / cpu, "strain_rate": strain / s.size / t}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--budget", type=float, default=8.0, help="CPU seconds per implementation and size")
    ap.add_argument("--sizes", type=int, nargs="*", default=[32, 64, 128])
    args = ap.parse_args()
    rows = []
    for L in args.sizes:
        sim = build(L)
        engine_run(sim, 0.5 * args.budget)  # warm-up (compilation, transient)
        e = engine_run(sim, args.budget)
        p = numpy_run(sim, args.budget)
        rows.append({"L": L, "N": L * L, "engine": e, "numpy": p, "ratio": e["failures_per_s"] / p["failures_per_s"]})
        print(f"L = {L:4d}: engine {e['failures_per_s']:9.0f} failures/s ({e['failures']} in {e['cpu_s']:.1f} s CPU), "
              f"numpy {p['failures_per_s']:8.0f} failures/s ({p['failures']}), ratio {rows[-1]['ratio']:.1f}; "
              f"strain rate engine {e['strain_rate']:.4f}, numpy {p['strain_rate']:.4f}", flush=True)
    out = ROOT / "benchmarks" / "results" / "bench_thermal.json"
    out.write_text(json.dumps({"budget_cpu_s": args.budget, "rows": rows}, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
