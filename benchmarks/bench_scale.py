"""Scaling of the local exact scheme against today's exact scheme, side by side, and `ep run` end to end.

    python benchmarks/bench_scale.py                 # all sizes (long: minutes per size at L >= 512)
    python benchmarks/bench_scale.py --sizes 2:128,2:256
    python benchmarks/bench_scale.py --ep-run        # only the end-to-end part (L = 16, 32, 64)
    python benchmarks/bench_scale.py --ep-run --baseline ../base   # and an older checkout's, interleaved
    python benchmarks/bench_scale.py --ep-run-observables --baseline ../base  # ep run per avalanche, L >= 256
    python benchmarks/bench_scale.py --sizes 2:1024 --state runs/fss_picard2d_prepared_1024/shape1024x1024_seed1.h5
                                                     # from a campaign's steady state instead of a transient

2D Picard (Eshelby, κ = 1) and 3D, quasistatic. Each size runs in its own subprocess (so that its peak
resident memory, ru_maxrss, is its own). In it: the local scheme runs a transient to the strain given
below, capped in wall time (at L ≥ 512 that is a *short* transient: the state is not yet the steady
state, and its avalanches are smaller than steady ones; the JSON says how far it got); its state
(stress, initial stress, plastic strain, thresholds, loaded strain) is copied into a run of the exact
scheme (``ExactScheme`` as it is in this checkout: a later refactor of that scheme changes this baseline)
and into a fresh run of the local scheme. The two then run M avalanches each, interleaved in chunks
(exact, local, exact, ...) so that the machine's load falls on both alike; from the same state each
follows its own trajectory. Times are the process's CPU time (``time.process_time``: the machine this
was written on was shared and loaded, so wall times were 2–10× longer and erratic; the wall time is
recorded too). Reported per scheme: ms per avalanche (load + relax), ms per unit plastic
strain (less noisy: the two draw different avalanches), floor passes per avalanche (ms per avalanche
over the time of one compiled read+write of the stress, measured in the same process), events per
avalanche, the local scheme's counters (relists, tree nodes and leaf tests, syncs, columns). Writes
benchmarks/results/bench_scale.json (merged with the rows already there).

`ep run` end to end (what a user runs: build, transient, observables, output): the same scene under
scheme local, exact and euler dt = 0.05 at L = 16, 32, 64 (30000, 10000, 3000 avalanches after a transient
to strain 1), wall time of the subprocess, the least of --repeats runs (interleaved), and the start alone (one
avalanche, no transient). ``--baseline DIR`` times the checkout DIR too (``git worktree add DIR COMMIT``),
interleaved with this one: the ratios base/this are the change's gain measured at the same time.
"""
from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, Driven, scene  # noqa: E402

# (dim, L, transient strain, avalanches per scheme, transient wall-time cap in s)
SIZES = [
    (2, 128, 1.0, 300, 90),
    (2, 256, 0.9, 200, 150),
    (2, 512, 0.9, 80, 240),
    (2, 1024, 0.9, 6, 300),
    (3, 32, 1.0, 60, 150),
]
COPY = ("sigma", "sigma0", "eps", "threshold", "active")
OUT = ROOT / "benchmarks" / "results" / "bench_scale.json"


def floor_pass_s(n: int) -> float:
    """Seconds of one compiled read+write of a float64 stress array of n sites (best of 20)."""
    from numba import njit

    @njit(cache=False)
    def rw(a):
        for i in range(a.size):
            a[i] += 1e-30

    a = np.zeros(n)
    rw(a)
    best = float("inf")
    for _ in range(20):
        t0 = time.process_time()
        for _ in range(10):
            rw(a)
        best = min(best, (time.process_time() - t0) / 10)
    return best


def state_of(path: str):
    """The state arrays (COPY) and the loaded strain of a run file's checkpoint (a finished run's or a
    ``.partial`` one's): a steady state that a capped transient cannot reach at L >= 512."""
    import h5py

    with h5py.File(path, "r") as f:
        g = f["checkpoint"]
        snap = {k: g["state/" + k][...] for k in COPY}
        strain = float(json.loads(g.attrs["counters"])["strain"])
    return snap, strain


