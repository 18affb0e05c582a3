"""The local exact scheme: the exact continuous-time Picard avalanche with work per event that does not grow with N.

Same dynamics as :mod:`epframework.engine.exact` (onset at rate 1/τon above threshold, ``ε̇ = Σ`` on
active sites solved exactly on the active block's spectrum, offset at rate 1/τoff, the law's renewal at
each deactivation), with three changes of bookkeeping (the argument is in docs/architecture.md, section
"The local scheme"):

- the stale stress σ and the pending strains ``P_k`` of the set K (sites active at some time in the
  avalanche) are kept for the whole avalanche; σ and ε are brought up to date once, at its end (|K|
  kernel columns, or one FFT); inside it only the strains of K's inactive sites are moved into σ and
  ε, when there are more than ``kmax`` of them (a sync; the active sites keep theirs);
- the candidate list is built from a *tree bound* instead of a Cauchy–Schwarz bound that needs
  ``Σ_{k∈K} G_ik²`` at every site: a pyramid of boxes holds, per box, the minimum over its sites of the
  gap ``Σth_i − σ_i`` (stale σ), and per level ℓ a table ``T_ℓ[Δ]`` holds the largest ``|G(r)|`` over the
  offsets ``r ≠ 0`` between a site of one box and a site of a box Δ boxes away. A box can hold no
  candidate when its minimum gap is at least ``Σ_k P̄_k T_ℓ[Δ_k]`` (``P̄_k`` bounds ``|P_k|`` until the
  candidate list's horizon); only boxes that fail the test are opened, and sites are tested exactly
  against ``Σ_k |G_ik| P̄_k`` at the bottom;
- the candidate list is valid up to a horizon at which every active site's strain since the listing
  may have grown by ``b`` (``P̄_k = |P_k| + b`` for the active sites); it is rebuilt when a site
  activates, when that strain budget is used up and after a renewal's kick.

The loop is :mod:`epframework.engine.schemes.local_template`, specialized per renewal by
:mod:`epframework.engine.codegen`. Its work arrays travel as one :data:`LocalWork` bundle (named
fields); the loop's scalars and counters are the fields of the one-record array ``st``
(:data:`STATE_DTYPE`). Every work array is at rest between avalanches, so none is part of a checkpoint, but for
the pending far field's.

The bundle also holds a pending far list F (:mod:`epframework.engine.farfield`; docs/architecture.md, "Deferring
the far field across avalanches"), switched on by ``numerics.far_patch``: with ``far.defer`` on a sync adds near
columns and defers the rest to F, whose box-wise bound the tree's leaves hold; the level-1 boxes where the far field
may decide a test are *watched* (their σ made exact, :func:`watch`), and F, its bound and the watched boxes outlive
the avalanche (state arrays of :class:`LocalScheme`). With F empty the loop is the one described above, to the bit.
"""
from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

from .avalanche import ExactScheme
from .exact import _coords, _g_at, _stress_now
from .farfield import (
    _pop,
    _push,
    add_far,
    add_near_column,
    far_bound,
    far_kernel,
    far_spectrum,
    far_sum,
    patch_radii,
)
from .propagator import _row_add, _row_add4, cuts4, is_uniform, threshold_at
from .scheme import compared_threshold, resolve_fft_threshold, run_with_fft

DONE, NEED_FFT, TOO_MANY_EVENTS = 0, 1, 2
_SLACK = 1e-6  # relative margin of the bound (covers the round-off of its float64 sums)

#: the work bundle of the loop (arrays only; sizes: n sites unless said)
LocalWork = namedtuple("LocalWork", [
    "g64",      # float64 kernel, padded to 3-d: exact stresses, block spectra, the leaves' test
    "greal3",   # the kernel in the run dtype: the column adds to σ
    "lvl",      # int64 (levels, 8): per level n0, n1, n2 (boxes per axis), s0, s1, s2 (log2 box side), offset
    "tree",     # float64: per box of levels ≥ 1 the minimum gap Σth − σ over its sites (stale σ)
    "tab",      # float64: per level ≥ 1 the table T_ℓ[Δ] (same layout as the boxes)
    "stack",    # int64 (depth × 8 + top boxes, 4): the descent's stack (level, box coordinates)
    "alist", "sa",            # active sites and their stresses now
    "klist", "kpos", "kc",    # K, the position of a site in K (or −1), K's coordinates (nk × 3)
    "P", "pbar",              # pending strain of K's sites, and its bound until the horizon
    "cand", "cpos",           # candidate list, position of a site in it (or −1)
    "touched", "tflag",       # sites active at some time in the avalanche
    "amt", "deps",            # amounts added at a sync (run dtype); deps: the FFT hand-off (run dtype)
    "st",                     # one record of STATE_DTYPE
    "fsites", "famps",        # the pending far list F (sites, amounts; docs/architecture.md, deferring the far field)
    "radii",                  # int64 (3): the near patch's half-widths per axis (engine/farfield.py)
    "far",                    # one record of FAR_DTYPE (kept across avalanches, unlike st)
    "wadd",                   # float64 (n): the far field folded into σ at a watched site (0 elsewhere)
    "wflag", "wlist",         # per level-1 box: 1 if watched (its sites' σ hold F's far field); the watched boxes
    "ftree",                  # float64: per box of levels ≥ far.lc a bound on |far sum| over its sites (lvl[:, 7])
    "ftab",                   # float64: T^far at level far.lc (the table T_ℓ of |G^far|)
])

STATE_DTYPE = np.dtype([
    ("m", np.int64), ("nk", np.int64), ("nc", np.int64), ("nt", np.int64), ("final", np.int64),
    ("events", np.int64), ("proposals", np.int64), ("activations", np.int64), ("deactivations", np.int64),
    ("relists", np.int64), ("budget_relists", np.int64), ("syncs", np.int64), ("fft_syncs", np.int64),
    ("columns", np.int64), ("nodes", np.int64), ("leaf_tests", np.int64), ("near_columns", np.int64),
    ("t", np.float64), ("size", np.float64), ("used", np.float64),
], align=True)

#: the pending far field, kept across avalanches: the count of F, whether syncs defer (0: full columns),
#: ``B_far = g_R Σ_F |a|`` (the uniform bound), ``g_R``, the level ``lc`` of the far bound's boxes, whether
#: the tree of gaps holds the current σ (for the driver's weakest site between avalanches), and the count of
#: watched level-1 boxes
FAR_DTYPE = np.dtype([("nf", np.int64), ("defer", np.int64), ("bfar", np.float64), ("gfar", np.float64),
                      ("lc", np.int64), ("tree_ok", np.int64), ("nw", np.int64)], align=True)
