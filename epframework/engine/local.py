"""The local exact scheme: the exact continuous-time Picard avalanche with work per event that does not grow with N.

Same dynamics as :mod:`epframework.engine.exact` (onset at rate 1/τon above threshold, ``ε̇ = Σ`` on
active sites solved exactly on the active block's spectrum, offset at rate 1/τoff, the law's renewal at
each deactivation), with three changes of bookkeeping (the argument is in docs/architecture.md, section
"The local scheme"):

- the stale stress σ and the pending strains ``P_k`` of the set K (sites active at some time in the
  avalanche) are kept for the whole avalanche; σ and ε are brought up to date once, at its end (|K|
  kernel columns, or one FFT); inside it only the strains of K's inactive sites are moved into σ and
  ε, when there are more than ``kmax`` of them (a sync; the active sites keep theirs);
- the candidate list is kept by a *tree bound* instead of a Cauchy–Schwarz bound that needs
  ``Σ_{k∈K} G_ik²`` at every site: a pyramid of boxes holds, per box, the minimum over its sites of the
  gap ``Σth_i − σ_i`` (stale σ), and per level ℓ a table ``T_ℓ[Δ]`` holds the largest ``|G(r)|`` over the
  offsets ``r ≠ 0`` between a site of one box and a site of a box Δ boxes away. Each source k of K holds
  a *reservation* ``R_k ≥ |P_k(t)|`` that only grows within an *epoch* (from a tree build to the next);
  a box can hold no candidate when its minimum gap is at least ``Σ_k R_k T[...]``;
- the boxes are kept as a *frontier* F (the boxes that passed, with their bound) and the *watched* sites
  (those of opened level-1 boxes, and K's), each with its bound: raising a reservation (a new source, a
  source active again, the strain budget used up, a kick) adds the source's term to every frontier box
  and watched site (one table entry each, from a level coarser with the distance: :func:`pair_bound`),
  opens the boxes that fail and lists the watched sites that fail — no descent from the root per
  activation. σ changes only at syncs, which start a new epoch (tree and frontier rebuilt).

The loop is :mod:`epframework.engine.schemes.local_template`, specialized per renewal by
:mod:`epframework.engine.codegen`. Its work arrays travel as one :data:`LocalWork` bundle (named
fields); the loop's scalars and counters are the fields of the one-record array ``st``
(:data:`STATE_DTYPE`). Every work array is at rest between avalanches, so none is part of a checkpoint.
"""
from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from .avalanche import ExactScheme
from .exact import _coords, _g_at, _stress_now
from .propagator import _row_add, threshold_at
from .scheme import resolve_fft_threshold

DONE, NEED_FFT, TOO_MANY_EVENTS = 0, 1, 2
_SLACK = 1e-6  # relative margin of the bound (covers the round-off of its float64 sums)

#: the work bundle of the loop (arrays only; sizes: n sites unless said)
LocalWork = namedtuple("LocalWork", [
    "g64",      # float64 kernel, padded to 3-d: exact stresses, block spectra, the leaves' test
    "greal3",   # the kernel in the run dtype: the column adds to σ
    "lvl",      # int64 (levels, 8): per level n0, n1, n2 (boxes per axis), s0, s1, s2 (log2 box side), offset
    "tree",     # float64: per box of levels ≥ 1 the minimum gap Σth − σ over its sites (stale σ)
    "tab",      # float64: per level ≥ 1 the table T_ℓ[Δ] (same layout as the boxes)
    "stack",    # int64 (boxes + depth × 8 + top boxes, 4): the descent's stack (level, box coordinates)
    "fbox", "fbeta", "fgap",  # the frontier F: per box its level and coordinates, its bound, its minimum gap
    "wsite", "wc", "wbeta", "wpos",  # the watched sites, their coordinates, their bounds; a site's position (or −1)
    "wgap", "wskip",          # per watched entry its gap (see _gap) and 1 while it is active or listed
    "lg",       # int64 (largest axis + 1): ⌊log2 r⌋ (0 at r = 0), for the coarsening of pair_bound
    "gsum", "gl", "gc", "ng",  # source groups: per box of levels ≥ 1 the summed reservation; per level the list
    "alist", "sa",            # active sites and their stresses now
    "klist", "kpos", "kc",    # K, the position of a site in K (or −1), K's coordinates (nk × 3)
    "P", "pbar",              # pending strain of K's sites, and its reservation R (a bound until the horizon)
    "cand", "cpos",           # candidate list, position of a site in it (or −1)
    "touched", "tflag",       # sites active at some time in the avalanche
    "amt", "deps",            # amounts added at a sync (run dtype); deps: the FFT hand-off (run dtype)
    "st",                     # one record of STATE_DTYPE
])

