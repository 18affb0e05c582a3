"""The lattice engine against the frozen whole-loop rules it replaced, in the same run, paired.

    python benchmarks/bench.py --engine [--quick]   # writes benchmarks/results/bench_engine.json

(1) ``picard`` (engine: Picard scheme + Picard law, thresholds read per site) against the frozen old
loop (tests/frozen_picard_loop.py, scalar threshold) at 2D L = 64…512 and 3D L = 16, 32;
(2) ``event_driven`` (engine: event scheme, random order) against the frozen old loop
(tests/frozen_event_loop.py: a column pass, then a scan, per failure) at L = 64, 128, 256, 512. Both pairs are bit-identical, so after a common
transient both rules run exactly the same avalanches: they are timed in alternating chunks from the
same state (the old rule's state is a copy of the engine's): chunk by chunk, both replay the same
avalanches from a snapshot 5 times, interleaved, and the best time of each counts (robust to the load
of a shared machine); the ratio is total engine time / total old time over the same avalanches.
(3) example 1 (``picard_random_thresholds``, std 0.2) against ``picard`` at L = 128: different
physics, hence different avalanches; both from their own transient, then timed in alternating chunks;
ratios per avalanche, per step and per kernel column (best of 3 replays per chunk).
dt = 0.05 as in bench.py. Transients are short (the stress is near its flow value; avalanche statistics
still drift slowly at L = 512), which matters little for a paired ratio.
"""
from __future__ import annotations

import copy
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, Driven, scene  # noqa: E402

sys.path.insert(0, str(ROOT / "tests"))
from frozen_rules import FrozenEventDriven, FrozenPicard  # noqa: E402
from lattice_laws import law_scene, registry  # noqa: E402

from epframework.config import scene_model  # noqa: E402
from epframework.simulation import Simulation  # noqa: E402

# (dim, L, transient strain, avalanches timed, chunk)
PICARD = [(2, 64, 1.5, 1500, 100), (2, 128, 1.0, 400, 40), (2, 256, 0.9, 100, 10), (2, 512, 0.6, 24, 3),
          (3, 16, 1.5, 800, 80), (3, 32, 1.0, 60, 6)]
EVENT = [(64, 1.0, 3000, 200), (128, 1.0, 1000, 50), (256, 1.0, 300, 30), (512, 0.5, 60, 6)]
QUICK_PICARD = [(2, 64, 1.5, 300, 30), (3, 16, 1.5, 200, 20)]
QUICK_EVENT = [(64, 1.0, 600, 60)]


def save(d: Driven):
    """Everything a trajectory depends on: state arrays, counters, random streams."""
    return ({k: v.copy() for k, v in d.state.arrays.items()}, copy.deepcopy(d.state.counters),
            d.sim.streams.state_dict())


def restore(d: Driven, snap) -> None:
    arrays, counters, streams = snap
    for k, v in arrays.items():
        d.state.arrays[k][:] = v
    d.state.counters.clear()
    d.state.counters.update(copy.deepcopy(counters))
    d.sim.streams.load_state_dict(streams)


def old_like(like: Driven, rule_class) -> Driven:
    """A Driven whose rule is a frozen old rule, on a copy of another Driven's state."""
    d = Driven.__new__(Driven)
    d.sim = Simulation(like.sim.scene, registry=like.sim.registry)
    d.sim.rule = rule_class(d.sim.rule.config)
    d.sim.build()
    d.state, d.c = d.sim.state, d.sim.state.counters
    restore(d, save(like))
    return d


def run_chunk(d: Driven, n: int):
    """CPU seconds of this process (not wall time: other processes on a shared machine do not count)
    and steps of n avalanches."""
    t0 = time.process_time()
    s0 = d.c["steps"]
    for _ in range(n):
        d.step()
    return time.process_time() - t0, d.c["steps"] - s0


def best_of(drivers, n: int, repeats: int):
    """Each Driven runs the same n avalanches from the same snapshot ``repeats`` times, interleaved
    (alternating which runs first); returns the best time of each and the steps; every Driven ends
    at the end of the chunk."""
    snaps = [save(d) for d in drivers]
    best = [float("inf")] * len(drivers)
    steps = [0] * len(drivers)
    for r in range(repeats):
        order = list(enumerate(zip(drivers, snaps, strict=True)))
        for i, (d, snap) in (order if r % 2 == 0 else order[::-1]):  # alternate who runs first
            restore(d, snap)
            t, steps[i] = run_chunk(d, n)
            best[i] = min(best[i], t)
    return best, steps