def breakdown(d, counts, fl):
    """Where the local scheme's time per avalanche goes, from its counters and the pieces timed alone on
    the final state: the tree's builds (one per avalanche and one per sync), the columns (their cost each
    from 8 columns in one pass less the same pass without columns), the rest (listings' descents,
    proposals, block spectra); in ms and in floor passes. The tree is built with the threshold the loop
    compares with (one value when every site has the same, as in these scenes)."""
    from epframework.engine import local as lc
    from epframework.engine.scheme import compared_threshold

    w = d.sim.rule.scheme.av.w
    sigma = d.state["sigma"].ravel().copy()
    thr = compared_threshold(d.sim.rule, d.state)  # as the loop compares: one value when uniform
    thr = thr.ravel() if np.ndim(thr) else thr

    def best(f, r=5):
        b = float("inf")
        for _ in range(r):
            t0 = time.process_time()
            f()
            b = min(b, time.process_time() - t0)
        return b

    sites = np.random.default_rng(0).integers(0, sigma.size, 8).astype(np.int64)
    amt = np.full(8, 1e-12, sigma.dtype)
    t_tree = best(lambda: lc.build_tree(sigma, thr, w))
    t_cols = (best(lambda: lc.add_columns(sigma, w, sites, amt, 8)) - best(lambda: lc.add_columns(sigma, w, sites, amt, 0))) / 8
    lc.build_tree(d.state["sigma"].ravel(), thr, w)  # leave the tree as the loop does (rebuilt anyway)
    trees = (1 + counts["syncs"] - counts["fft_syncs"]) * t_tree
    cols = counts["columns"] * max(t_cols, 0.0)
    return {"tree_build_ms": 1e3 * t_tree, "column_ms": 1e3 * t_cols, "trees_ms_per_aval": 1e3 * trees,
            "columns_ms_per_aval": 1e3 * cols, "tree_passes": t_tree / fl, "column_passes": t_cols / fl}


