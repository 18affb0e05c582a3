"""The compiled pass of the ``distance_histogram`` observable: both histograms of ``x`` in one read of it.

At L = 1024 (10⁶ sites) the numpy form (``log10``, ``floor``, two masks, two ``bincount``) took about as long as
the local scheme's whole avalanche; this pass reads ``x`` once. The log bin of a value is found without a
logarithm: a positive float's bit pattern is monotone in its value, so its exponent and top ``M`` mantissa bits
index a table (built once per run) that holds the bin of the lowest value of that cell; one comparison with the
next edge (rarely more, when an edge falls inside the cell) gives the bin. Bins are defined by the stored
edges: ``x`` falls in log bin k when ``edges[k] <= x < edges[k + 1]``, the linear bin is ``floor(x / width)``.
"""
from __future__ import annotations

import numpy as np
from numba import njit

_MANTISSA = {np.dtype(np.float64): (52, np.uint64), np.dtype(np.float32): (23, np.uint32)}


def log_table(edges: np.ndarray, dtype: np.dtype) -> tuple[np.ndarray, int, int]:
    """``(table, key0, shift)`` for the log bins ``edges`` (float64, increasing, positive) and values of
    ``dtype``: the cell of a value v is ``(bits(v) >> shift) − key0``, and ``table[cell]`` the bin of the cell's
    lowest value (0 below the first edge). At most 2⁸ cells per factor of 2 and about 2¹⁶ cells in all
    (small enough to stay in cache)."""
    dtype = np.dtype(dtype)
    mant, uint = _MANTISSA[dtype]
    tiny, big = np.nextafter(dtype.type(0), dtype.type(1)), np.finfo(dtype).max  # what a value of dtype can be
    with np.errstate(over="ignore", under="ignore"):
        lo = dtype.type(min(max(edges[0], float(tiny)), float(big)))
        hi = dtype.type(min(edges[-1], float(big)))
    hi = max(hi, lo)
    if float(lo) > edges[0] and lo > tiny:  # rounded up: the cell of the values just above edges[0] is included
        lo = np.nextafter(lo, dtype.type(0))
    binades = np.log2(float(hi)) - np.log2(float(lo)) + 1.0
    m = int(min(8, max(0, np.floor(np.log2((1 << 16) / binades)))))
    shift = mant - m
    key0 = int(np.array(lo, dtype).view(uint)) >> shift
    key1 = int(np.array(hi, dtype).view(uint)) >> shift
    cells = (np.arange(key0, key1 + 1, dtype=np.uint64) << np.uint64(shift)).astype(uint).view(dtype)
    table = np.searchsorted(edges, cells.astype(np.float64), side="right") - 1
    return np.clip(table, 0, edges.size - 2).astype(np.int32), key0, shift


@njit(cache=True)
def histogram_pass(x, xbits, edges, table, key0, shift, log_counts, lin_scale, lin_counts):
    """Add every ``x_i`` to ``log_counts`` (bins ``edges``) and to ``lin_counts`` (bin ``floor(x_i · lin_scale)``);
    ``xbits`` is ``x`` viewed as unsigned integers of its width. Values outside the bins, NaN and ±∞ are not
    counted."""
    nlog = log_counts.size
    nlin = lin_counts.size
    lo = edges[0]
    hi = edges[nlog]
    for i in range(x.size):
        v = np.float64(x[i])
        if v >= lo and v < hi:
            k = table[np.int64(xbits[i] >> shift) - key0]
            while k + 1 < nlog and v >= edges[k + 1]:
                k += 1
            log_counts[k] += 1
        u = v * lin_scale
        if u >= 0.0 and u < nlin:
            lin_counts[np.int64(u)] += 1
