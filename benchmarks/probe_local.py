"""Probes behind the prose of docs/performance.md ("What limits the local scheme", the `ep run` notes): timings
of variants that are not in the engine, so that the numbers quoted for them can be measured again.

    python benchmarks/probe_local.py columns --L 1024      # one kernel column: one at a time per row, the engine's
                                                           # pass (four per sweep), a cache-resident kernel, half
                                                           # the kernel, four columns summed first per row
    python benchmarks/probe_local.py tree [RUN.h5] --L 1024  # the tree's build against the build before (by rows)
    python benchmarks/probe_local.py kmax RUN.h5 --L 1024 --avalanches 320 --kmax 8,16,24
                                                           # the local scheme's kmax from one steady state
    python benchmarks/probe_local.py overhead --L 16       # µs per avalanche of load + relax called from Python
    python benchmarks/probe_local.py refcounts --L 16      # numba's reference-count calls in the compiled loops' IR
    python benchmarks/probe_local.py fft --sizes 16,32,64,1024   # one FFT convolution, pyfftw against scipy.fft
    python benchmarks/probe_local.py farfield --L 1024     # g_R, a near column against a full one, a flush of F
    python benchmarks/probe_local.py weakest --L 1024      # the driver's argmin: fresh array, kept buffer, fused loop

CPU times (``time.process_time``), best of several repeats; nothing is written, the results are printed.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import Driven, scene  # noqa: E402

from epframework.engine.exact import _coords  # noqa: E402
from epframework.engine.local import _upper_levels  # noqa: E402
from epframework.engine.propagator import _row_add, threshold_at  # noqa: E402


@njit(cache=False)
def _columns(sigma, g, sites, amt, n, mode):
    """``n`` columns added row by row as the local scheme's sync does (mode 0); mode 1: every row read is one
    of n kernel rows (cache-resident); mode 2: rows read from the first half of the kernel (its reflection
    symmetry, valid for the Eshelby kernel)."""
    L0, L1, L2 = g.shape
    for i0 in range(L0):
        for i1 in range(L1):
            base = (i0 * L1 + i1) * L2
            for k in range(n):
                j0, j1, j2 = _coords(sites[k], L1, L2)
                d0 = i0 - j0
                if d0 < 0:
                    d0 += L0
                d1 = i1 - j1
                if d1 < 0:
                    d1 += L1
                if mode == 1:
                    d0, d1 = 0, k
                elif mode == 2 and d1 > L1 - d1:
                    d1 = L1 - d1
                _row_add(sigma, base, g[d0, d1], amt[k], j2, L2)


@njit(cache=False)
def _columns_fused4(sigma, g, sites, amt, n):
    """The same sums as mode 0, four columns per pass over each row segment (the row split where any of the
    four wraps around)."""
    L0, L1, L2 = g.shape
    gf = g.ravel()
    for q in range(0, n - n % 4, 4):
        c = np.empty((4, 3), np.int64)
        for u in range(4):
            c[u, 0], c[u, 1], c[u, 2] = _coords(sites[q + u], L1, L2)
        cuts = np.sort(np.array([0, c[0, 2], c[1, 2], c[2, 2], c[3, 2], L2]))
        for i0 in range(L0):
            for i1 in range(L1):
                base = (i0 * L1 + i1) * L2
                rb = np.empty(4, np.int64)
                for u in range(4):
                    d0 = (i0 - c[u, 0]) % L0
                    d1 = (i1 - c[u, 1]) % L1
                    rb[u] = (d0 * L1 + d1) * L2 - c[u, 2]
                for s in range(5):
                    t0, t1 = cuts[s], cuts[s + 1]
                    r0 = rb[0] + (L2 if t0 < c[0, 2] else 0)
                    r1 = rb[1] + (L2 if t0 < c[1, 2] else 0)
                    r2 = rb[2] + (L2 if t0 < c[2, 2] else 0)
                    r3 = rb[3] + (L2 if t0 < c[3, 2] else 0)
                    a0, a1, a2, a3 = amt[q], amt[q + 1], amt[q + 2], amt[q + 3]
                    for t in range(t0, t1):
                        sigma[np.uint64(base + t)] += (a0 * gf[np.uint64(r0 + t)] + a1 * gf[np.uint64(r1 + t)]
                                                       + a2 * gf[np.uint64(r2 + t)] + a3 * gf[np.uint64(r3 + t)])


@njit(inline="always", cache=False)
def _leaf_row(sigma, thr, w, i0, i1, row):
    """(The engine's leaf pass before the write-once one, kept here to time it against.) Lower the level-1 boxes' minimum gaps by the gaps ``Σth_i − σ_i`` of the lattice row ``(i0, i1)``
    (``row``: a scratch row of the last axis' length)."""
    lvl, tree = w.lvl, w.tree
    _, L1, L2 = w.g64.shape
    n1, n2, s0, s1, s2, off = lvl[1, 1], lvl[1, 2], lvl[1, 3], lvl[1, 4], lvl[1, 5], lvl[1, 6]
    base = (i0 * L1 + i1) * L2
    for i2 in range(L2):  # vectorized (unsigned indices: no wrap-around test)
        row[i2] = float(threshold_at(thr, np.uint64(base + i2))) - float(sigma[np.uint64(base + i2)])
    rb = off + ((i0 >> s0) * n1 + (i1 >> s1)) * n2
    if s2 == 0:  # boxes one site long on this axis (level 1 has sides 1 or 2)
        for b2 in range(n2):  # selects, unsigned indices: vectorized
            x = row[np.uint64(b2)]
            y = tree[np.uint64(rb + b2)]
            tree[np.uint64(rb + b2)] = x if x < y else y
    else:
        for b2 in range(n2):
            x = tree[np.uint64(rb + b2)]
            a = row[np.uint64(2 * b2)]
            c = row[np.uint64(2 * b2 + 1)]
            x = a if a < x else x
            tree[np.uint64(rb + b2)] = c if c < x else x


@njit(cache=False)
def _clear_tree(w):
    """Level 1's boxes to +inf (the rows lower them; the levels above are assigned from their children)."""
    lvl, tree = w.lvl, w.tree
    for b in range(lvl[1, 6], lvl[1, 6] + lvl[1, 0] * lvl[1, 1] * lvl[1, 2]):
        tree[b] = math.inf


@njit(cache=False)
def _tree_by_rows(sigma, thr, w):
    """The tree as the engine built it before: level 1 cleared to +inf, lowered row by row, then the levels above."""
    L0, L1, L2 = w.g64.shape
    _clear_tree(w)
    row = np.empty(L2, np.float64)
    for i0 in range(L0):
        for i1 in range(L1):
            _leaf_row(sigma, thr, w, i0, i1, row)
    _upper_levels(w)


@njit(cache=False)
def _columns_with_leaves(sigma, thr, w, g, sites, amt, n):
    """The sync's pass as the engine had it: one column at a time per row, then the row's gaps into the
    tree's level-1 boxes while the row is in cache, then the upper levels."""
    L0, L1, L2 = g.shape
    _clear_tree(w)
    row = np.empty(L2, np.float64)
    for i0 in range(L0):
        for i1 in range(L1):
            base = (i0 * L1 + i1) * L2
            for k in range(n):
                j0, j1, j2 = _coords(sites[k], L1, L2)
                _row_add(sigma, base, g[(i0 - j0) % L0, (i1 - j1) % L1], amt[k], j2, L2)
            _leaf_row(sigma, thr, w, i0, i1, row)
    _upper_levels(w)


def best(f, r=7):
    b = float("inf")
    for _ in range(r):
        t0 = time.process_time()
        f()
        b = min(b, time.process_time() - t0)
    return b


def columns(L: int, n: int = 8) -> None:
    from epframework.engine import local as lo

    op = Driven(scene((L, L), scheme="local")).sim.rule.op
    g = op.greal3
    w = lo.make_work(op)
    sigma = np.zeros(g.size)
    rng = np.random.default_rng(0)
    sites = rng.integers(0, sigma.size, n).astype(np.int64)
    amt = rng.random(n) * 1e-3
    ref = np.zeros_like(sigma)
    _columns(ref, g, sites, amt, n, 0)
    fused = np.zeros_like(sigma)
    _columns_fused4(fused, g, sites, amt, n)
    print(f"L = {L}, {n} columns per pass; fused against the engine's sums: max |diff| {np.max(np.abs(fused - ref)):.1e}")
    thr = np.ones_like(sigma)
    eng = np.zeros_like(sigma)
    lo.add_columns(eng, w, sites, amt, n)
    print(f"  the engine's column pass against one column at a time per row: bit-identical {np.array_equal(eng, ref)}")
    for name, f in [("one column at a time per row (the engine before the four-column sweep)",
                     lambda: _columns(sigma, g, sites, amt, n, 0)),
                    ("the engine's column pass (lo.add_columns: four columns per sweep of a row, same sums)",
                     lambda: lo.add_columns(sigma, w, sites, amt, n)),
                    ("the tree's leaves in the column pass (the engine before; per column, tree included)",
                     lambda: _columns_with_leaves(sigma, thr, w, g, sites, amt, n)),
                    ("the column pass, then the tree built apart (the engine now; per column, tree included)",
                     lambda: (lo.add_columns(sigma, w, sites, amt, n), lo.build_tree(sigma, thr, w))),
                    ("kernel rows cache-resident", lambda: _columns(sigma, g, sites, amt, n, 1)),
                    ("half the kernel", lambda: _columns(sigma, g, sites, amt, n, 2)),
                    ("four columns summed, then added (other sums)", lambda: _columns_fused4(sigma, g, sites, amt, n))]:
        f()
        print(f"  {name}: {1e3 * best(f) / n:.3f} ms per column")


def tree(L: int, path: str | None) -> None:
    """The tree's build: the engine's (write-once leaf boxes) against the build before (cleared, lowered row by
    row), with a uniform (scalar) threshold as the loop passes it and with a threshold array; the stress of a
    run file's checkpoint (``path``) or U(0, 0.9). Both must give the same tree."""
    from epframework.engine import local as lo

    op = Driven(scene((L, L), scheme="local")).sim.rule.op
    w = lo.make_work(op)
    if path:
        import h5py

        with h5py.File(path, "r") as f:
            sigma = f["checkpoint/state/sigma"][...].ravel().astype(np.float64)
    else:
        sigma = np.random.default_rng(0).random(op.n) * 0.9
    a = np.zeros(op.n)

    @njit(cache=False)
    def rw(x):
        for i in range(x.size):
            x[i] += 1e-30

    rw(a)
    fl = best(lambda: rw(a), r=20)
    print(f"L = {L}: one read+write of the stress {1e3 * fl:.3f} ms")
    for name, thr in [("scalar threshold", 1.0), ("threshold array", np.ones(op.n))]:
        _tree_by_rows(sigma, thr, w)
        old = w.tree.copy()
        lo.build_tree(sigma, thr, w)
        same = np.array_equal(old, w.tree)
        t_old = best(lambda thr=thr: _tree_by_rows(sigma, thr, w), r=15)
        t_new = best(lambda thr=thr: lo.build_tree(sigma, thr, w), r=15)
        print(f"  {name}: before {1e3 * t_old:.3f} ms ({t_old / fl:.1f} passes), engine {1e3 * t_new:.3f} ms "
              f"({t_new / fl:.1f} passes), engine/before {t_new / t_old:.2f}; same tree {same}")


def kmax(path: str, L: int, m: int, ks: list[int], chunks: int = 8) -> None:
    import h5py

    with h5py.File(path, "r") as f:
        snap = {k: f["checkpoint/state/" + k][...] for k in ("sigma", "sigma0", "eps", "threshold", "active")}
    runs = {}
    for km in ks:
        d = Driven(scene((L, L), scheme="local"))
        for k, a in snap.items():
            d.state[k][...] = a.reshape(d.state[k].shape)
        d.sim.rule.scheme.av.kmax = km
        d.step()
        runs[km] = {"d": d, "t": 0.0, "n": 0, "pe": 0.0, "c0": dict(d.sim.rule.scheme.av.counts)}
    for _ in range(chunks):  # interleaved, so that the machine's load falls on all alike
        for r in runs.values():
            e0 = float(r["d"].state["eps"].sum())
            t0 = time.process_time()
            for _ in range(m // chunks):
                r["d"].step()
            r["t"] += time.process_time() - t0
            r["n"] += m // chunks
            r["pe"] += float(r["d"].state["eps"].sum()) - e0
    for km, r in runs.items():
        c = r["d"].sim.rule.scheme.av.counts
        per = {k: (c[k] - r["c0"][k]) / r["n"] for k in ("syncs", "columns", "nodes", "activations")}
        print(f"kmax {km}: {1e3 * r['t'] / r['n']:.2f} ms per avalanche, mean size {r['pe'] / r['n']:.1f}, "
              f"{1e3 * r['t'] / r['pe']:.3f} ms per unit plastic strain; per avalanche {per['syncs']:.2f} syncs, "
              f"{per['columns']:.1f} columns for {per['activations']:.1f} activations, {per['nodes']:.0f} boxes visited")


def refcounts(L: int = 16) -> None:
    """The reference-count calls (``NRT_incref``/``NRT_decref``) in the LLVM IR of each scheme's compiled avalanche
    and of ``add_columns_scan``, and the IR blocks holding the most; compiled afresh (an empty numba cache), since
    code loaded from the cache has no IR to read."""
    import os
    import re
    import subprocess
    import sys
    import tempfile

    if os.environ.get("_PROBE_REFCOUNTS") != "1":
        with tempfile.TemporaryDirectory() as tmp:
            env = {**os.environ, "NUMBA_CACHE_DIR": tmp, "_PROBE_REFCOUNTS": "1"}
            subprocess.run([sys.executable, __file__, "refcounts", "--L", str(L)], env=env, check=True)
        return
    from epframework.engine import propagator

    for s in ("euler", "exact"):
        d = Driven(scene((L, L), scheme=s))
        d.step()
        disp = d.sim.rule.loop.avalanche
        for name, fn in ((f"{s} loop: avalanche", disp), ("propagator.add_columns_scan", propagator.add_columns_scan)):
            if not fn.signatures:
                continue
            ir = fn.inspect_llvm(fn.signatures[0])
            key = name.split(": ")[-1].split(".")[-1]
            heads = [(re.search(r'@"?([\w.$]+)', b.split("\n", 1)[0]), b) for b in re.split(r"\ndefine ", ir)[1:]]
            body = [b for m, b in heads if m and m.group(1).startswith("_ZN") and "cpython" not in m.group(1)
                    and key in m.group(1)]
            blocks: dict[str, int] = {}
            for b in body:
                cur = "entry"
                for line in b.splitlines():
                    m = re.match(r'^([A-Za-z0-9_.$"-]+):', line)
                    if m:
                        cur = m.group(1)
                    if "call" in line and ("@NRT_incref" in line or "@NRT_decref" in line):
                        blocks[cur] = blocks.get(cur, 0) + 1
            top = sorted(blocks.items(), key=lambda kv: -kv[1])[:5]
            print(f"{name}: {sum(blocks.values())} reference-count calls in {len(blocks)} IR blocks; most: "
                  + ", ".join(f"{b} {n}" for b, n in top))


def overhead(L: int, n: int = 5000) -> None:
    runs = {}
    for s in ("exact", "euler", "local"):
        sc = scene((L, L), scheme=s)
        sc = sc.model_copy(update={"numerics": sc.numerics.model_copy(update={"dt": 0.05})})
        d = Driven(sc)
        d.to_strain(0.5)
        runs[s] = [d, float("inf")]
    for _ in range(5):
        for r in runs.values():
            t0 = time.process_time()
            for _ in range(n):
                r[0].step()
            r[1] = min(r[1], time.process_time() - t0)
    print(f"L = {L}, load + relax from Python (Euler at dt = 0.05): "
          + ", ".join(f"{s} {1e6 * r[1] / n:.1f} µs per avalanche" for s, r in runs.items()))


def fft(sizes: list[int]) -> None:
    """Wall time of one FFT convolution (``Propagator.convolve``, float64, 2D Eshelby) with each backend, best of 5
    repeats of a loop of calls (the plan made before; pyfftw's import not counted)."""
    from epframework.engine.propagator import HAVE_PYFFTW, Propagator

    for L in sizes:
        out = {}
        for backend in ("pyfftw", "scipy") if HAVE_PYFFTW else ("scipy",):
            op = Propagator(Driven(scene((L, L))).sim.op.gq, dtype=np.dtype("float64"), backend=backend)
            f = np.random.default_rng(1).random(op.n)
            op.convolve(f)
            reps = max(1, 200_000 // (L * L))
            best = math.inf
            for _ in range(5):
                t0 = time.perf_counter()
                for _ in range(reps):
                    op.convolve(f)
                best = min(best, (time.perf_counter() - t0) / reps)
            out[backend] = best
        print(f"L = {L}: " + ", ".join(f"{b} {1e6 * t:.0f} µs" for b, t in out.items())
              + (f", scipy / pyfftw {out['scipy'] / out['pyfftw']:.2f}" if len(out) == 2 else ""))


def farfield(L: int) -> None:
    """The far field's pieces on 2D Eshelby (κ = 1) at L: g_R and one near column at R = 16, 32, 64, one full column
    (the engine's ``add_column``), and a flush of 60 deferred sources with their near columns (best of 5)."""
    from epframework.engine import farfield as ff
    from epframework.engine.propagator import add_column, pad3

    op = Driven(scene((L, L))).sim.op
    s3 = pad3(op.shape)
    g64 = np.ascontiguousarray(op.greal.reshape(s3))
    sigma = np.zeros(op.n)
    sites = (np.arange(2000) * 7919) % op.n
    for R in (16, 32, 64):
        radii = ff.patch_radii(s3, R)
        ff.add_near_column(sigma, op.greal3, 1, 1e-3, radii)
        t = min(_timed(lambda r=radii: [ff.add_near_column(sigma, op.greal3, int(j), 1e-3, r) for j in sites])
                for _ in range(5)) / sites.size
        print(f"L = {L}, R = {R}: g_R = {ff.far_bound(g64, radii):.3g}, near column {1e6 * t:.1f} µs")
    add_column(sigma, op.greal3, 1, 1e-3)
    t = min(_timed(lambda: [add_column(sigma, op.greal3, int(j), 1e-3) for j in sites[:20]]) for _ in range(5)) / 20
    print(f"full column {1e6 * t:.0f} µs")
    far = ff.FarField(op, 32)
    src = np.arange(60) * 1000 % op.n

    def flush():
        far.add(sigma, src, np.full(60, 1e-3))
        far.flush(sigma)

    flush()
    print(f"60 near columns and their flush (one FFT, scipy, float64): {1e3 * min(_timed(flush) for _ in range(5)):.1f} ms")


@njit(cache=False)
def _fused_argmin(thr, sigma):
    """The argmin of thr − σ in one scalar loop (the form tried for the driver and not kept)."""
    k = 0
    best = thr[0] - sigma[0]
    for i in range(1, sigma.size):
        x = thr[i] - sigma[i]
        if x < best:
            best = x
            k = i
    return k, best


def weakest(L: int) -> None:
    """The driver's weakest site at L (2D, random stresses): distances into a fresh array then numpy's argmin (the
    driver before), into a kept buffer (LatticeRule.weakest now), and the fused scalar loop; best of 5."""
    from epframework.engine.propagator import distances_uniform

    rng = np.random.default_rng(0)
    n = L * L
    sigma, thr, buf = rng.normal(0.5, 0.2, n), np.ones(n), np.empty(n)
    reps = max(5, 30_000_000 // n)

    def fresh():
        x = np.empty_like(thr)
        distances_uniform(thr, sigma, x)
        return int(x.argmin())

    def kept():
        distances_uniform(thr, sigma, buf)
        return int(buf.argmin())

    out = {}
    for name, f in (("fresh array", fresh), ("kept buffer", kept), ("fused loop", lambda: _fused_argmin(thr, sigma))):
        f()
        out[name] = min(_timed(lambda f=f: [f() for _ in range(reps)]) for _ in range(5)) / reps
    print(f"L = {L}: " + ", ".join(f"{k} {1e6 * v:.0f} µs" for k, v in out.items()))


def _timed(f) -> float:
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=["columns", "tree", "kmax", "overhead", "refcounts", "fft", "farfield",
                                           "weakest"])
    ap.add_argument("state", nargs="?", help="kmax (needed), tree (optional): a run file with a checkpoint (a steady "
                    "state)")
    ap.add_argument("--L", type=int, default=1024)
    ap.add_argument("--avalanches", type=int, default=320)
    ap.add_argument("--kmax", default="8,16,24")
    ap.add_argument("--sizes", default="16,32,64,128,1024", help="fft: lattice sizes L (2D)")
    a = ap.parse_args()
    if a.what == "columns":
        columns(a.L)
    elif a.what == "tree":
        tree(a.L, a.state)
    elif a.what == "kmax":
        if not a.state:
            raise SystemExit("kmax needs a run file (state)")
        kmax(a.state, a.L, a.avalanches, [int(k) for k in a.kmax.split(",")])
    elif a.what == "refcounts":
        refcounts(a.L)
    elif a.what == "fft":
        fft([int(v) for v in a.sizes.split(",")])
    elif a.what == "farfield":
        farfield(a.L)
    elif a.what == "weakest":
        weakest(a.L)
    else:
        overhead(a.L)


if __name__ == "__main__":
    main()