def paired(new: Driven, old: Driven, m: int, chunk: int, repeats: int = 6):
    """The same avalanches, chunk by chunk, best of ``repeats`` each: (engine s, old s, steps, median of
    the per-chunk ratios)."""
    tn = to = 0.0
    steps = 0
    ratios = []
    for _ in range(m // chunk):
        restore(old, save(new))
        (a, b), (sa, sb) = best_of([new, old], chunk, repeats)
        assert sa == sb and np.array_equal(new.state["sigma"], old.state["sigma"]), "trajectories differ"
        tn += a
        to += b
        steps += sa
        ratios.append(a / b)
    return tn, to, steps, float(np.median(ratios))


def _ed_scene(L):
    d = {"lattice": {"shape": [L, L]}, "kernel": {"name": "eshelby_normalized"}, "rule": {"name": "event_driven"},
         "driver": {"name": "quasistatic", "avalanches": 1, "transient_strain": 0.0}, "observables": [],
         "output": {"path": "unused.h5"}, "seed": 1}
    from epframework.config import validate_scene

    return validate_scene(d)


def main(quick: bool = False, parts=("picard", "event", "example"), sizes=None, out_path=None):
    """Run the parts asked for (``sizes``: only these L); print the table; write the JSON."""
    rows = []
    print(f"{'rule':>12} {'sys':>3} {'L':>4} {'aval':>5} {'engine ms/av':>12} {'old ms/av':>10} {'ratio':>6} "
          f"{'median':>6}", flush=True)
    t_all = time.perf_counter()
    load0 = os.getloadavg()[0]
    for dim, L, tr, m, chunk in (QUICK_PICARD if quick else PICARD) if "picard" in parts else ():
        if sizes and L not in sizes:
            continue
        new = Driven(scene((L,) * dim))
        new.to_strain(tr, max_s=120)
        old = old_like(new, FrozenPicard)
        tn, to, steps, med = paired(new, old, m, chunk)
        rows.append({"rule": "picard", "dim": dim, "L": L, "avalanches": m, "steps": steps, "engine_s": tn,
                     "old_s": to, "ratio": tn / to, "median_chunk_ratio": med})
        print(f"{'picard':>12} {dim:>2}D {L:>4} {m:>5} {tn / m * 1e3:>12.3f} {to / m * 1e3:>10.3f} {tn / to:>6.3f} "
              f"{med:>6.3f}", flush=True)
    for L, fps, m, chunk in (QUICK_EVENT if quick else EVENT) if "event" in parts else ():
        if sizes and L not in sizes:
            continue
        new = Driven(_ed_scene(L))
        n = L * L
        while new.c.get("failures", 0) < fps * n:
            new.step()
        old = old_like(new, FrozenEventDriven)
        tn, to, steps, med = paired(new, old, m, chunk)
        rows.append({"rule": "event_driven", "dim": 2, "L": L, "avalanches": m, "steps": steps, "engine_s": tn,
                     "old_s": to, "ratio": tn / to, "median_chunk_ratio": med,
                     "engine_us_per_failure": tn / steps * 1e6, "old_us_per_failure": to / steps * 1e6})
        print(f"{'event_driven':>12} {2:>2}D {L:>4} {m:>5} {tn / m * 1e3:>12.3f} {to / m * 1e3:>10.3f} {tn / to:>6.3f} "
              f"{med:>6.3f}  ({tn / steps * 1e6:.1f} / {to / steps * 1e6:.1f} µs per failure)", flush=True)
    if "example" in parts:
        rows.append(example_vs_picard(quick))
    out = {"rows": rows, "wall_s": time.perf_counter() - t_all, "quick": quick, "cpus": os.cpu_count(),
           "load_average": [load0, os.getloadavg()[0]],
           "note": "ratio = engine time / frozen old loop time over the same avalanches (chunks replayed from a "
                   "snapshot, best of 5, interleaved; CPU time of the process); shared machine: residual noise "
                   "of a few % per row"}
    name = "bench_engine_quick.json" if quick else "bench_engine.json"
    if tuple(parts) != ("picard", "event", "example") or sizes:
        name = name.replace(".json", f"_{'_'.join(parts)}{'_' + '_'.join(map(str, sizes)) if sizes else ''}.json")
    path = Path(out_path) if out_path else ROOT / "benchmarks" / "results" / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1))
    print(f"wrote {path} ({out['wall_s']:.0f} s)")


def example_vs_picard(quick: bool) -> dict:
    """Example 1 against picard, L = 128 (64 with --quick): each on its own trajectory."""
    L, m, chunk = (64, 600, 60) if quick else (128, 600, 30)
    reg = registry()
    drv = {}
    for law in ("picard", "picard_random_thresholds"):
        d = Driven.__new__(Driven)
        d.sim = Simulation(scene_model(reg).model_validate(
            dict(law_scene(law, "unused.h5", shape=(L, L), avalanches=1), observables=[])), registry=reg)
        d.sim.build()
        d.state, d.c = d.sim.state, d.sim.state.counters
        d.to_strain(1.0, max_s=120)
        d.timed(chunk)
        drv[law] = d
    tot = {k: [0.0, 0, 0] for k in drv}
    for _ in range(m // chunk):
        c0 = {k: d.sim.rule.columns for k, d in drv.items()}
        best, steps = best_of(list(drv.values()), chunk, 3)
        for (k, d), t, st in zip(drv.items(), best, steps, strict=True):
            tot[k][0] += t
            tot[k][1] += st
            tot[k][2] += (d.sim.rule.columns - c0[k]) // 3
    (tp, sp, cp), (te, se, ce) = tot["picard"], tot["picard_random_thresholds"]
    row = {"rule": "picard_random_thresholds vs picard", "dim": 2, "L": L, "avalanches": m,
           "picard_ms_per_aval": tp / m * 1e3, "example_ms_per_aval": te / m * 1e3, "ratio_per_aval": te / tp,
           "picard_us_per_step": tp / sp * 1e6, "example_us_per_step": te / se * 1e6,
           "ratio_per_step": (te / se) / (tp / sp), "ratio_per_column": (te / max(ce, 1)) / (tp / max(cp, 1)),
           "steps_per_aval": [sp / m, se / m], "columns_per_aval": [cp / m, ce / m]}
    print(f"example 1 vs picard, L = {L}, {m} avalanches each: per avalanche {row['ratio_per_aval']:.3f} "
          f"({row['example_ms_per_aval']:.3f} vs {row['picard_ms_per_aval']:.3f} ms), per step "
          f"{row['ratio_per_step']:.3f}, per column {row['ratio_per_column']:.3f}; steps/aval "
          f"{sp / m:.0f} vs {se / m:.0f}", flush=True)
    return row
