"""Two-sided yield: the unstable-site bookkeeping of a law whose sites yield in both directions.

A site of a two-sided law (an onset piece with ``two_sided=True``) is unstable when
``Σ_i > thr_i`` (the threshold ``threshold``, Σth⁺) or ``Σ_i < −lo_i`` (``threshold_minus``, Σth⁻,
stored as a positive number). These are the two-sided counterparts of
:func:`~epframework.engine.propagator.scan_unstable` and
:func:`~epframework.engine.propagator.add_columns_scan`, which the Euler template calls instead
when its flag ``ONSET_TWO_SIDED`` is set: the same additions per site in the same order (so the
stresses are bit-identical to those of the one-sided pass), only the test that lists a site differs.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .propagator import _row_add, threshold_at


@njit(inline="always", cache=True)
def unstable_two_sided(s, thr, lo, i):
    """Whether a site of stress ``s`` is beyond either of its thresholds: ``s > thr_i`` or ``s < −lo_i``
    (``thr`` an array or a scalar, ``lo`` likewise)."""
    return s > threshold_at(thr, i) or s < -threshold_at(lo, i)


@njit(cache=True)
def scan_unstable_two_sided(sigma, thr, lo, cand):
    """Write every site beyond either threshold to ``cand`` in increasing order; return the count."""
    nc = 0
    for i in range(sigma.size):
        if unstable_two_sided(sigma[np.uint64(i)], thr, lo, i):
            cand[nc] = i
            nc += 1
    return nc


@njit(cache=True)
def add_columns_scan_two_sided(sigma, greal3, sites, amounts, na, thr, lo, cand):
    """``sigma += Σ_{k<na} amounts[k] G(· − sites[k])`` row by row (each element gets its ``na`` additions
    in the order k = 0, 1, …, as in :func:`~epframework.engine.propagator.add_columns_scan`), then
    every site of the row beyond either threshold is listed into ``cand`` (increasing site order).
    Returns the number listed; ``na ≥ 1``."""
    L0, L1, L2 = greal3.shape
    L12 = L1 * L2
    j0 = np.empty(na, np.int64)
    j1 = np.empty(na, np.int64)
    j2 = np.empty(na, np.int64)
    a = np.empty(na, greal3.dtype)
    for k in range(na):
        j = sites[k]
        j0[k] = j // L12
        r = j - j0[k] * L12
        j1[k] = r // L2
        j2[k] = r - j1[k] * L2
        a[k] = amounts[k]
    nc = 0
    for i0 in range(L0):
        for i1 in range(L1):
            base = (i0 * L1 + i1) * L2
            for k in range(na):
                d0 = i0 - j0[k]
                if d0 < 0:
                    d0 += L0
                d1 = i1 - j1[k]
                if d1 < 0:
                    d1 += L1
                _row_add(sigma, base, greal3[d0, d1], a[k], j2[k], L2)
            for i2 in range(L2):
                if unstable_two_sided(sigma[base + i2], thr, lo, base + i2):
                    cand[nc] = base + i2
                    nc += 1
    return nc