STATE_DTYPE = np.dtype([
    ("m", np.int64), ("nk", np.int64), ("nc", np.int64), ("nt", np.int64), ("final", np.int64),
    ("events", np.int64), ("proposals", np.int64), ("activations", np.int64), ("deactivations", np.int64),
    ("rounds", np.int64), ("syncs", np.int64), ("fft_syncs", np.int64),
    ("columns", np.int64), ("nodes", np.int64), ("leaf_tests", np.int64), ("nf", np.int64), ("nw", np.int64),
    ("epochs", np.int64), ("charges", np.int64), ("charged", np.int64),
    ("t", np.float64), ("size", np.float64), ("used", np.float64),
], align=True)


# --------------------------------------------------------------------------- setup (Python)
def levels(shape3) -> np.ndarray:
    """The box pyramid of a padded 3-d shape: row ℓ = (n0, n1, n2, s0, s1, s2, offset, 0) with box side
    ``2^{s_a}`` per axis, ``s_a = min(ℓ, p_a)`` where ``2^{p_a}`` is the largest power of 2 dividing
    ``L_a`` (so boxes tile every axis exactly: 48 = 16·3 has 3 boxes of 16 at the top); offsets of
    levels ≥ 1 into :attr:`LocalWork.tree` (level 0, the sites, has none). At least one level above
    the sites (an odd lattice gets boxes of one site)."""
    p = [(int(L) & -int(L)).bit_length() - 1 for L in shape3]
    top = max(1, max(p))
    rows = []
    off = 0
    for ell in range(top + 1):
        s = [min(ell, pa) for pa in p]
        n = [int(L) >> sa for L, sa in zip(shape3, s, strict=True)]
        rows.append([*n, *s, off if ell else -1, 0])
        if ell:
            off += n[0] * n[1] * n[2]
    return np.asarray(rows, np.int64)


def bound_tables(g64: np.ndarray, lvl: np.ndarray) -> np.ndarray:
    """``T_ℓ[Δ]`` for every level ℓ ≥ 1, flat in the layout of :func:`levels`.

    ``T_0 = |G|`` with ``T_0[0] = 0`` (a site is no source of its own bound), and
    ``T_ℓ[Δ] = max_{δ} T_{ℓ−1}[f Δ + δ]`` (per axis: f = 2 and δ ∈ {−1, 0, 1} where the level halves
    the axis, f = 1 and δ = 0 where it does not; indices periodic), since the children of boxes a and
    b are ``f a + c_a`` and ``f b + c_b`` with ``c ∈ {0, f − 1}``, whose difference is ``f (a − b) + δ``."""
    import itertools

    t = np.abs(g64).astype(np.float64)
    t[0, 0, 0] = 0.0
    out = []
    for ell in range(1, lvl.shape[0]):
        n, s = lvl[ell, :3], lvl[ell, 3:6]
        f = s - lvl[ell - 1, 3:6]
        nprev = lvl[ell - 1, :3]
        new = np.zeros(tuple(n), np.float64)
        for d in itertools.product(*[(-1, 0, 1) if fa else (0,) for fa in f]):
            idx = [((np.arange(n[a]) << f[a]) + d[a]) % nprev[a] for a in range(3)]
            np.maximum(new, t[np.ix_(*idx)], out=new)
        t = new
        out.append(new.ravel())
    return np.concatenate(out)


def make_work(op, dtype=None) -> LocalWork:
    """The work bundle for the :class:`~epframework.engine.Propagator` ``op``."""
    from .propagator import pad3

    n = op.n
    shape3 = pad3(op.shape)
    g64 = np.ascontiguousarray(op.greal.reshape(shape3), dtype=np.float64)
    lvl = levels(shape3)
    nb = int(lvl[-1, 6] + np.prod(lvl[-1, :3]))  # boxes of all levels ≥ 1
    rdt = op.dtype if dtype is None else dtype
    return LocalWork(
        g64=g64, greal3=op.greal3, lvl=lvl, tree=np.zeros(nb, np.float64), tab=bound_tables(g64, lvl),
        stack=np.zeros((nb + 8 * (lvl.shape[0] + 1) + int(np.prod(lvl[-1, :3])), 4), np.int64),
        fbox=np.zeros((nb, 4), np.int64), fbeta=np.zeros(nb, np.float64), fgap=np.zeros(nb, np.float64),
        wsite=np.zeros(n, np.int64), wc=np.zeros((n, 3), np.int64), wbeta=np.zeros(n, np.float64),
        wpos=np.full(n, -1, np.int64), wgap=np.zeros(n, np.float64), wskip=np.zeros(n, np.uint8), gsum=np.zeros(nb, np.float64), gl=np.zeros(nb, np.int64),
        gc=np.zeros((nb, 3), np.int64), ng=np.zeros(lvl.shape[0], np.int64),
        lg=np.array([max(r, 1).bit_length() - 1 for r in range(max(shape3) + 1)], np.int64),
        alist=np.zeros(n, np.int64), sa=np.zeros(n, np.float64), klist=np.zeros(n, np.int64),
        kpos=np.full(n, -1, np.int64), kc=np.zeros((n, 3), np.int64), P=np.zeros(n, np.float64),
        pbar=np.zeros(n, np.float64), cand=np.zeros(n, np.int64), cpos=np.full(n, -1, np.int64),
        touched=np.zeros(n, np.int64), tflag=np.zeros(n, np.uint8), amt=np.zeros(n, rdt), deps=np.zeros(n, rdt),
        st=np.zeros(1, STATE_DTYPE))


