"""Template of the event-driven scheme: one failure at a time (random or extremal) or all unstable
sites at once (synchronous), no time integration.

The lines marked ``# law`` and ``# flag`` are rewritten by :mod:`epframework.engine.codegen` for each
law; everything else is the scheme, shared by every law of the event-driven family.
"""
import numpy as np
from numba import njit

from epframework.engine.laws import abs_excess as law_excess  # law
from epframework.engine.laws import abs_unstable as law_unstable  # law
from epframework.engine.laws import noisy_drop as law_drop  # law
from epframework.engine.laws import normal_threshold as law_initial  # law
from epframework.engine.laws import normal_threshold as law_renew  # law
from epframework.engine.propagator import _row_add
from epframework.engine.rng import uniform
from epframework.engine.slots import V_FAILURES, V_SIZE, V_STEPS, V_TOUCHED

RENEW_KICKS = False  # flag

RANDOM, EXTREMAL, SYNCHRONOUS = 0, 1, 2


@njit(cache=True)
def initial_thresholds(p, rng, sigma, thr):
    """Set every threshold, in site order, with the law's initial piece."""
    for i in range(thr.size):
        law_initial(p, rng, i, sigma, thr)


@njit(cache=True)
def scan(p_unstable, sigma, thr, cand):
    """List (increasing order) every site the law calls unstable; return the count."""
    nc = 0
    for i in range(sigma.size):
        if law_unstable(p_unstable, sigma[i], thr[i]):
            cand[nc] = i
            nc += 1
    return nc


@njit(inline="always", cache=True)
def touch(i, touched, tflag, nt):
    """Mark site ``i`` as having failed in this avalanche (listed once); return the new count."""
    if tflag[i] == 0:
        tflag[i] = 1
        touched[nt] = i
        nt += 1
    return nt


@njit(inline="always", cache=True)
def _scan_row(p_unstable, sigma, thr, base, n, cand, nc):
    """Append the unstable sites of ``base .. base + n − 1`` (increasing order) to ``cand[:nc]``: a count
    first (a branch-free loop, which LLVM vectorizes), the listing only in the rare rows with one."""
    c = 0
    for t in range(n):  # unsigned indices: no wrap-around test (as _row_add)
        i = np.uint64(base + t)
        c += law_unstable(p_unstable, sigma[i], thr[i])
    if c:
        for t in range(n):
            i = np.uint64(base + t)
            if law_unstable(p_unstable, sigma[i], thr[i]):
                cand[nc] = base + t
                nc += 1
    return nc


@njit(cache=True)
def columns_scan(p_unstable, sigma, thr, greal3, sites, amounts, na, cand):
    """``sigma += Σ_{k<na} amounts[k] G(· − sites[k])`` and the list (increasing order, into ``cand``) of
    the sites unstable afterwards, in one pass over the lattice; returns the count.

    Row by row along the last axis: each row receives the ``na`` columns in the order k = 0, 1, … and
    is then scanned while it is in cache, so every element gets exactly the additions of ``na``
    successive one-column passes in the same order (bit-identical to adding the columns one at a
    time and scanning after), and ``sigma`` and ``thr`` are each streamed once instead of ``na + 1``
    and once. ``sites`` must not be ``cand``. O(na N)."""
    L0, L1, L2 = greal3.shape
    L12 = L1 * L2
    jc = np.empty((na, 3), np.int64)  # the columns' coordinates, once (not a division per row)
    for k in range(na):
        j = sites[k]
        jc[k, 0] = j // L12
        r = j - jc[k, 0] * L12
        jc[k, 1] = r // L2
        jc[k, 2] = r - jc[k, 1] * L2
    nc = 0
    for i0 in range(L0):
        for i1 in range(L1):
            base = (i0 * L1 + i1) * L2
            for k in range(na):
                d0 = i0 - jc[k, 0]
                if d0 < 0:
                    d0 += L0
                d1 = i1 - jc[k, 1]
                if d1 < 0:
                    d1 += L1
                _row_add(sigma, base, greal3[d0, d1], amounts[k], jc[k, 2], L2)
            nc = _scan_row(p_unstable, sigma, thr, base, L2, cand, nc)
    return nc


@njit(cache=True)
def column_scan(p_unstable, sigma, thr, greal3, j, a, cand):
    """One column ``a G(· − j)`` added with the unstable sites listed, as :func:`columns_scan` (no work
    array: the hot path of a failure)."""
    L0, L1, L2 = greal3.shape
    L12 = L1 * L2
    j0 = j // L12
    r = j - j0 * L12
    j1 = r // L2
    j2 = r - j1 * L2
    nc = 0
    for i0 in range(L0):
        d0 = i0 - j0
        if d0 < 0:
            d0 += L0
        for i1 in range(L1):
            d1 = i1 - j1
            if d1 < 0:
                d1 += L1
            base = (i0 * L1 + i1) * L2
            _row_add(sigma, base, greal3[d0, d1], a, j2, L2)
            nc = _scan_row(p_unstable, sigma, thr, base, L2, cand, nc)
    return nc