FAR_CAPACITY = 4096  # the most sources F holds (unless the deferral is switched on with another capacity)
PATCH_RADIUS = 32  # the near patch's half-width per axis (at most (L_a − 1) // 2)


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
    radii = patch_radii(shape3, PATCH_RADIUS)
    far = np.zeros(1, FAR_DTYPE)  # g_R is computed when the deferral is switched on (an O(N) pass not every run needs)
    return LocalWork(
        g64=g64, greal3=op.greal3, lvl=lvl, tree=np.zeros(nb, np.float64), tab=bound_tables(g64, lvl),
        stack=np.zeros((8 * (lvl.shape[0] + 1) + int(np.prod(lvl[-1, :3])), 4), np.int64),
        alist=np.zeros(n, np.int64), sa=np.zeros(n, np.float64), klist=np.zeros(n, np.int64),
        kpos=np.full(n, -1, np.int64), kc=np.zeros((n, 3), np.int64), P=np.zeros(n, np.float64),
        pbar=np.zeros(n, np.float64), cand=np.zeros(n, np.int64), cpos=np.full(n, -1, np.int64),
        touched=np.zeros(n, np.int64), tflag=np.zeros(n, np.uint8), amt=np.zeros(n, rdt), deps=np.zeros(n, rdt),
        st=np.zeros(1, STATE_DTYPE), fsites=np.zeros(FAR_CAPACITY, np.int64), famps=np.zeros(FAR_CAPACITY, np.float64),
        radii=radii, far=far, wadd=np.zeros(0, np.float64), wflag=np.zeros(0, np.int64), wlist=np.zeros(0, np.int64),
        ftree=np.zeros(0, np.float64), ftab=np.zeros(0, np.float64))


# --------------------------------------------------------------------------- compiled pieces
@njit(inline="always", cache=True)
def _gap(thr, sigma, i):
    """``Σth_i − σ_i`` in float64 (``i`` unsigned)."""
    return float(threshold_at(thr, i)) - float(sigma[i])