# --------------------------------------------------------------------------- compiled pieces
@njit(inline="always", cache=True)
def _leaf_row(sigma, thr, w, i0, i1, row):
    """Lower the level-1 boxes' minimum gaps by the gaps ``Σth_i − σ_i`` of the lattice row ``(i0, i1)``
    (``row``: a scratch row of the last axis' length)."""
    lvl, tree = w.lvl, w.tree
    _, L1, L2 = w.g64.shape
    n1, n2, s0, s1, s2, off = lvl[1, 1], lvl[1, 2], lvl[1, 3], lvl[1, 4], lvl[1, 5], lvl[1, 6]
    base = (i0 * L1 + i1) * L2
    for i2 in range(L2):  # vectorized (unsigned indices: no wrap-around test)
        row[i2] = float(threshold_at(thr, np.uint64(base + i2))) - float(sigma[np.uint64(base + i2)])
    rb = off + ((i0 >> s0) * n1 + (i1 >> s1)) * n2
    if s2 == 0:  # boxes one site long on this axis (level 1 has sides 1 or 2)
        for b2 in range(n2):
            x = row[b2]
            if x < tree[rb + b2]:
                tree[rb + b2] = x
    else:
        for b2 in range(n2):
            x = tree[rb + b2]
            a = row[2 * b2]
            c = row[2 * b2 + 1]
            if a < x:
                x = a
            if c < x:
                x = c
            tree[rb + b2] = x


@njit(cache=True)
def _clear_tree(w):
    """Level 1's boxes to +inf (the rows lower them; the levels above are assigned from their children)."""
    lvl, tree = w.lvl, w.tree
    for b in range(lvl[1, 6], lvl[1, 6] + lvl[1, 0] * lvl[1, 1] * lvl[1, 2]):
        tree[b] = math.inf


@njit(cache=True)
def _upper_levels(w):
    """Every box of level ≥ 2: the minimum of its children's, row by row along the last axis (contiguous
    runs, which LLVM vectorizes; unsigned indices as in ``_row_add``)."""
    lvl, tree = w.lvl, w.tree
    for ell in range(2, lvl.shape[0]):
        m1, m2, oc = lvl[ell - 1, 1], lvl[ell - 1, 2], lvl[ell - 1, 6]
        n0, n1, n2, o = lvl[ell, 0], lvl[ell, 1], lvl[ell, 2], lvl[ell, 6]
        f0 = lvl[ell, 3] - lvl[ell - 1, 3]
        f1 = lvl[ell, 4] - lvl[ell - 1, 4]
        f2 = lvl[ell, 5] - lvl[ell - 1, 5]
        for b0 in range(n0):
            for b1 in range(n1):
                ob = o + (b0 * n1 + b1) * n2
                first = True
                for q0 in range(f0 + 1):
                    for q1 in range(f1 + 1):
                        cb = oc + (((b0 << f0) + q0) * m1 + (b1 << f1) + q1) * m2
                        if f2:
                            if first:
                                for b2 in range(n2):
                                    x = tree[np.uint64(cb + 2 * b2)]
                                    y = tree[np.uint64(cb + 2 * b2 + 1)]
                                    tree[np.uint64(ob + b2)] = y if y < x else x
                            else:
                                for b2 in range(n2):
                                    x = tree[np.uint64(cb + 2 * b2)]
                                    y = tree[np.uint64(cb + 2 * b2 + 1)]
                                    x = y if y < x else x
                                    z = tree[np.uint64(ob + b2)]
                                    tree[np.uint64(ob + b2)] = x if x < z else z
                        else:
                            if first:
                                for b2 in range(n2):
                                    tree[np.uint64(ob + b2)] = tree[np.uint64(cb + b2)]
                            else:
                                for b2 in range(n2):
                                    x = tree[np.uint64(cb + b2)]
                                    z = tree[np.uint64(ob + b2)]
                                    tree[np.uint64(ob + b2)] = x if x < z else z
                        first = False