@njit(inline="always", cache=True)
def recheck(p_unstable, sigma, thr, i, cand, nc):
    """Site ``i``'s threshold was renewed after the list ``cand[:nc]`` (increasing) was made: put it in or
    take it out by its new state; returns the new count."""
    pos = 0
    while pos < nc and cand[pos] < i:
        pos += 1
    listed = pos < nc and cand[pos] == i
    now = law_unstable(p_unstable, sigma[i], thr[i])
    if listed and not now:
        for q in range(pos, nc - 1):
            cand[q] = cand[q + 1]
        return nc - 1
    if now and not listed:
        for q in range(nc, pos, -1):
            cand[q] = cand[q - 1]
        cand[pos] = i
        return nc + 1
    return nc


@njit(inline="always", cache=True)
def fail(i, a, p_renew, rng, sigma, thr, eps, greal3, p_unstable, cand):
    """Site ``i`` releases ``a``: ``ε_i += a``, ``Σ += a G(· − i)``, then its renewal (and the renewal's
    extra plastic strain, propagated the same way). The column's pass also lists the sites unstable
    after the failure (:func:`columns_scan`; site ``i`` re-decided after its renewal). Returns the
    plastic strain added and the count listed in ``cand``."""
    eps[i] += a
    nc = column_scan(p_unstable, sigma, thr, greal3, i, a, cand)
    k = law_renew(p_renew, rng, i, sigma, thr)
    if RENEW_KICKS and k != 0.0:
        b = greal3.dtype.type(k)
        eps[i] += b
        return a + b, column_scan(p_unstable, sigma, thr, greal3, i, b, cand)
    return a, recheck(p_unstable, sigma, thr, i, cand, nc)


@njit(cache=True, nogil=True)  # nogil: the run's heartbeat thread reports a long avalanche meanwhile
def avalanche(sigma, thr, eps, greal3, cand, amt, touched, tflag, rng, order, trigger,
              p_unstable, p_excess, p_drop, p_renew, max_steps, ints, acc):
    """Relax until no site is unstable.

    A failure of site i: ``dσ = drop(Σ_i, σy_i)`` (rounded to the stress dtype), ``ε_i += dσ``,
    ``Σ_j += G_ij dσ`` for every j (one real-space kernel column), then ``renew``. ``trigger ≥ 0``
    fails first, whatever its stress (the quasistatic load brought it to its threshold up to the last
    ulps). Orders: RANDOM, one unstable site chosen uniformly (one uniform draw, none when only one
    site is unstable); EXTREMAL, the site of largest ``excess`` (lowest index on ties); SYNCHRONOUS,
    every unstable site at once, amounts from the stresses at the start of the sweep (drops drawn in
    increasing site order, then the renewals in the same order), then all columns added.
    The unstable sites after a failure (or a sweep) are listed in the pass that adds its columns
    (:func:`columns_scan`): one stream over the lattice per failure, not a column and a scan.

    ints: V_FAILURES, V_TOUCHED, V_STEPS (failures for RANDOM/EXTREMAL, sweeps for
    SYNCHRONOUS); acc: V_SIZE (Σ dσ) (engine/slots.py). Returns 0 (stable) or 2 (max_steps reached).
    """
    failures = 0
    nt = 0
    steps = 0
    size = 0.0
    nc = -1  # the unstable sites are listed by the last column's pass (-1: not yet)
    if trigger >= 0:
        a = greal3.dtype.type(law_drop(p_drop, rng, sigma[trigger], thr[trigger]))
        da, nc = fail(trigger, a, p_renew, rng, sigma, thr, eps, greal3, p_unstable, cand)
        size += da
        failures += 1
        steps += 1
        nt = touch(trigger, touched, tflag, nt)
    status = 0
    while True:
        if nc < 0:
            nc = scan(p_unstable, sigma, thr, cand)
        if nc == 0:
            break
        if steps >= max_steps:
            status = 2
            break
        if order == SYNCHRONOUS:
            sites = cand[:nc].copy()
            for m in range(nc):
                i = sites[m]
                amt[m] = greal3.dtype.type(law_drop(p_drop, rng, sigma[i], thr[i]))
            for m in range(nc):
                i = sites[m]
                k = law_renew(p_renew, rng, i, sigma, thr)
                if RENEW_KICKS:
                    amt[m] += k
            for m in range(nc):
                i = sites[m]
                eps[i] += amt[m]
                size += amt[m]
                nt = touch(i, touched, tflag, nt)
            failures += nc
            nc = columns_scan(p_unstable, sigma, thr, greal3, sites, amt, nc, cand)
        else:
            if order == RANDOM:
                m = 0
                if nc > 1:  # one candidate: no draw (so the orders agree while one site is unstable)
                    m = int(uniform(rng) * nc)
                    if m >= nc:
                        m = nc - 1
                i = cand[m]
            else:
                i = cand[0]
                best = law_excess(p_excess, sigma[i], thr[i])
                for m in range(1, nc):
                    j = cand[m]
                    v = law_excess(p_excess, sigma[j], thr[j])
                    if v > best:
                        best = v
                        i = j
            a = greal3.dtype.type(law_drop(p_drop, rng, sigma[i], thr[i]))
            da, nc = fail(i, a, p_renew, rng, sigma, thr, eps, greal3, p_unstable, cand)
            size += da
            failures += 1
            nt = touch(i, touched, tflag, nt)
        steps += 1
    ints[V_FAILURES] = failures
    ints[V_TOUCHED] = nt
    ints[V_STEPS] = steps
    acc[V_SIZE] = size
    return status


@njit(cache=True)
def clear_flags(tflag, touched, nt):
    """Reset the failed-site marks of the avalanche."""
    for k in range(nt):
        tflag[touched[k]] = 0