def bench_size(dim, L, transient, m, cap, only_local=False, state=None, far=0, far_sources=1024):
    shape = (L,) * dim
    if state:
        snap, s0 = state_of(state)
        t_tr = 0.0
    else:
        loc = Driven(scene(shape, scheme="local"))
        t_tr = loc.to_strain(transient, max_s=cap)
        snap = {k: loc.state[k].copy() for k in COPY}
        s0 = float(loc.c["strain"])
        del loc
    runs = {"local": Driven(scene(shape, scheme="local"))}
    if far:  # the same local scheme with the far field deferred across avalanches (numerics.far_patch)
        runs["local_far"] = Driven(scene(shape, scheme="local", far_patch=far, far_sources=far_sources))
    if not only_local:
        # max_work raised: from a state nearer the steady flow at L = 1024 an avalanche of ~5000 events passes the
        # default 1e10 kernel evaluations of the exact scheme (O(N) per event), which would stop the baseline
        runs = {"exact": Driven(scene(shape, scheme="exact", max_work=1e13)), **runs}
    for d in runs.values():
        for k in COPY:
            d.state[k][...] = snap[k].reshape(d.state[k].shape)
        d.c["strain"] = s0
    res = {k: {"s": 0.0, "wall": 0.0, "events": 0, "sizes": [], "c0": dict(d.sim.rule.scheme.av.counts)} for k, d in runs.items()}
    chunk = max(1, m // 4)
    done = 0
    while done < m:
        n = min(chunk, m - done)
        for name, d in runs.items():
            r = res[name]
            for _ in range(n):
                t0, w0 = time.process_time(), time.perf_counter()
                _, ev = d.step()
                r["s"] += time.process_time() - t0
                r["wall"] += time.perf_counter() - w0
                r["events"] += ev.steps
                r["sizes"].append(ev.size)
        done += n
    fl = floor_pass_s(int(np.prod(shape)))
    row = {"dim": dim, "L": L, "N": int(np.prod(shape)), "avalanches": m, "transient_strain": s0,
           "transient_asked": transient, "transient_s": t_tr, "floor_pass_us": 1e6 * fl,
           "state": Path(state).name if state else None}
    for name, r in res.items():
        d = runs[name]
        cnt = {k: (v - r["c0"].get(k, 0)) / m for k, v in d.sim.rule.scheme.av.counts.items()}
        ms = 1e3 * r["s"] / m
        row[name] = {"ms_per_aval": ms, "wall_ms_per_aval": 1e3 * r["wall"] / m, "ms_per_strain": 1e3 * r["s"] / max(sum(r["sizes"]), 1e-300),
                     "floor_passes_per_aval": ms * 1e-3 / fl, "events_per_aval": r["events"] / m,
                     "mean_size": float(np.mean(r["sizes"])), "counts_per_aval": cnt}
    lo = row["local"]
    lo["breakdown"] = breakdown(runs["local"], lo["counts_per_aval"], fl)
    lo["breakdown"]["rest_ms_per_aval"] = (lo["ms_per_aval"] - lo["breakdown"]["trees_ms_per_aval"]
                                           - lo["breakdown"]["columns_ms_per_aval"])
    if "exact" in row:
        row["speedup"] = row["exact"]["ms_per_aval"] / row["local"]["ms_per_aval"]
        row["speedup_per_strain"] = row["exact"]["ms_per_strain"] / row["local"]["ms_per_strain"]
    if far:
        lf = row["local_far"]
        lf["far_patch"], lf["far_sources"] = far, far_sources
        row["far_over_local"] = lo["ms_per_aval"] / lf["ms_per_aval"]
        row["far_over_local_per_strain"] = lo["ms_per_strain"] / lf["ms_per_strain"]
        if "exact" in row:
            row["far_speedup"] = row["exact"]["ms_per_aval"] / lf["ms_per_aval"]
            row["far_speedup_per_strain"] = row["exact"]["ms_per_strain"] / lf["ms_per_strain"]
    row["peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return row


def one_avalanche_memory(dim, L):
    """Peak resident memory of building a local run at this size and running a few avalanches from
    its initial state (no steady state: a memory figure only)."""
    d = Driven(scene((L,) * dim, scheme="local"))
    t0 = time.perf_counter()
    for _ in range(3):
        d.step()
    return {"dim": dim, "L": L, "N": L ** dim, "ms_3_avalanches_from_start": 1e3 * (time.perf_counter() - t0),
            "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "work_bundle_mib": sum(a.nbytes for a in d.sim.rule.scheme.av.w if isinstance(a, np.ndarray)) / 2**20}


EP_SCENE = """lattice: {{shape: [{L}, {L}]}}
kernel: {{name: eshelby, kappa: 1.0}}
rule: {{name: picard}}
driver: {{name: quasistatic, avalanches: {n}, transient_strain: {strain}}}
observables: [{{name: xmin}}, {{name: avalanches}}, {{name: stress}}]
numerics: {{scheme: {scheme}, dt: 0.05}}
output: {{path: {out}}}
seed: 1
"""


def ep_command(tree: Path | None) -> tuple[list[str], dict]:
    """The ``ep`` command and environment: this checkout's, or the checkout ``tree`` (an older commit's worktree,
    the baseline: its ``epframework`` and ``plugins`` first on the path, checked)."""
    import os

    env = dict(os.environ)
    cmd = [sys.executable, "-c", "from epframework.cli import main; main()"]  # the same launcher for both
    if tree is None:
        return cmd, env
    env["PYTHONPATH"] = f"{tree}{os.pathsep}{tree / 'plugins'}"
    r = subprocess.run([sys.executable, "-c", "import epframework, ep_plugins; print(epframework.__file__); "
                        "print(ep_plugins.__file__)"], capture_output=True, text=True, env=env, check=True,
                       cwd=tree.parent)  # not this checkout's directory, whose package `-c` would import first
    if not all(Path(f).resolve().is_relative_to(tree.resolve()) for f in r.stdout.split()):
        raise SystemExit(f"--baseline {tree}: its epframework is not the one imported ({r.stdout.split()})")
    return cmd, env


def ep_run(tmp: Path, repeats: int = 3, baseline: Path | None = None):
    """Wall time of ``ep run`` per size and scheme (and of a start alone: one avalanche, no transient), each the
    least of ``repeats`` runs, the runs of every scheme (and of the baseline checkout, if given) interleaved so
    that the machine's load falls on all alike."""
    trees = {"": None} | ({"base_": baseline} if baseline else {})
    cmds = {k: ep_command(t) for k, t in trees.items()}
    rows = []
    for L, n in [(16, 30000), (32, 10000), (64, 3000)]:
        row = {"L": L, "avalanches": n, "repeats": repeats}
        jobs = [(k, scheme, n, 1.0) for k in trees for scheme in ("local", "exact", "euler")]
        if L == 16:
            jobs += [(k, "start", 1, 0.0) for k in trees]
        times: dict[str, list[float]] = {}
        for _ in range(repeats):
            for k, scheme, m, strain in jobs:
                sc = tmp / f"ep_{L}_{k}{scheme}.yaml"
                sc.write_text(EP_SCENE.format(L=L, n=m, strain=strain, scheme="exact" if scheme == "start" else scheme,
                                              out=tmp / f"ep_{L}_{k}{scheme}.h5"))
                cmd, env = cmds[k]
                t0 = time.perf_counter()
                r = subprocess.run([*cmd, "run", str(sc), "--force", "--quiet"], capture_output=True, text=True, env=env,
                                   cwd=tmp)
                times.setdefault(f"{k}{scheme}", []).append(time.perf_counter() - t0)
                if r.returncode != 0:
                    row[f"{k}{scheme}_error"] = r.stderr.strip()[-300:]
        for key, ts in times.items():
            row[f"{key}_s"] = min(ts)
            row[f"{key}_all_s"] = ts
        for k in trees:
            row[f"{k}euler_over_exact"] = row[f"{k}euler_s"] / row[f"{k}exact_s"]
            row[f"{k}euler_over_local"] = row[f"{k}euler_s"] / row[f"{k}local_s"]
            row[f"{k}exact_over_local"] = row[f"{k}exact_s"] / row[f"{k}local_s"]
        if baseline:
            for scheme in ("local", "exact", "euler") + (("start",) if L == 16 else ()):
                row[f"{scheme}_base_over_this"] = row[f"base_{scheme}_s"] / row[f"{scheme}_s"]
        print(json.dumps({k: v for k, v in row.items() if not k.endswith("_all_s")}), flush=True)
        rows.append(row)
    return rows


OBS_SCENE = """lattice: {{shape: [{L}, {L}]}}
kernel: {{name: eshelby, kappa: 1.0}}
rule: {{name: picard}}
driver: {{name: quasistatic, avalanches: {n}, transient_strain: 0.0}}
observables: [{obs}]
numerics: {{scheme: local}}
output: {{path: {out}}}
seed: 1
"""
OBSERVABLES = {"all": "{name: xmin}, {name: distance_histogram}, {name: avalanches}, {name: stress}",
               "no_px": "{name: xmin}, {name: avalanches}, {name: stress}"}


def ep_run_observables(tmp: Path, sizes=((256, 4000), (512, 1500), (1024, 600)), repeats: int = 2,
                       baseline: Path | None = None):
    """`ep run` per avalanche at large L with the default scene's observables (P(x) after every avalanche, as
    configs/picard2d.yaml) and without P(x), under the local scheme from a cold start (no transient: avalanches
    are small at first, so the time is mostly the per-avalanche O(N) passes: the driver's, the tree's, the
    observables'): ``(t(n) − t(1)) / (n − 1)`` from the subprocess's CPU time (user + system: on a shared machine
    its wall time moved by ±25 % between identical runs), and from its wall time, each the least of ``repeats``
    (interleaved with the baseline checkout's, if given)."""
    trees = {"": None} | ({"base_": baseline} if baseline else {})
    cmds = {k: ep_command(t) for k, t in trees.items()}
    rows = []
    for L, n in sizes:
        row = {"L": L, "avalanches": n, "repeats": repeats}
        times: dict[str, list[float]] = {}
        wall: dict[str, list[float]] = {}
        for _ in range(repeats):
            for k in trees:
                for obs, text in OBSERVABLES.items():
                    for m in (1, n):
                        sc = tmp / f"obs_{L}_{k}{obs}_{m}.yaml"
                        sc.write_text(OBS_SCENE.format(L=L, n=m, obs=text, out=tmp / f"obs_{L}_{k}{obs}_{m}.h5"))
                        cmd, env = cmds[k]
                        c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
                        t0 = time.perf_counter()
                        r = subprocess.run([*cmd, "run", str(sc), "--force", "--quiet"], capture_output=True,
                                           text=True, env=env, cwd=tmp)
                        wall.setdefault(f"{k}{obs}_{m}", []).append(time.perf_counter() - t0)
                        c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
                        times.setdefault(f"{k}{obs}_{m}", []).append(c1.ru_utime + c1.ru_stime - c0.ru_utime - c0.ru_stime)
                        if r.returncode != 0:
                            row[f"{k}{obs}_error"] = r.stderr.strip()[-300:]
        for k in trees:
            for obs in OBSERVABLES:
                row[f"{k}{obs}_ms_per_aval"] = 1e3 * (min(times[f"{k}{obs}_{n}"]) - min(times[f"{k}{obs}_1"])) / (n - 1)
                row[f"{k}{obs}_wall_ms_per_aval"] = 1e3 * (min(wall[f"{k}{obs}_{n}"]) - min(wall[f"{k}{obs}_1"])) / (n - 1)
            row[f"{k}px_ms_per_aval"] = row[f"{k}all_ms_per_aval"] - row[f"{k}no_px_ms_per_aval"]
        if baseline:
            row["all_base_over_this"] = row["base_all_ms_per_aval"] / row["all_ms_per_aval"]
        print(json.dumps(row), flush=True)
        rows.append(row)
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="", help="only these, e.g. 2:256,3:32")
    ap.add_argument("--ep-run", action="store_true", help="only the end-to-end `ep run` timings")
    ap.add_argument("--ep-run-observables", action="store_true", help="only `ep run` per avalanche at L = 256, "
                    "512, 1024 with and without P(x) (the default scene's observables)")
    ap.add_argument("--repeats", type=int, default=3, help="--ep-run: runs of each, the least is kept")
    ap.add_argument("--baseline", default="", help="--ep-run: also time the checkout at this path (e.g. a git "
                    "worktree of an older commit), interleaved with this one")
    ap.add_argument("--memory", default="", help="peak memory of a local run at these sizes, e.g. 2:2048")
    ap.add_argument("--state", default="", help="start from this run file's checkpoint (a steady state of the "
                    "one size given by --sizes, e.g. a finished campaign run) instead of a capped transient")
    ap.add_argument("--avalanches", type=int, default=0, help="avalanches per scheme (default: the size's own)")
    ap.add_argument("--far", type=int, default=0, help="also the local scheme with numerics.far_patch = FAR (the far "
                    "field deferred across avalanches), from the same state, interleaved")
    ap.add_argument("--far-sources", type=int, default=1024, help="its numerics.far_sources")
    ap.add_argument("--child", default="", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:  # one size in this process
        kind, *v = a.child.split(":")
        if kind == "mem":
            print(json.dumps(one_avalanche_memory(int(v[0]), int(v[1]))))
        else:
            Driven(scene((8, 8), scheme="exact")).to_strain(0.3)  # load the compiled code first
            Driven(scene((8, 8), scheme="local")).to_strain(0.3)
            if a.far:
                Driven(scene((8, 8), scheme="local", far_patch=2)).to_strain(0.3)
            dim, L = int(v[0]), int(v[1])
            s = list(next(s for s in SIZES if s[:2] == (dim, L)))
            if a.avalanches:
                s[3] = a.avalanches
            print(json.dumps(bench_size(*s, state=a.state or None, far=a.far, far_sources=a.far_sources)))
        return
    out = json.loads(OUT.read_text()) if OUT.exists() else {}
    rows = {(r["dim"], r["L"]): r for r in out.get("rows", [])}
    far_rows = {(r["dim"], r["L"], r["local_far"]["far_patch"], r["local_far"]["far_sources"]): r
                for r in out.get("far_rows", [])}
    if a.ep_run_observables:
        import tempfile

        with tempfile.TemporaryDirectory() as t:
            out["ep_run_observables"] = ep_run_observables(Path(t), repeats=a.repeats,
                                                           baseline=Path(a.baseline) if a.baseline else None)
            out["ep_run_observables_commit"] = subprocess.run(["git", "rev-parse", "--short", "HEAD"],
                                                              capture_output=True, text=True).stdout.strip()
    elif a.ep_run:
        import tempfile

        with tempfile.TemporaryDirectory() as t:
            out["ep_run"] = ep_run(Path(t), a.repeats, Path(a.baseline) if a.baseline else None)
            out["ep_run_commit"] = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                                  text=True).stdout.strip()
            out["ep_run_baseline_commit"] = (subprocess.run(["git", "-C", a.baseline, "rev-parse", "--short", "HEAD"],
                                                            capture_output=True, text=True).stdout.strip()
                                             if a.baseline else None)
    else:
        want = SIZES
        if a.sizes:
            keys = {tuple(int(x) for x in s.split(":")) for s in a.sizes.split(",")}
            want = [s for s in SIZES if s[:2] in keys]
        if a.memory:
            want = []
            mem = {(m["dim"], m["L"]): m for m in out.get("memory", [])}
            for s in a.memory.split(","):
                dim, L = (int(x) for x in s.split(":"))
                r = subprocess.run([sys.executable, __file__, "--child", f"mem:{dim}:{L}"], capture_output=True,
                                   text=True)
                m = json.loads(r.stdout.strip().splitlines()[-1]) if r.returncode == 0 else \
                    {"dim": dim, "L": L, "error": r.stderr[-300:]}
                print(json.dumps(m), flush=True)
                mem[(dim, L)] = m
            out["memory"] = list(mem.values())
        if a.state and len(want) != 1:
            raise SystemExit("--state needs exactly one size in --sizes")
        extra = (["--state", a.state] if a.state else []) + (["--avalanches", str(a.avalanches)] if a.avalanches else []) \
            + (["--far", str(a.far), "--far-sources", str(a.far_sources)] if a.far else [])
        for dim, L, *_ in want:
            r = subprocess.run([sys.executable, __file__, "--child", f"size:{dim}:{L}", *extra], capture_output=True,
                               text=True)
            if r.returncode != 0:
                print(r.stderr[-2000:], flush=True)
                continue
            row = json.loads(r.stdout.strip().splitlines()[-1])
            if a.far:  # kept apart: the rows of the table are the local scheme's own measurements
                row["commit"] = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                               text=True).stdout.strip()
                far_rows[(dim, L, a.far, a.far_sources)] = row
            else:
                rows[(dim, L)] = row
            e, lo = row["exact"], row["local"]
            print(f"{dim}D L={L}: exact {e['ms_per_aval']:.2f} ms/av ({e['floor_passes_per_aval']:.0f} passes, "
                  f"S={e['mean_size']:.1f}), local {lo['ms_per_aval']:.2f} ms/av ({lo['floor_passes_per_aval']:.0f} "
                  f"passes, S={lo['mean_size']:.1f}); x{row['speedup']:.1f} per avalanche, "
                  f"x{row['speedup_per_strain']:.1f} per strain; {row['peak_rss_mib']:.0f} MiB", flush=True)
            if "local_far" in row:
                lf = row["local_far"]
                print(f"  local, far_patch {a.far}: {lf['ms_per_aval']:.2f} ms/av ({lf['floor_passes_per_aval']:.0f} "
                      f"passes, S={lf['mean_size']:.1f}); x{row['far_over_local']:.2f} over local, "
                      f"x{row.get('far_speedup', float('nan')):.1f} over exact per avalanche", flush=True)
            b = lo.get("breakdown")
            if b:
                print(f"  local: trees {b['trees_ms_per_aval']:.2f} ms, columns {b['columns_ms_per_aval']:.2f} ms "
                      f"({b['column_passes']:.2f} passes each), rest {b['rest_ms_per_aval']:.2f} ms per avalanche",
                      flush=True)
        out["rows"] = sorted(rows.values(), key=lambda r: (r["dim"], r["L"]))
        out["far_rows"] = [far_rows[k] for k in sorted(far_rows)]
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(out, indent=1))
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