@njit(cache=True)
def build_tree(sigma, thr, w):
    """Every box's minimum gap ``Σth_i − σ_i`` over its sites (all sites, K's included: a minimum over
    more sites is a lower bound of the minimum over the sites outside K, which is all the test needs)."""
    L0, L1, L2 = w.g64.shape
    _clear_tree(w)
    row = np.empty(L2, np.float64)
    for i0 in range(L0):
        for i1 in range(L1):
            _leaf_row(sigma, thr, w, i0, i1, row)
    _upper_levels(w)


@njit(inline="always", cache=True)
def _tab_at(lvl, tab, ell, b0, b1, b2, c0, c1, c2):
    """``T_ℓ[b − c]`` for the boxes ``b`` and ``c`` of level ``ell`` (periodic difference)."""
    n0, n1, n2 = lvl[ell, 0], lvl[ell, 1], lvl[ell, 2]
    d0 = b0 - c0
    if d0 < 0:
        d0 += n0
    d1 = b1 - c1
    if d1 < 0:
        d1 += n1
    d2 = b2 - c2
    if d2 < 0:
        d2 += n2
    return tab[lvl[ell, 6] + (d0 * n1 + d1) * n2 + d2]


@njit(inline="always", cache=True)
def pair_bound(w, ell, a0, a1, a2, k0, k1, k2):
    """A bound of ``|G_ik|`` for every site i of the level-``ell`` box whose first site is ``a`` and every
    ``k ≠ i`` of the level-``ell`` box holding site ``k`` (``ell = 0``: the sites a and k themselves).

    ``T_ℓ'`` of the two boxes' ancestors at a level ``ℓ' ≥ ell``: every pair of sites of two boxes is a
    pair of sites of their ancestors, so any coarser table bounds it too. ℓ' grows with the distance
    ``r`` (largest per-axis periodic distance in sites): ``ℓ' = max(ell, ⌊log2 r⌋ − 2)``, so that the boxes'
    offset stays below 8 boxes per axis: the look-ups fall in a few cached entries near each table's origin
    (the whole kernel would be a random access per pair), at a loss of tightness that shrinks with r
    (boxes of side ≤ r/4). ``|G|`` itself where ℓ' = 0 (r < 8)."""
    L0, L1, L2 = w.g64.shape
    d0 = a0 - k0 if a0 >= k0 else k0 - a0
    if 2 * d0 > L0:
        d0 = L0 - d0
    d1 = a1 - k1 if a1 >= k1 else k1 - a1
    if 2 * d1 > L1:
        d1 = L1 - d1
    d2 = a2 - k2 if a2 >= k2 else k2 - a2
    if 2 * d2 > L2:
        d2 = L2 - d2
    r = d0
    if d1 > r:
        r = d1
    if d2 > r:
        r = d2
    lvl = w.lvl
    e = w.lg[r] - 2
    if e < ell:
        e = ell
    if e >= lvl.shape[0]:
        e = lvl.shape[0] - 1
    if e == 0:
        return abs(_g_at(w.g64, a0, a1, a2, k0, k1, k2))
    s0, s1, s2 = lvl[e, 3], lvl[e, 4], lvl[e, 5]
    return _tab_at(lvl, w.tab, e, a0 >> s0, a1 >> s1, a2 >> s2, k0 >> s0, k1 >> s1, k2 >> s2)


@njit(cache=True)
def _register(w, k, delta):
    """Add ``delta`` to the reservation of the source at position ``k`` of K in the source groups: per level
    ℓ ≥ 1 the boxes holding a source (``gl``, ``gc``: flat index and coordinates, ``ng[ℓ]`` of them from the
    level's offset; ``gc``: the box's first site) and their summed reservation (``gsum``, indexed by box)."""
    lvl = w.lvl
    for ell in range(1, lvl.shape[0]):
        off = lvl[ell, 6]
        c0, c1, c2 = w.kc[k, 0] >> lvl[ell, 3], w.kc[k, 1] >> lvl[ell, 4], w.kc[k, 2] >> lvl[ell, 5]
        x = (c0 * lvl[ell, 1] + c1) * lvl[ell, 2] + c2
        if w.gsum[off + x] == 0.0:  # a new source box (reservations are > 0)
            g = off + w.ng[ell]
            w.gl[g] = x
            w.gc[g, 0], w.gc[g, 1], w.gc[g, 2] = c0 << lvl[ell, 3], c1 << lvl[ell, 4], c2 << lvl[ell, 5]
            w.ng[ell] += 1
        w.gsum[off + x] += delta