@njit(cache=True)
def _leaf_boxes(sigma, thr, w):
    """Every level-1 box's minimum gap, written once per box (no clearing pass, no scratch row): a box
    has sides 1 or 2 per axis, so it spans up to four rows of the last axis; a side of 1 repeats the row
    (a minimum is unchanged by a value taken twice), and along the last axis the loop is split so that
    both forms run over contiguous or stride-2 loads (unsigned indices, selects: vectorized)."""
    lvl, tree = w.lvl, w.tree
    _, L1, L2 = w.g64.shape
    n0, n1, n2, s0, s1, s2, off = lvl[1, 0], lvl[1, 1], lvl[1, 2], lvl[1, 3], lvl[1, 4], lvl[1, 5], lvl[1, 6]
    for b0 in range(n0):
        for b1 in range(n1):
            r0 = np.uint64(((b0 << s0) * L1 + (b1 << s1)) * L2)
            r1 = r0 + np.uint64(s1 * L2)  # the box's second row along axis 1 (its first again when s1 = 0)
            r2 = r0 + np.uint64(s0 * L1 * L2)  # along axis 0
            r3 = r2 + np.uint64(s1 * L2)
            rb = np.uint64(off + (b0 * n1 + b1) * n2)
            if s2:
                for b2 in range(n2):
                    i = np.uint64(2 * b2)
                    j = i + np.uint64(1)
                    a = _gap(thr, sigma, r0 + i)
                    c = _gap(thr, sigma, r0 + j)
                    a = c if c < a else a
                    c = _gap(thr, sigma, r1 + i)
                    a = c if c < a else a
                    c = _gap(thr, sigma, r1 + j)
                    a = c if c < a else a
                    c = _gap(thr, sigma, r2 + i)
                    a = c if c < a else a
                    c = _gap(thr, sigma, r2 + j)
                    a = c if c < a else a
                    c = _gap(thr, sigma, r3 + i)
                    a = c if c < a else a
                    c = _gap(thr, sigma, r3 + j)
                    tree[rb + np.uint64(b2)] = c if c < a else a
            else:
                for b2 in range(n2):
                    i = np.uint64(b2)
                    a = _gap(thr, sigma, r0 + i)
                    c = _gap(thr, sigma, r1 + i)
                    a = c if c < a else a
                    c = _gap(thr, sigma, r2 + i)
                    a = c if c < a else a
                    c = _gap(thr, sigma, r3 + i)
                    tree[rb + np.uint64(b2)] = c if c < a else a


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
    more sites is a lower bound of the minimum over the sites outside K, which is all the test needs); with F
    pending, less the far bound where a level-1 box is not watched (:func:`far_leaves`)."""
    _leaf_boxes(sigma, thr, w)
    if w.far[0].nf:  # the pending far field: its box bound off the unwatched boxes (docs/architecture.md)
        far_leaves(w)
    _upper_levels(w)


@njit(cache=True)
def group_sources(w, nk):
    """Per level ℓ ≥ 1 the distinct boxes holding a source of K and the sum of their ``P̄``: ``(gb, gp,
    ng)`` with ``gb[ℓ, g]`` the box coordinates of group g, ``gp[ℓ, g]`` its ``Σ P̄``, ``ng[ℓ]`` the count.
    The box bound is linear in P̄ with one table entry per source box, so a group gives the same bound
    as its sources, in one term."""
    lvl = w.lvl
    nl = lvl.shape[0]
    gb = np.empty((nl, nk, 3), np.int64)
    gp = np.zeros((nl, nk), np.float64)
    ng = np.zeros(nl, np.int64)
    for ell in range(1, nl):
        s0, s1, s2 = lvl[ell, 3], lvl[ell, 4], lvl[ell, 5]
        for k in range(nk):
            c0, c1, c2 = w.kc[k, 0] >> s0, w.kc[k, 1] >> s1, w.kc[k, 2] >> s2
            g = 0
            while g < ng[ell] and not (gb[ell, g, 0] == c0 and gb[ell, g, 1] == c1 and gb[ell, g, 2] == c2):
                g += 1
            if g == ng[ell]:
                gb[ell, g, 0], gb[ell, g, 1], gb[ell, g, 2] = c0, c1, c2
                ng[ell] += 1
            gp[ell, g] += w.pbar[k]
    return gb, gp, ng


@njit(inline="always", cache=True)
def box_bound(lvl, tab, ell, b0, b1, b2, gb, gp, ng):
    """``Σ_{k∈K} P̄_k T_ℓ[box − box_ℓ(k)]`` for the box ``(b0, b1, b2)`` of level ``ell``, over the
    source groups of :func:`group_sources`, with the slack."""
    n0, n1, n2, off = lvl[ell, 0], lvl[ell, 1], lvl[ell, 2], lvl[ell, 6]
    s = 0.0
    for g in range(ng[ell]):
        d0 = b0 - gb[ell, g, 0]
        if d0 < 0:
            d0 += n0
        d1 = b1 - gb[ell, g, 1]
        if d1 < 0:
            d1 += n1
        d2 = b2 - gb[ell, g, 2]
        if d2 < 0:
            d2 += n2
        s += gp[ell, g] * tab[off + (d0 * n1 + d1) * n2 + d2]
    return s * (1.0 + _SLACK)


@njit(inline="always", cache=True)
def site_bound(g64, kc, pbar, i0, i1, i2, nk, skip):
    """``Σ_{k∈K, k≠skip} |G_ik| P̄_k`` (``skip``: a position in K, or −1), with the slack."""
    s = 0.0
    for k in range(nk):
        if k != skip:
            s += abs(_g_at(g64, i0, i1, i2, kc[k, 0], kc[k, 1], kc[k, 2])) * pbar[k]
    return s * (1.0 + _SLACK)


@njit(cache=True)
def box_far_sums(lvl, g3, radii, fsites, famps, b0, b1, b2, k0, k1, acc):
    """``acc[t] = Σ_{k0 ≤ k < k1} G^far(i_t − f_k) a_k`` for the sites ``i_t`` of the level-1 box ``(b0, b1, b2)`` (in
    site order; up to 8), each summed in F's order as :func:`~epframework.engine.farfield.far_sum_from`: per source
    one offset to the box's first site, then the box's few sites from it (no division or modulo per term), so the
    kernel is read at neighbouring offsets. Arrays, not the bundle, as arguments: a call that takes the bundle
    counts a reference to each of its arrays (about 2 µs a call)."""
    L0, L1, L2 = g3.shape
    R0, R1, R2 = radii[0], radii[1], radii[2]
    s0, s1, s2 = lvl[1, 3], lvl[1, 4], lvl[1, 5]
    e0, e1, e2 = 1 << s0, 1 << s1, 1 << s2
    c0, c1, c2 = b0 << s0, b1 << s1, b2 << s2
    nt = e0 * e1 * e2
    for t in range(nt):
        acc[t] = 0.0
    for k in range(k0, k1):
        f0, f1, f2 = _coords(fsites[k], L1, L2)
        a = famps[k]
        t = 0
        for o0 in range(e0):
            d0 = c0 + o0 - f0
            d0 = d0 + L0 if d0 < 0 else d0
            n0 = min(d0, L0 - d0) <= R0
            for o1 in range(e1):
                d1 = c1 + o1 - f1
                d1 = d1 + L1 if d1 < 0 else d1
                n1 = n0 and min(d1, L1 - d1) <= R1
                for o2 in range(e2):
                    d2 = c2 + o2 - f2
                    d2 = d2 + L2 if d2 < 0 else d2
                    if not (n1 and min(d2, L2 - d2) <= R2):
                        acc[t] += g3[d0, d1, d2] * a
                    t += 1
    return nt


@njit(cache=True)
def box_far_bound(lvl, wflag, ftree, lc, b0, b1, b2):
    """The far bound (with the slack) of the level-1 box ``(b0, b1, b2)``: its level-``lc`` box's entry, 0 if the
    box is watched (its σ holds the far field)."""
    if wflag[(b0 * lvl[1, 1] + b1) * lvl[1, 2] + b2]:
        return 0.0
    c0, c1, c2 = b0 >> (lvl[lc, 3] - lvl[1, 3]), b1 >> (lvl[lc, 4] - lvl[1, 4]), b2 >> (lvl[lc, 5] - lvl[1, 5])
    return ftree[lvl[lc, 7] + (c0 * lvl[lc, 1] + c1) * lvl[lc, 2] + c2] * (1.0 + _SLACK)


@njit(cache=True)
def watch(sigma, i, w):
    """Make site ``i``'s stress exact: if F is not empty and the level-1 box of ``i`` is not watched yet, add F's far
    field to σ at each site of the box (``far_sum``, in the run dtype; the amount added kept in ``wadd``) and watch
    the box: from then on each source that joins F adds its far field there too (:func:`flush`), so σ is the stress
    at those sites until F is settled. The tree keeps the box's old value, still a lower bound of its sites' gaps
    (the box bound ``FB`` was subtracted from it); the next build gives the exact one."""
    far = w.far[0]
    nf = far.nf
    if nf == 0:
        return
    lvl = w.lvl
    _, L1, L2 = w.g64.shape
    i0, i1, i2 = _coords(i, L1, L2)
    s0, s1, s2 = lvl[1, 3], lvl[1, 4], lvl[1, 5]
    b0, b1, b2 = i0 >> s0, i1 >> s1, i2 >> s2
    b = (b0 * lvl[1, 1] + b1) * lvl[1, 2] + b2
    if w.wflag[b] or box_far_bound(lvl, w.wflag, w.ftree, far.lc, b0, b1, b2) == 0.0:  # watched, or no far field
        return
    w.wflag[b] = 1
    w.wlist[far.nw] = b
    far.nw += 1
    acc = np.empty(8, np.float64)
    box_far_sums(lvl, w.g64, w.radii, w.fsites, w.famps, b0, b1, b2, 0, nf, acc)
    _fold(sigma, w.wadd, lvl, b0, b1, b2, acc, L1, L2)  # wadd is 0 at a box not watched


@njit(cache=True)
def _fold(sigma, wadd, lvl, b0, b1, b2, acc, L1, L2):
    """``σ += acc`` (in the run dtype) at the sites of the level-1 box ``(b0, b1, b2)``, in site order; ``wadd`` keeps
    what was added."""
    s0, s1, s2 = lvl[1, 3], lvl[1, 4], lvl[1, 5]
    t = 0
    for j0 in range(b0 << s0, (b0 + 1) << s0):
        for j1 in range(b1 << s1, (b1 + 1) << s1):
            for j2 in range(b2 << s2, (b2 + 1) << s2):
                k = (j0 * L1 + j1) * L2 + j2
                a = sigma.dtype.type(acc[t])
                sigma[k] += a
                wadd[k] += float(a)
                t += 1


@njit(cache=True)
def watched_add(sigma, w, k0, k1):
    """F's sources ``k0 ≤ k < k1`` (just added) into σ at every watched site: their far field, run dtype, also
    added to ``wadd``."""
    lvl = w.lvl
    _, L1, L2 = w.g64.shape
    n1, n2 = lvl[1, 1], lvl[1, 2]
    acc = np.empty(8, np.float64)
    g3, radii, fs, fa, wlist, wadd = w.g64, w.radii, w.fsites, w.famps, w.wlist, w.wadd
    for q in range(w.far[0].nw):
        b = wlist[q]
        b0, r = b // (n1 * n2), b % (n1 * n2)
        b1, b2 = r // n2, r % n2
        box_far_sums(lvl, g3, radii, fs, fa, b0, b1, b2, k0, k1, acc)
        _fold(sigma, wadd, lvl, b0, b1, b2, acc, L1, L2)


@njit(cache=True)
def unwatch(sigma, thr, w):
    """Stop watching the boxes that no longer need it: a box whose least gap is above twice its far bound would
    not be opened for the far field's sake (its bound in the tree, the gap less the far bound, stays positive),
    so its sites give back the far field they hold (σ −= wadd) and the box leaves the watched list; the others
    stay, in order. Called at the end of an avalanche: the boxes the listings watched near its sources are
    mostly of this kind, and every watched site costs a far sum for each source that joins F."""
    lvl, ftree = w.lvl, w.ftree
    far = w.far[0]
    lc = far.lc
    _, L1, L2 = w.g64.shape
    s0, s1, s2, n1, n2 = lvl[1, 3], lvl[1, 4], lvl[1, 5], lvl[1, 1], lvl[1, 2]
    f0, f1, f2 = lvl[lc, 3] - s0, lvl[lc, 4] - s1, lvl[lc, 5] - s2
    m1, m2, oc = lvl[lc, 1], lvl[lc, 2], lvl[lc, 7]
    q = 0
    for p in range(far.nw):
        b = w.wlist[p]
        b0, r = b // (n1 * n2), b % (n1 * n2)
        b1, b2 = r // n2, r % n2
        fb = ftree[oc + ((b0 >> f0) * m1 + (b1 >> f1)) * m2 + (b2 >> f2)]
        m = np.inf
        for j0 in range(b0 << s0, (b0 + 1) << s0):
            for j1 in range(b1 << s1, (b1 + 1) << s1):
                for j2 in range(b2 << s2, (b2 + 1) << s2):
                    k = (j0 * L1 + j1) * L2 + j2
                    x = np.float64(threshold_at(thr, k)) - np.float64(sigma[k])
                    m = x if x < m else m
        if m > 2.0 * fb:
            for j0 in range(b0 << s0, (b0 + 1) << s0):
                for j1 in range(b1 << s1, (b1 + 1) << s1):
                    for j2 in range(b2 << s2, (b2 + 1) << s2):
                        k = (j0 * L1 + j1) * L2 + j2
                        sigma[k] -= sigma.dtype.type(w.wadd[k])
                        w.wadd[k] = 0.0
            w.wflag[b] = 0
        else:
            w.wlist[q] = b
            q += 1
    far.nw = q


@njit(cache=True)
def far_leaves(w):
    """Every level-1 box's minimum gap less the far bound of its level-``lc`` box, unless the box is watched (its σ
    exact): a lower bound of the gaps its sites have counting F (:func:`build_tree` with F pending)."""
    lvl, tree, ftree = w.lvl, w.tree, w.ftree
    lc = w.far[0].lc
    n0, n1, n2, off = lvl[1, 0], lvl[1, 1], lvl[1, 2], lvl[1, 6]
    f0, f1, f2 = lvl[lc, 3] - lvl[1, 3], lvl[lc, 4] - lvl[1, 4], lvl[lc, 5] - lvl[1, 5]
    m1, m2, oc = lvl[lc, 1], lvl[lc, 2], lvl[lc, 7]
    for b0 in range(n0):
        for b1 in range(n1):
            rb = (b0 * n1 + b1) * n2
            rc = oc + ((b0 >> f0) * m1 + (b1 >> f1)) * m2
            for b2 in range(n2):
                if w.wflag[rb + b2] == 0:
                    tree[off + rb + b2] -= ftree[rc + (b2 >> f2)] * (1.0 + _SLACK)


@njit(cache=True)
def far_add_bounds(w, k0, k1):
    """Add F's sources ``k0 ≤ k < k1`` to the far bound: at level ``lc``, ``ftree[ν] += Σ_k |a_k| T^far[ν −
    box(f_k)]`` (the sources grouped by box first: one pass over the level per distinct box), then every box
    above ``lc`` is the largest of its children. ``T^far`` is :func:`bound_tables` of ``|G^far|``: the largest
    ``|G^far(r)|`` over the offsets between a site of one box and a site of the other, so the entry of a box bounds
    the far sum at each of its sites (the triangle inequality over F)."""
    lvl, ftree, tab = w.lvl, w.ftree, w.ftab
    lc = w.far[0].lc
    n0, n1, n2, s0, s1, s2, o = lvl[lc, 0], lvl[lc, 1], lvl[lc, 2], lvl[lc, 3], lvl[lc, 4], lvl[lc, 5], lvl[lc, 7]
    _, L1, L2 = w.g64.shape
    nb = k1 - k0
    gb = np.empty((max(nb, 1), 3), np.int64)
    ga = np.zeros(max(nb, 1), np.float64)
    ng = 0
    for k in range(k0, k1):
        c0, c1, c2 = _coords(w.fsites[k], L1, L2)
        c0, c1, c2 = c0 >> s0, c1 >> s1, c2 >> s2
        g = 0
        while g < ng and not (gb[g, 0] == c0 and gb[g, 1] == c1 and gb[g, 2] == c2):
            g += 1
        if g == ng:
            gb[g, 0], gb[g, 1], gb[g, 2] = c0, c1, c2
            ng += 1
        ga[g] += abs(w.famps[k])
    for g in range(ng):
        a = ga[g]
        for b0 in range(n0):
            d0 = _wrap(b0 - gb[g, 0], n0)
            for b1 in range(n1):
                d1 = _wrap(b1 - gb[g, 1], n1)
                rb = o + (b0 * n1 + b1) * n2
                rt = (d0 * n1 + d1) * n2
                c2 = gb[g, 2]
                for b2 in range(n2):
                    ftree[rb + b2] += a * tab[rt + _wrap(b2 - c2, n2)]
    for ell in range(lc + 1, lvl.shape[0]):  # the levels above: the largest of the children
        m1, m2, oc = lvl[ell - 1, 1], lvl[ell - 1, 2], lvl[ell - 1, 7]
        f0, f1, f2 = lvl[ell, 3] - lvl[ell - 1, 3], lvl[ell, 4] - lvl[ell - 1, 4], lvl[ell, 5] - lvl[ell - 1, 5]
        for b0 in range(lvl[ell, 0]):
            for b1 in range(lvl[ell, 1]):
                for b2 in range(lvl[ell, 2]):
                    v = 0.0
                    for c0 in range(b0 << f0, (b0 << f0) + f0 + 1):
                        for c1 in range(b1 << f1, (b1 << f1) + f1 + 1):
                            for c2 in range(b2 << f2, (b2 << f2) + f2 + 1):
                                v = max(v, ftree[oc + (c0 * m1 + c1) * m2 + c2])
                    ftree[lvl[ell, 7] + (b0 * lvl[ell, 1] + b1) * lvl[ell, 2] + b2] = v


@njit(cache=True)
def k_candidate(j, sigma, thr, w, nk):
    """Whether the inactive K site ``j`` can pass its threshold before the horizon: its own pending strain
    moves it by exactly ``G_jj P_j`` (frozen while inactive), the other sources by at most their bound; the
    pending far field is added exactly."""
    k = w.kpos[j]
    if w.far[0].nf:  # the pending far field into σ_j, unless its box is watched already
        lvl = w.lvl
        b = ((w.kc[k, 0] >> lvl[1, 3]) * lvl[1, 1] + (w.kc[k, 1] >> lvl[1, 4])) * lvl[1, 2] + (w.kc[k, 2] >> lvl[1, 5])
        if w.wflag[b] == 0:
            watch(sigma, j, w)
    x = float(threshold_at(thr, j)) - float(sigma[j]) - w.g64[0, 0, 0] * w.P[k]
    return x < site_bound(w.g64, w.kc, w.pbar, w.kc[k, 0], w.kc[k, 1], w.kc[k, 2], nk, k)


@njit(cache=True)
def traverse(sigma, thr, g64, lvl, tree, tab, stack, kc, pbar, kpos, cand, cpos, nk, gb, gp, ng, w):
    """The descent of :func:`relist` (explicit arrays: the hot loop). With a pending far list F the tree's minima
    already hold the far bound (:func:`far_leaves`); in an opened level-1 box that is not watched a site is tested
    against its bound plus the box's far bound, and where that test fails the box is watched (:func:`watch`: its σ
    made exact) and the site tested exactly. Returns (candidates, boxes visited, sites tested)."""
    _, L1, L2 = g64.shape
    top = lvl.shape[0] - 1
    nf, lc = w.far[0].nf, w.far[0].lc
    wflag, ftree = w.wflag, w.ftree
    nst = 0
    for c0 in range(lvl[top, 0]):
        for c1 in range(lvl[top, 1]):
            for c2 in range(lvl[top, 2]):
                stack[nst, 0], stack[nst, 1], stack[nst, 2], stack[nst, 3] = top, c0, c1, c2
                nst += 1
    nc = 0
    nodes = 0
    tests = 0
    while nst > 0:  # boxes on the stack by their coordinates (no division)
        nst -= 1
        ell, b0, b1, b2 = stack[nst, 0], stack[nst, 1], stack[nst, 2], stack[nst, 3]
        nodes += 1
        if tree[lvl[ell, 6] + (b0 * lvl[ell, 1] + b1) * lvl[ell, 2] + b2] >= box_bound(lvl, tab, ell, b0, b1, b2, gb,
                                                                                      gp, ng):
            continue
        if ell == 1:  # test the box's sites outside K exactly
            s0, s1, s2 = lvl[1, 3], lvl[1, 4], lvl[1, 5]
            fb = box_far_bound(lvl, wflag, ftree, lc, b0, b1, b2) if nf else 0.0  # 0 once watched
            first = ((b0 << s0) * L1 + (b1 << s1)) * L2 + (b2 << s2)
            for i0 in range(b0 << s0, (b0 + 1) << s0):
                for i1 in range(b1 << s1, (b1 + 1) << s1):
                    for i2 in range(b2 << s2, (b2 + 1) << s2):
                        i = (i0 * L1 + i1) * L2 + i2
                        if kpos[i] >= 0:
                            continue
                        tests += 1
                        x = float(threshold_at(thr, i)) - float(sigma[i])
                        sb = site_bound(g64, kc, pbar, i0, i1, i2, nk, -1)
                        if fb > 0.0 and x < sb + fb:  # the far field may decide: make σ exact in the box
                            watch(sigma, first, w)
                            fb = 0.0
                            x = float(threshold_at(thr, i)) - float(sigma[i])
                        if x < sb:
                            cand[nc] = i
                            cpos[i] = nc
                            nc += 1
            continue
        f0, f1, f2 = lvl[ell, 3] - lvl[ell - 1, 3], lvl[ell, 4] - lvl[ell - 1, 4], lvl[ell, 5] - lvl[ell - 1, 5]
        for c0 in range(b0 << f0, (b0 << f0) + f0 + 1):
            for c1 in range(b1 << f1, (b1 << f1) + f1 + 1):
                for c2 in range(b2 << f2, (b2 << f2) + f2 + 1):
                    stack[nst, 0], stack[nst, 1], stack[nst, 2], stack[nst, 3] = ell - 1, c0, c1, c2
                    nst += 1
    return nc, nodes, tests


@njit(cache=True)
def relist(sigma, thr, active, w, b):
    """Rebuild the candidate list for the horizon of a strain budget ``b`` per active site: ``P̄_k =
    |P_k| + b`` (active k) or ``|P_k|`` (inactive k); the tree's boxes are opened where their minimum gap
    is below their bound; then K's inactive sites. Returns the count."""
    st = w.st[0]
    nk = st.nk
    for c in range(st.nc):
        w.cpos[w.cand[c]] = -1
    for k in range(nk):
        w.pbar[k] = abs(w.P[k]) + (b if active[w.klist[k]] else 0.0)
    gb, gp, ng = group_sources(w, nk)
    nc, nodes, tests = traverse(sigma, thr, w.g64, w.lvl, w.tree, w.tab, w.stack, w.kc, w.pbar, w.kpos, w.cand,
                                w.cpos, nk, gb, gp, ng, w)
    for k in range(nk):
        j = w.klist[k]
        if active[j] == 0 and k_candidate(j, sigma, thr, w, nk):
            w.cand[nc] = j
            w.cpos[j] = nc
            nc += 1
    st.nc = nc
    st.nodes += nodes
    st.leaf_tests += tests
    st.relists += 1
    st.used = 0.0
    return nc


