"""Walker-updates per second: the compiled walker loops against a plain numpy loop, same run, same machine.

    PYTHONPATH=.:plugins python benchmarks/bench_walkers.py [--walkers 100000] [--steps 200]

For each system (Gaussian free walk, heavy-tailed free walk, N walkers with drift) it times
``steps`` events of ``walkers`` walkers with the framework's compiled loop (``ep_plugins.walkers``,
after a warm-up that compiles or loads numba's cache) and with a vectorized numpy implementation of
the same update (numpy draws, boolean masks; the obvious "plain numpy loop" over events). Prints one
line per system and a JSON summary.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

os.environ.setdefault("EPFRAMEWORK_DISABLE_PLUGIN_AUTOLOAD", "1")

from ep_plugins.walkers import GAUSS, PARETO, TRUNCATED, KickSampler, _Scratch, compiled, free_kicks, reset_kicks  # noqa: E402


def numpy_free(x, ks, rng, steps):
    for _ in range(steps):
        x += ks.sample(x.size, rng)
        out = (x <= 0.0) | (x >= 1.0)
        x[out] = rng.random(int(out.sum()))


def numpy_drift(x, ks, rng, steps):
    for _ in range(steps):
        k = int(np.argmin(x))
        xm = x[k]
        x -= xm
        x[k] = 1.0
        x += ks.sample(x.size, rng, max(1.0 / xm, 1.0))
        x[(x <= 0.0) | (x >= 2.0)] = 1.0


def compiled_free(x, ks, rng, steps):
    fn, scratch = compiled(), _Scratch(x.size)
    q = ks.derived(1.0)
    for _ in range(steps):
        free_kicks(fn, x, ks.kind, q, rng, 0.0, 1.0, scratch)


def compiled_drift(x, ks, rng, steps):
    fn, scratch = compiled(), _Scratch(x.size)
    for _ in range(steps):
        k = int(np.argmin(x))
        xm = float(x[k])
        x -= xm
        x[k] = 0.0
        reset_kicks(fn, x, k, ks.kind, ks.derived(max(1.0 / xm, 1.0)), rng, 1.0, 2.0, scratch)


def fused_drift(x, ks, rng, steps):
    """The single fused compiled loop (scalar libm pow per kick), for comparison."""
    fn = compiled()["reset_step"]
    for _ in range(steps):
        k = int(np.argmin(x))
        xm = float(x[k])
        x -= xm
        x[k] = 0.0
        fn(x, k, ks.kind, ks.derived(max(1.0 / xm, 1.0)), rng, 1.0, 2.0)


def timed(f, x, ks, rng, steps):
    t = time.perf_counter()
    f(x, ks, rng, steps)
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--walkers", type=int, default=100_000)
    ap.add_argument("--steps", type=int, default=200)
    a = ap.parse_args()
    n, steps = a.walkers, a.steps
    systems = [
        ("gaussian walk (fig. 3)", KickSampler(GAUSS, "gaussian_kicks", sigma=0.01), numpy_free, compiled_free, 1.0),
        ("heavy-tailed walk (fig. 4)", KickSampler(PARETO, "heavy_tailed_kicks", xi0=0.003, hurst=2 / 3), numpy_free,
         compiled_free, 1.0),
        ("N walkers with drift (fig. 5)", KickSampler(TRUNCATED, "power_law_kicks", m_n="xmin", mu=1.5, A=0.1),
         numpy_drift, compiled_drift, 2.0),
        ("  same, one fused loop (libm pow)", KickSampler(TRUNCATED, "power_law_kicks", m_n="xmin", mu=1.5, A=0.1),
         numpy_drift, fused_drift, 2.0),
    ]
    results = []
    for name, ks, fnp, fc, box in systems:
        init = np.random.default_rng(0).random(n) * box
        compiled_state = np.array([1, 2, 3, 4], dtype=np.uint64)
        fc(init.copy(), ks, compiled_state, 2)  # warm-up: compile or load the cache
        tc = timed(fc, init.copy(), ks, compiled_state, steps)
        tn = timed(fnp, init.copy(), ks, np.random.default_rng(1), steps)
        r = {"system": name, "walkers": n, "steps": steps, "compiled_updates_per_s": n * steps / tc,
             "numpy_updates_per_s": n * steps / tn, "speedup": tn / tc}
        results.append(r)
        print(f"{name:32s} compiled {r['compiled_updates_per_s'] / 1e6:7.1f} M/s   numpy {r['numpy_updates_per_s'] / 1e6:6.1f} M/s"
              f"   x{r['speedup']:.1f}")
    print(json.dumps({"machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
                      "results": results}, indent=1))


if __name__ == "__main__":
    main()