@njit(inline="always", cache=True)
def group_bound(w, ell, b0, b1, b2):
    """A bound of ``Σ_{k∈K} R_k |G_ik|`` over the sites i of the box ``b`` of level ``ell``: one term per
    source box of that level, its summed reservation times :func:`pair_bound` of the two boxes (the same
    for every source of the group)."""
    lvl = w.lvl
    off = lvl[ell, 6]
    a0, a1, a2 = b0 << lvl[ell, 3], b1 << lvl[ell, 4], b2 << lvl[ell, 5]
    s = 0.0
    for g in range(off, off + w.ng[ell]):
        s += w.gsum[off + w.gl[g]] * pair_bound(w, ell, a0, a1, a2, w.gc[g, 0], w.gc[g, 1], w.gc[g, 2])
    return s


@njit(inline="always", cache=True)
def site_bound(w, i0, i1, i2, nk, skip):
    """A bound of ``Σ_{k∈K, k≠skip} |G_ik| R_k`` (``skip``: a position in K, or −1; :func:`pair_bound` per
    source), without the slack."""
    s = 0.0
    for k in range(nk):
        if k != skip:
            s += pair_bound(w, 0, i0, i1, i2, w.kc[k, 0], w.kc[k, 1], w.kc[k, 2]) * w.pbar[k]
    return s


@njit(inline="always", cache=True)
def _gap(sigma, thr, w, i):
    """The gap of site ``i`` that its bound is tested against: ``Σth_i − σ_i``, less its own pending strain's
    exact effect ``G_ii P_i`` if it is in K (P_i is frozen while i is inactive, the only time it is tested)."""
    x = float(threshold_at(thr, i)) - float(sigma[i])
    k = w.kpos[i]
    if k >= 0:
        x -= w.g64[0, 0, 0] * w.P[k]
    return x


@njit(inline="always", cache=True)
def _list(w, i):
    """Append ``i`` to the candidate list (its watched entry is then skipped by the tests)."""
    st = w.st[0]
    w.cand[st.nc] = i
    w.cpos[i] = st.nc
    st.nc += 1
    w.wskip[w.wpos[i]] = 1


@njit(cache=True)
def watch(sigma, thr, active, w, i):
    """Watch site ``i`` one by one from now on: its bound ``Σ_{k∈K, k≠i} |G_ik| R_k`` from scratch (bounded
    per pair by :func:`pair_bound`) and its gap, kept with the entry (the tests then read only the watched
    arrays, in order); listed if it is inactive and its gap is below its bound (with the slack)."""
    st = w.st[0]
    x = st.nw
    i0, i1, i2 = _coords(i, w.g64.shape[1], w.g64.shape[2])
    w.wsite[x] = i
    w.wc[x, 0], w.wc[x, 1], w.wc[x, 2] = i0, i1, i2
    w.wpos[i] = x
    beta = site_bound(w, i0, i1, i2, st.nk, w.kpos[i])
    w.wbeta[x] = beta
    w.wgap[x] = _gap(sigma, thr, w, i)
    w.wskip[x] = 1 if active[i] or w.cpos[i] >= 0 else 0
    st.nw = x + 1
    st.leaf_tests += 1
    if w.wskip[x] == 0 and w.wgap[x] < beta * (1.0 + _SLACK):
        _list(w, i)