@njit(cache=True)
def keep_unstable(sigma, thr, w):
    """With no site active nothing moves: keep only the candidates above threshold now (exactly)."""
    st = w.st[0]
    nc = 0
    de = np.zeros(0, np.float64)
    for c in range(st.nc):
        i = w.cand[c]
        w.cpos[i] = -1  # a candidate's σ is exact: its box was watched when it was listed, or no far field reaches it
        v = _stress_now(i, sigma, w.g64, w.kc, w.P, st.nk, w.alist, w.kpos, de, 0)
        if v > threshold_at(thr, i):
            w.cand[nc] = i
            w.cpos[i] = nc
            nc += 1
    st.nc = nc
    return nc


@njit(inline="always", cache=True)
def _wrap(d, L):
    """``d mod L`` for ``−L ≤ d < L``."""
    return d + L if d < 0 else d


@njit(cache=True)
def add_columns(sigma, w, sites, amt, n):
    """``sigma += Σ_{k<n} amt[k] G(· − sites[k])`` in one pass, row by row along the last axis; each row
    gets the columns in the order k = 0, 1, …, four at a time (:func:`_row_add4`: the same additions as
    one at a time). The tree is not rebuilt here: a separate :func:`build_tree` after the pass was
    measured faster than the tree's leaves computed in the same pass (docs/architecture.md)."""
    L0, L1, L2 = w.greal3.shape
    jc = np.empty((n, 3), np.int64)
    for k in range(n):
        jc[k, 0], jc[k, 1], jc[k, 2] = _coords(sites[k], L1, L2)
    n4 = n - n % 4
    cuts = np.empty((n4 // 4, 6), np.int64)
    offs = np.empty((n4 // 4, 5, 4), np.int64)
    for q in range(n4 // 4):
        cuts[q], offs[q] = cuts4(jc[4 * q: 4 * q + 4, 2], L2)
    g = w.greal3
    for i0 in range(L0):
        for i1 in range(L1):
            base = (i0 * L1 + i1) * L2
            for q in range(n4 // 4):
                k = 4 * q
                _row_add4(sigma, base, g[_wrap(i0 - jc[k, 0], L0), _wrap(i1 - jc[k, 1], L1)],
                          g[_wrap(i0 - jc[k + 1, 0], L0), _wrap(i1 - jc[k + 1, 1], L1)],
                          g[_wrap(i0 - jc[k + 2, 0], L0), _wrap(i1 - jc[k + 2, 1], L1)],
                          g[_wrap(i0 - jc[k + 3, 0], L0), _wrap(i1 - jc[k + 3, 1], L1)],
                          amt[k], amt[k + 1], amt[k + 2], amt[k + 3], cuts[q], offs[q])
            for k in range(n4, n):
                _row_add(sigma, base, g[_wrap(i0 - jc[k, 0], L0), _wrap(i1 - jc[k, 1], L1)], amt[k], jc[k, 2], L2)


@njit(cache=True)
def flush(sigma, thr, eps, active, w, fft_threshold, tree):
    """Move the inactive sites of K into σ and ε: their pending strains, as run-dtype amounts, go to ε
    and to σ (columns, then the tree rebuilt if ``tree``; or left in ``deps``, returning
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
    far = w.far[0]
    fft = n > fft_threshold
    if far.defer and far.nf + n <= w.fsites.size:  # near columns now, far columns to F (engine/farfield.py)
        k0 = far.nf
        for k in range(n):
            add_near_column(sigma, w.greal3, sites[k], w.amt[k], w.radii)
            w.fsites[far.nf] = sites[k]
            w.famps[far.nf] = w.amt[k]
            far.nf += 1
            far.bfar += far.gfar * abs(float(w.amt[k]))
        watched_add(sigma, w, k0, far.nf)
        far_add_bounds(w, k0, far.nf)
        if not tree:  # the avalanche's end: keep watching only the boxes the far field may open
            unwatch(sigma, thr, w)
        build_tree(sigma, thr, w)  # also at the avalanche's end: the driver's search reads it
        if not tree:
            far.tree_ok = 1
        st.near_columns += n
        fft = False
    elif fft:
        for k in range(n):
            w.deps[sites[k]] = w.amt[k]
        st.fft_syncs += 1
    else:
        add_columns(sigma, w, sites, w.amt, n)
        if tree:
            build_tree(sigma, thr, w)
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


@njit(cache=True)
def weakest_far(sigma, thr, w, tol):
    """``(k, x_k, sites evaluated)``: the site of least gap ``Σth_i − Σ_i`` counting the pending far field (the first
    index among equal gaps, as numpy's argmin of the gaps), best first over the tree of gaps (built from these
    ``sigma`` and ``thr``, the far bound off the unwatched boxes: :func:`far_leaves`) without a pass over the
    lattice: boxes come off a heap by their minimum less ``tol`` (an absolute margin for round-off), a level-1 box
    is watched (:func:`watch`: its σ made exact) and its sites evaluated, and the search stops when the least key
    left exceeds the best gap found; the heap holds each box at most once (one parent each)."""
    lvl, tree = w.lvl, w.tree
    _, L1, L2 = w.g64.shape
    nf = w.far[0].nf
    top = lvl.shape[0] - 1
    cap = 0
    for ell in range(1, top + 1):
        cap += lvl[ell, 0] * lvl[ell, 1] * lvl[ell, 2]
    keys = np.empty(cap, np.float64)
    boxes = np.empty((cap, 4), np.int64)
    n = 0
    for c0 in range(lvl[top, 0]):
        for c1 in range(lvl[top, 1]):
            for c2 in range(lvl[top, 2]):
                v = tree[lvl[top, 6] + (c0 * lvl[top, 1] + c1) * lvl[top, 2] + c2] - tol
                n = _push(keys, boxes, n, v, top, c0, c1, c2)
    best = np.inf
    kbest = -1
    evaluated = 0
    while n > 0:
        key = keys[0]
        ell, b0, b1, b2 = boxes[0, 0], boxes[0, 1], boxes[0, 2], boxes[0, 3]
        if key > best:
            break
        n = _pop(keys, boxes, n)
        if ell == 1:
            s0, s1, s2 = lvl[1, 3], lvl[1, 4], lvl[1, 5]
            if nf:
                watch(sigma, ((b0 << s0) * L1 + (b1 << s1)) * L2 + (b2 << s2), w)
            for i0 in range(b0 << s0, (b0 + 1) << s0):
                for i1 in range(b1 << s1, (b1 + 1) << s1):
                    for i2 in range(b2 << s2, (b2 + 1) << s2):
                        i = (i0 * L1 + i1) * L2 + i2
                        evaluated += 1
                        x = np.float64(threshold_at(thr, i)) - np.float64(sigma[i])  # float64 (float() keeps float32)
                        if x < best or (x == best and i < kbest) or kbest < 0:
                            best = x
                            kbest = i
            continue
        f0, f1, f2 = lvl[ell, 3] - lvl[ell - 1, 3], lvl[ell, 4] - lvl[ell - 1, 4], lvl[ell, 5] - lvl[ell - 1, 5]
        e = ell - 1
        for c0 in range(b0 << f0, (b0 << f0) + f0 + 1):
            for c1 in range(b1 << f1, (b1 << f1) + f1 + 1):
                for c2 in range(b2 << f2, (b2 << f2) + f2 + 1):
                    v = tree[lvl[e, 6] + (c0 * lvl[e, 1] + c1) * lvl[e, 2] + c2] - tol
                    n = _push(keys, boxes, n, v, e, c0, c1, c2)
    return kbest, best, evaluated


def far_level(lvl: np.ndarray, radii: np.ndarray) -> int:
    """The level of the far bound's boxes: sides of about half the patch (``2^ℓ ≤ max(R_a)/2``, at least level 1,
    at most the top): boxes next to a source's get no far bound at all (their offsets lie in the patch), and a
    source costs one pass over ``N / 2^{dℓ}`` boxes when it joins F."""
    r = int(max(radii.max(), 1))
    return int(min(max(1, r.bit_length() - 2), lvl.shape[0] - 1))


def watched_sites(w: LocalWork) -> np.ndarray:
    """The sites of the watched level-1 boxes of the bundle ``w`` (their σ holds F's far field), box by box in the
    order they were watched."""
    nw = int(w.far[0]["nw"])
    if not nw:
        return np.zeros(0, np.int64)
    side = 1 << w.lvl[1, 3:6]
    b = np.unravel_index(w.wlist[:nw], tuple(int(x) for x in w.lvl[1, :3]))
    off = np.indices(tuple(int(x) for x in side)).reshape(3, -1)
    c = [(b[a][:, None] * side[a] + off[a][None, :]).ravel() for a in range(3)]
    return np.ravel_multi_index(c, w.g64.shape)


def deferring_work(w: LocalWork, radius: int, capacity: int) -> tuple[LocalWork, float]:
    """The bundle ``w`` made ready to defer far columns: the patch of half-width ``radius``, ``g_R``, F of
    ``capacity`` sources, the per-site cache of far sums, the far bound's boxes (level :func:`far_level` and above,
    their offsets in ``lvl[:, 7]``) and table; F empty. Returns it and ``Σ_r G^far(r)`` (the pending far field's
    sum over the lattice per unit of deferred strain: the mean stress's correction)."""
    w.radii[:] = patch_radii(w.g64.shape, radius)
    far = w.far[0]
    far["gfar"] = far_bound(w.g64, w.radii)
    lc = far_level(w.lvl, w.radii)
    far["lc"] = lc
    off = 0
    for ell in range(w.lvl.shape[0]):
        w.lvl[ell, 7] = off if ell >= lc else -1
        off += int(np.prod(w.lvl[ell, :3])) if ell >= lc else 0
    gfar3 = far_kernel(w.g64, w.radii)
    tabs = bound_tables(gfar3, w.lvl)
    start = int(w.lvl[lc, 6])
    n = w.kpos.size
    w = w._replace(fsites=np.zeros(int(capacity), np.int64), famps=np.zeros(int(capacity), np.float64),
                   wadd=np.zeros(n, np.float64), wflag=np.zeros(int(np.prod(w.lvl[1, :3])), np.int64),
                   wlist=np.zeros(int(np.prod(w.lvl[1, :3])), np.int64), ftree=np.zeros(off, np.float64),
                   ftab=np.ascontiguousarray(tabs[start: start + int(np.prod(w.lvl[lc, :3]))]))
    w.far[0]["nf"] = 0
    w.far[0]["bfar"] = 0.0
    w.far[0]["nw"] = 0
    return w, float(gfar3.sum())


# --------------------------------------------------------------------------- Python side
class LocalAvalanche:
    """The local exact avalanche on one lattice: its work bundle and the FFT hand-off.

    ``budget``: the strain ``b`` an active site may gain before the candidate list is rebuilt (a cost
    trade-off only: any b > 0 gives the same dynamics in law); ``kmax``: the most inactive sites K may hold (their
    frozen strains loosen the bound) before a sync inside an avalanche. Counters of the run so far are in :attr:`counts`."""

    COUNTS = ("events", "proposals", "activations", "deactivations", "relists", "budget_relists", "syncs",
              "fft_syncs", "columns", "nodes", "leaf_tests", "near_columns")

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
        loop = self.loop.avalanche

        def call(entry):
            return loop(sigma, thr, thr_arr, active, eps, w, self.tau_on, self.tau_off, self.budget, self.kmax,
                        self.p_renew, self.rng, self.fft_threshold, self.max_events, entry)

        # the sites a sync leaves in deps are K's inactive ones, all touched by the avalanche
        w.far[0]["tree_ok"] = 0
        status = run_with_fft(call, self.op, sigma, w.deps, lambda: w.touched[: w.st[0]["nt"]])
        st = w.st[0]
        nt = int(st["nt"])
        w.tflag[w.touched[:nt]] = 0
        for name in self.COUNTS:
            self.counts[name] += int(st[name])
        return status, float(st["size"]), int(st["events"]), float(st["t"]), nt

    # ------------------------------------------------------------------ the pending far field
    def defer_far_field(self, on: bool = True, radius: int = PATCH_RADIUS, capacity: int = FAR_CAPACITY) -> None:
        """Have syncs add near columns (patch half-width ``radius``) to σ and put the far columns in F, of at most
        ``capacity`` sources (docs/architecture.md, "Deferring the far field across avalanches"). While F is not
        empty σ is *not* the stress: the stress of site i is ``σ_i`` plus its far sum (0 at watched sites) until
        :meth:`flush_far`."""
        w = self.w
        far = w.far[0]
        if not on:
            if far["nf"]:
                raise RuntimeError("flush the pending far field (flush_far) before turning the deferral off")
            far["defer"] = 0
            return
        self.w, self.far_mean = deferring_work(w, radius, capacity)
        w = self.w
        far = w.far[0]
        self._far_q: np.ndarray | None = None
        self.counts.setdefault("far_flushes", 0)  # settles by FFT (in /numerics of a deferring run from its start)
        far["nf"] = 0
        far["bfar"] = 0.0
        far["tree_ok"] = 0
        far["defer"] = 1

    def far_pending(self) -> tuple[int, float]:
        """``(|F|, B_far)``: the sources pending and the uniform bound on their far field at any site."""
        far = self.w.far[0]
        return int(far["nf"]), float(far["bfar"])

    def flush_far(self, sigma: np.ndarray) -> None:
        """``σ += G^far ∗ F`` by one FFT (float64, scipy; the far kernel's spectrum made once), F emptied."""
        w = self.w
        far = w.far[0]
        nf = int(far["nf"])
        if nf:
            spectrum = getattr(self, "_far_q", None)
            if spectrum is None:
                spectrum = self._far_q = far_spectrum(w.g64, w.radii, self.op.shape)
            sites = self.watched_sites()
            sigma[sites] -= w.wadd[sites].astype(sigma.dtype)  # the far field the watched sites hold already
            add_far(sigma, spectrum, self.op.shape, w.fsites[:nf], w.famps[:nf])
            self.counts["far_flushes"] += 1
            w.wadd[sites] = 0.0
            w.wflag[w.wlist[: int(far["nw"])]] = 0
            far["nw"] = 0
            w.ftree[:] = 0.0
            far["tree_ok"] = 0
        far["nf"] = 0
        far["bfar"] = 0.0

    def watched_sites(self) -> np.ndarray:
        """The sites whose σ holds F's far field (:func:`watched_sites`)."""
        return watched_sites(self.w)

    def pending_far(self, sigma: np.ndarray | None = None) -> np.ndarray:
        """The far field of F not yet in σ, at every site (0 at the watched ones; float64; O(N |F|): for tests)."""
        w = self.w
        nf = int(w.far[0]["nf"])
        out = np.array([far_sum(i, w.g64, w.fsites, w.famps, nf, w.radii) for i in range(self.op.n)]) if nf else \
            np.zeros(self.op.n)
        out[self.watched_sites()] = 0.0
        return out

    def weakest(self, sigma: np.ndarray, thr, tol: float) -> tuple[int, float]:
        """The site of least gap counting the pending far field, and that gap (:func:`weakest_far`, which watches the
        boxes it reaches); the tree of gaps is built first if σ changed since it was (a load, a flush, a resume)."""
        w = self.w
        if not w.far[0]["tree_ok"]:
            build_tree(sigma, thr, w)
            w.far[0]["tree_ok"] = 1
        k, x, _ = weakest_far(sigma, thr, w, tol)
        return int(k), float(x)

class LocalScheme(ExactScheme):
    """The local exact scheme of the time-stepped family (``numerics.scheme: local``): the exact
    scheme's dynamics (the dt → 0 limit of :class:`~epframework.engine.EulerScheme`, the same laws) with
    a candidate list from a tree of boxes instead of a sweep of the lattice per event (how and why:
    docs/architecture.md, The local scheme). Quasistatic avalanches only (time-driven drivers run
    ``exact``). Event: as :class:`ExactScheme`'s.

    With ``numerics.far_patch`` R > 0 the far field is deferred across avalanches (docs/architecture.md,
    "Deferring the far field across avalanches"): F, its box-wise bound and the watched boxes are state arrays
    (``far_sites``, ``far_strains``, ``far_bounds``, ``far_watch``, ``far_watched``, ``far_added``, ``far_pending`` =
    [|F|, B_far, watched boxes]), so a checkpoint holds them and a resumed run is bit-identical; the rule asks the scheme for the weakest site (:meth:`weakest`), the mean stress's
    correction (:meth:`pending_mean`) and, before anything reads every stress, to settle (:meth:`settle`: one
    FFT); F is also settled once it holds ``numerics.far_sources`` sources."""

    name = "local"
    template = "epframework.engine.schemes.local_template"
    deferring = False
    far_limit = 0

    def setup(self, rule, ctx):
        """Build the avalanche's work bundle for the rule's law and add the ``active`` state array (and, with
        ``numerics.far_patch``, the pending far field's)."""
        tau_on, tau_off = self.rates(rule.plugin_name(), rule.pieces)
        self.fft_threshold = resolve_fft_threshold(ctx, rule.op)
        self.max_steps = ctx.numerics.max_steps
        st = ctx.state  # the strain budget scales with the stress, as the exact scheme's
        scale = max([1.0] + [float(np.max(np.abs(a), where=np.isfinite(a), initial=0.0))
                             for a in (st["threshold"], st["sigma"])])
        self.scale = scale
        self.av = LocalAvalanche(rule.op, tau_on, tau_off, rule.rng, self.fft_threshold, self.max_steps,
                                 loop=rule.loop, p_renew=rule.params["renew"], budget=0.5 * scale)
        ctx.state.add("active", np.zeros(ctx.n_sites, dtype=np.uint8))
        radius = int(getattr(ctx.numerics, "far_patch", 0) or 0)
        if radius:
            self.far_limit = min(int(ctx.numerics.far_sources), int(ctx.n_sites))
            self.av.defer_far_field(radius=min(radius, max(ctx.shape)), capacity=self.far_limit + FAR_CAPACITY)
            self.deferring = True
            w = self.av.w
            st.add("far_sites", w.fsites, "1", "sites of the pending far field's sources (numerics.far_patch)")
            st.add("far_strains", w.famps, "1", "plastic strains of the pending far field's sources")
            st.add("far_bounds", w.ftree, "mu", "per box a bound on the pending far field's stress at its sites")
            st.add("far_watch", w.wflag, "1", "1 for a level-1 box whose sites' stress holds the pending far field")
            st.add("far_watched", w.wlist, "1", "the watched level-1 boxes, in the order they were watched")
            st.add("far_added", w.wadd, "mu", "the pending far field added to the stress of a watched site")
            st.add("far_pending", np.zeros(3, np.float64), "1",
                   "[sources pending, uniform bound g_R Σ|strain|, watched boxes]")

    # ------------------------------------------------------------------ the pending far field
    def _far_in(self, state) -> None:
        """The loop's record of F from the state (which a resumed run restored; every method that changes the record
        writes it back, :meth:`_far_out`)."""
        far = self.av.w.far[0]
        p = state["far_pending"]
        far["nf"], far["bfar"], far["nw"] = int(p[0]), float(p[1]), int(p[2])

    def _far_out(self, state) -> None:
        far = self.av.w.far[0]
        p = state["far_pending"]
        p[0], p[1], p[2] = float(far["nf"]), float(far["bfar"]), float(far["nw"])

    def _threshold(self, rule, state):
        """What the loop compares with (:func:`compared_threshold`), its uniformity noted for this avalanche."""
        thr = state["threshold"]
        rule._uniform_at = (state.counters["avalanches"], thr, bool(is_uniform(thr)))
        return compared_threshold(rule, state)

    def settle(self, rule, state):
        """Add the pending far field to σ by one FFT (nothing when F is empty)."""
        if self.deferring:
            self._far_in(state)
            if self.av.w.far[0]["nf"]:
                self.av.flush_far(state["sigma"])
                self._far_out(state)

    def weakest(self, rule, state):
        """The weakest site counting the pending far field, best first over the tree of gaps (no pass over the
        distances); None without the deferral."""
        if not self.deferring:
            return None
        self._far_in(state)
        # the tree's gaps are differences in the run dtype (exact near threshold, rounded far from it in float32)
        tol = max(1e-12, 4.0 * float(np.finfo(state["sigma"].dtype).eps)) * self.scale
        found = self.av.weakest(state["sigma"], self._threshold(rule, state), tol)
        self._far_out(state)  # the search watched boxes: their count is state
        return found

    def pending_mean(self, rule, state):
        """``(Σ_r G^far(r) × Σ_F a − what the watched sites hold already) / N``: the pending far field's mean (exact
        but for the round-off of the amounts added to the watched sites)."""
        if not self.deferring:
            return 0.0
        self._far_in(state)
        av = self.av
        nf = int(av.w.far[0]["nf"])
        if not nf:
            return 0.0
        held = float(np.add.reduce(av.w.wadd[av.watched_sites()]))
        return (av.far_mean * float(np.add.reduce(av.w.famps[:nf])) - held) / av.op.n

    def run(self, rule, state, op, load):
        """As :meth:`ExactScheme.run`; with the deferral, F settled once it holds ``far_sources`` sources."""
        if not self.deferring:
            return super().run(rule, state, op, load)
        self._far_in(state)
        event = super().run(rule, state, op, load)
        if self.av.w.far[0]["nf"] >= self.far_limit:
            self.av.flush_far(state["sigma"])
        self._far_out(state)
        return event