@njit(cache=True)
def descend(sigma, thr, active, w, nst):
    """Open the boxes on the stack (``nst`` of them): a box whose minimum gap is at least its bound (from the
    source groups, with the slack) joins the frontier F; a failing level-1 box has its unwatched sites
    watched; a failing higher box has its children pushed."""
    st = w.st[0]
    lvl, tree, stack = w.lvl, w.tree, w.stack
    _, L1, L2 = w.g64.shape
    while nst > 0:
        nst -= 1
        ell, b0, b1, b2 = stack[nst, 0], stack[nst, 1], stack[nst, 2], stack[nst, 3]
        st.nodes += 1
        gap = tree[lvl[ell, 6] + (b0 * lvl[ell, 1] + b1) * lvl[ell, 2] + b2]
        beta = group_bound(w, ell, b0, b1, b2)
        if gap >= beta * (1.0 + _SLACK):
            f = st.nf
            w.fbox[f, 0], w.fbox[f, 1], w.fbox[f, 2], w.fbox[f, 3] = ell, b0, b1, b2
            w.fbeta[f] = beta
            w.fgap[f] = gap
            st.nf = f + 1
            continue
        if ell == 1:
            s0, s1, s2 = lvl[1, 3], lvl[1, 4], lvl[1, 5]
            for i0 in range(b0 << s0, (b0 + 1) << s0):
                for i1 in range(b1 << s1, (b1 + 1) << s1):
                    for i2 in range(b2 << s2, (b2 + 1) << s2):
                        i = (i0 * L1 + i1) * L2 + i2
                        if w.wpos[i] < 0:
                            watch(sigma, thr, active, w, i)
            continue
        f0, f1, f2 = lvl[ell, 3] - lvl[ell - 1, 3], lvl[ell, 4] - lvl[ell - 1, 4], lvl[ell, 5] - lvl[ell - 1, 5]
        for c0 in range(b0 << f0, (b0 << f0) + f0 + 1):
            for c1 in range(b1 << f1, (b1 << f1) + f1 + 1):
                for c2 in range(b2 << f2, (b2 << f2) + f2 + 1):
                    stack[nst, 0], stack[nst, 1], stack[nst, 2], stack[nst, 3] = ell - 1, c0, c1, c2
                    nst += 1


@njit(cache=True)
def clear_epoch(w):
    """Empty the candidate list, the watched sites, the frontier and the source groups (back at rest)."""
    st = w.st[0]
    lvl = w.lvl
    for c in range(st.nc):
        w.cpos[w.cand[c]] = -1
    st.nc = 0
    for x in range(st.nw):
        w.wpos[w.wsite[x]] = -1
    st.nw = 0
    st.nf = 0
    for ell in range(1, lvl.shape[0]):
        off = lvl[ell, 6]
        for g in range(off, off + w.ng[ell]):
            w.gsum[off + w.gl[g]] = 0.0
        w.ng[ell] = 0


@njit(cache=True)
def start_epoch(sigma, thr, active, w, b):
    """A new epoch of the candidate list, after the tree was built from σ: the reservations ``R_k = |P_k| +
    b`` (active k) or ``|P_k|`` (inactive k), the strain budget's use reset; the frontier, the watched
    sites and the list rebuilt: K's sites watched, then the descent from the top boxes. Returns the count
    of candidates."""
    st = w.st[0]
    lvl = w.lvl
    clear_epoch(w)
    nk = st.nk
    for k in range(nk):
        r = abs(w.P[k]) + (b if active[w.klist[k]] else 0.0)
        w.pbar[k] = r
        if r > 0.0:
            _register(w, k, r)
    for k in range(nk):
        watch(sigma, thr, active, w, w.klist[k])
    top = lvl.shape[0] - 1
    nst = 0
    for c0 in range(lvl[top, 0]):
        for c1 in range(lvl[top, 1]):
            for c2 in range(lvl[top, 2]):
                w.stack[nst, 0], w.stack[nst, 1], w.stack[nst, 2], w.stack[nst, 3] = top, c0, c1, c2
                nst += 1
    descend(sigma, thr, active, w, nst)
    st.epochs += 1
    st.used = 0.0
    return st.nc


@njit(cache=True)
def charge(sigma, thr, active, w, srcs, dels, ns):
    """Raise the reservations of the sources at positions ``srcs[:ns]`` of K by ``dels[:ns]`` (> 0): every
    frontier box's bound and every watched site's bound gets the new sources' terms (one table entry or
    one kernel entry each); a box whose bound passes its minimum gap is opened (:func:`descend`, with the
    groups updated first, so the boxes and sites it adds have their bounds from scratch); a watched
    inactive site that fails its test is listed."""
    st = w.st[0]
    lvl = w.lvl
    for q in range(ns):
        w.pbar[srcs[q]] += dels[q]
        _register(w, srcs[q], dels[q])
    keep = 0
    nst = 0
    for f in range(st.nf):
        ell, b0, b1, b2 = w.fbox[f, 0], w.fbox[f, 1], w.fbox[f, 2], w.fbox[f, 3]
        a0, a1, a2 = b0 << lvl[ell, 3], b1 << lvl[ell, 4], b2 << lvl[ell, 5]
        add = 0.0
        for q in range(ns):
            k = srcs[q]
            add += dels[q] * pair_bound(w, ell, a0, a1, a2, w.kc[k, 0], w.kc[k, 1], w.kc[k, 2])
        beta = w.fbeta[f] + add
        if w.fgap[f] >= beta * (1.0 + _SLACK):
            if keep != f:
                w.fbox[keep, 0], w.fbox[keep, 1], w.fbox[keep, 2], w.fbox[keep, 3] = ell, b0, b1, b2
                w.fgap[keep] = w.fgap[f]
            w.fbeta[keep] = beta
            keep += 1
        else:
            w.stack[nst, 0], w.stack[nst, 1], w.stack[nst, 2], w.stack[nst, 3] = ell, b0, b1, b2
            nst += 1
    st.charged += st.nf + st.nw
    st.nf = keep
    for x in range(st.nw):
        i = w.wsite[x]
        add = 0.0
        for q in range(ns):
            k = srcs[q]
            if w.klist[k] != i:
                add += dels[q] * pair_bound(w, 0, w.wc[x, 0], w.wc[x, 1], w.wc[x, 2], w.kc[k, 0], w.kc[k, 1],
                                            w.kc[k, 2])
        beta = w.wbeta[x] + add
        w.wbeta[x] = beta
        if w.wskip[x] == 0 and w.wgap[x] < beta * (1.0 + _SLACK):
            _list(w, i)
    descend(sigma, thr, active, w, nst)
    st.charges += 1


@njit(cache=True)
def reserve(sigma, thr, active, w, k, r):
    """Make the reservation of the source at position ``k`` of K at least ``r`` (charging the difference)."""
    d = r - w.pbar[k]
    if d > 0.0:
        srcs = np.full(1, k, np.int64)
        dels = np.full(1, d, np.float64)
        charge(sigma, thr, active, w, srcs, dels, 1)


@njit(cache=True)
def retest(sigma, thr, w, i):
    """Site ``i`` turned off (its renewal done, its P_i now frozen): its gap again, its tests resumed, and
    listed if its gap is below its bound."""
    x = w.wpos[i]
    w.wgap[x] = _gap(sigma, thr, w, i)
    w.wskip[x] = 0
    if w.wgap[x] < w.wbeta[x] * (1.0 + _SLACK):
        _list(w, i)


@njit(cache=True)
def unstable_first(sigma, thr, w):
    """With no site active nothing moves: reorder the candidate list so that the sites above threshold now
    (exact stresses) come first, and return their count (the others stay listed for later)."""
    st = w.st[0]
    nu = 0
    de = np.zeros(0, np.float64)
    for c in range(st.nc):
        i = w.cand[c]
        if _stress_now(i, sigma, w.g64, w.kc, w.P, st.nk, w.alist, w.kpos, de, 0) > threshold_at(thr, i):
            j = w.cand[nu]
            w.cand[nu], w.cand[c] = i, j
            w.cpos[i], w.cpos[j] = nu, c
            nu += 1
    return nu


@njit(cache=True)
def add_columns_tree(sigma, thr, w, sites, amt, n, tree):
    """``sigma += Σ_{k<n} amt[k] G(· − sites[k])`` in one pass, row by row along the last axis, and (if
    ``tree``) the tree rebuilt from the new stress in the same pass."""
    L0, L1, L2 = w.greal3.shape
    if tree:
        _clear_tree(w)
    row = np.empty(L2, np.float64)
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
                _row_add(sigma, base, w.greal3[d0, d1], amt[k], j2, L2)
            if tree:
                _leaf_row(sigma, thr, w, i0, i1, row)
    if tree:
        _upper_levels(w)


@njit(cache=True)
def flush(sigma, thr, eps, active, w, fft_threshold, tree):
    """Move the inactive sites of K into σ and ε: their pending strains, as run-dtype amounts, go to ε
    and to σ (columns, with the tree rebuilt in the same pass if ``tree``; or left in ``deps``, returning
    True, when there are more than ``fft_threshold``, for the caller's FFT, after which the tree must be
    rebuilt); they leave K. The active sites stay in K with their pending strains."""
    st = w.st[0]
    nk = st.nk
    sites = np.empty(nk, np.int64)
    n = 0
    tot = 0.0
    for k in range(nk):
        j = w.klist[k]
        if active[j] == 0:
            a = sigma.dtype.type(w.P[k])
            w.amt[n] = a
            sites[n] = j
            eps[j] += a
            tot += a
            n += 1
    st.size += tot
    fft = n > fft_threshold
    if fft:
        for k in range(n):
            w.deps[sites[k]] = w.amt[k]
        st.fft_syncs += 1
    else:
        add_columns_tree(sigma, thr, w, sites, w.amt, n, tree)
        st.columns += n
    st.syncs += 1
    q = 0
    for k in range(nk):  # K keeps its active sites, in order
        j = w.klist[k]
        if active[j] == 0:
            w.kpos[j] = -1
            continue
        w.klist[q] = j
        w.kpos[j] = q
        w.kc[q, 0], w.kc[q, 1], w.kc[q, 2] = w.kc[k, 0], w.kc[k, 1], w.kc[k, 2]
        w.P[q] = w.P[k]
        q += 1
    st.nk = q
    return fft


# --------------------------------------------------------------------------- Python side
class LocalAvalanche:
    """The local exact avalanche on one lattice: its work bundle and the FFT hand-off.

    ``budget``: the strain ``b`` an active site may gain before its reservation is raised (a cost
    trade-off only: any b > 0 gives the same dynamics in law); ``kmax``: the most inactive sites K may hold (their
    frozen strains loosen the bound) before a sync inside an avalanche. Counters of the run so far are in :attr:`counts`."""

    COUNTS = ("events", "proposals", "activations", "deactivations", "epochs", "charges", "rounds", "syncs",
              "fft_syncs", "columns", "nodes", "leaf_tests", "charged")

    def __init__(self, op, tau_on: float, tau_off: float, rng: np.ndarray, fft_threshold: int, max_events: int,
                 loop=None, p_renew=(), budget: float = 0.5, kmax: int = 8):
        from threadpoolctl import threadpool_limits

        threadpool_limits(1, user_api="blas")  # small eigh calls: as the exact scheme
        self.op = op
        self.tau_on, self.tau_off = float(tau_on), float(tau_off)
        self.rng = rng
        self.fft_threshold = int(fft_threshold)
        self.max_events = int(max_events)
        if loop is None:
            from .codegen import specialize
            from .laws import kept

            loop = specialize("epframework.engine.schemes.local_template", {"renew": kept(), "initial": kept()})
        self.loop = loop
        self.p_renew = np.asarray(p_renew, dtype=np.float64)
        self.budget = float(budget)
        self.kmax = int(kmax)
        self.w = make_work(op)
        self.counts = dict.fromkeys(self.COUNTS, 0)

    def run(self, sigma, thr, active, eps, trigger: int, thr_arr=None):
        """Relax the avalanche started by activating ``trigger`` (at once) to its end; arguments and return
        value as :meth:`epframework.engine.exact.ExactAvalanche.run`."""
        if thr_arr is None:
            thr_arr = thr if np.ndim(thr) else np.full(1, thr, dtype=sigma.dtype)
        w = self.w
        w.st[0] = 0
        w.alist[0] = trigger
        active[trigger] = 1
        w.touched[0] = trigger
        w.tflag[trigger] = 1
        entry = 0
        while True:
            status = self.loop.avalanche(sigma, thr, thr_arr, active, eps, w, self.tau_on, self.tau_off, self.budget,
                                         self.kmax, self.p_renew, self.rng, self.fft_threshold, self.max_events,
                                         entry)
            if status != NEED_FFT:
                break
            self.op.apply_fft(sigma, w.deps)
            w.deps[:] = 0.0
            if w.st[0]["final"]:
                status = DONE
                break
            entry = 1
        st = w.st[0]
        nt = int(st["nt"])
        w.tflag[w.touched[:nt]] = 0
        for name in self.COUNTS:
            self.counts[name] += int(st[name])
        return status, float(st["size"]), int(st["events"]), float(st["t"]), nt


class LocalScheme(ExactScheme):
    """The local exact scheme of the time-stepped family (``numerics.scheme: local``): the exact
    scheme's dynamics (the dt → 0 limit of :class:`~epframework.engine.EulerScheme`, the same laws) with
    a candidate list from a tree of boxes instead of a sweep of the lattice per event (how and why:
    docs/architecture.md, The local scheme). Quasistatic avalanches only (time-driven drivers run
    ``exact``). Event: as :class:`ExactScheme`'s."""

    name = "local"
    template = "epframework.engine.schemes.local_template"

    def setup(self, rule, ctx):
        """Build the avalanche's work bundle for the rule's law and add the ``active`` state array."""
        tau_on, tau_off = self.rates(rule.plugin_name(), rule.pieces)
        self.fft_threshold = resolve_fft_threshold(ctx, rule.op)
        self.max_steps = ctx.numerics.max_steps
        st = ctx.state  # the strain budget scales with the stress, as the exact scheme's
        scale = max([1.0] + [float(np.max(np.abs(a), where=np.isfinite(a), initial=0.0))
                             for a in (st["threshold"], st["sigma"])])
        self.av = LocalAvalanche(rule.op, tau_on, tau_off, rule.rng, self.fft_threshold, self.max_steps,
                                 loop=rule.loop, p_renew=rule.params["renew"], budget=0.5 * scale)
        ctx.state.add("active", np.zeros(ctx.n_sites, dtype=np.uint8))
