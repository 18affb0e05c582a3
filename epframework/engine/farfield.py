"""The kernel's near/far split and its bound: the first part of deferring the far field across avalanches.

docs/architecture.md ("Deferring the far field across avalanches") gives the design: a source's strain is added to
the stress only on a patch of offsets around it (its *near* column), and the rest of its column (*far*) is kept
in a list F until one FFT adds all of F at once. While F is pending, every stress differs from the stress that full
columns would have given by the far sum ``Σ_{(f, a)∈F} G^far(i − f) a``, and this module's bound is what lets a
scheme treat that sum as one more term of its candidate-list bound:

    |Σ_{(f, a)∈F} G^far(i − f) a| ≤ g_R Σ_{(f, a)∈F} |a|   for every site i,   g_R = max_{r ∉ patch} |G(r)|.

It is the triangle inequality over F with ``|G^far(r)| ≤ g_R`` for every offset r (G^far is G outside the patch
and 0 inside). What is here: the patch (per axis ``|r_a| ≤ R_a``, minimal periodic image, ``R_a = min(R, (L_a −
1) // 2)`` so that a patch never wraps onto itself), ``g_R``, the near column, the far sum at one site, and the
flush (one FFT of F's strains with the far kernel), and the binary heap of the weakest site's search
(:func:`epframework.engine.local.weakest_far`, best first over the local scheme's tree of gaps). Tested
(tests/test_farfield.py): the bound on random kernels (2D, 3D, κ → 0, symmetrized, quenched), near columns plus the
flush equal full columns to round-off, ``g_R`` of the Eshelby kernel decays as 1/R^d, and the search returns numpy's
argmin of the exact gaps. The local scheme uses it with ``numerics.far_patch`` (docs/architecture.md).
"""
from __future__ import annotations

import numpy as np
import scipy.fft as sfft
from numba import njit

from .exact import _coords
from .propagator import pad3


def patch_radii(shape3: tuple[int, int, int], radius: int) -> np.ndarray:
    """Per axis ``R_a = min(radius, (L_a − 1) // 2)``: the patch ``|r_a| ≤ R_a`` holds ``2 R_a + 1 ≤ L_a``
    offsets along the axis, each once (int64, three entries; padded axes of length 1 get 0)."""
    if radius < 0:
        raise ValueError(f"patch radius must be ≥ 0, got {radius}")
    return np.array([min(int(radius), (int(L) - 1) // 2) for L in shape3], np.int64)


def near_mask(shape3: tuple[int, int, int], radii: np.ndarray) -> np.ndarray:
    """Whether each offset ``r`` (indexed as the kernel, ``r_a ∈ [0, L_a)``) lies in the patch: its minimal
    periodic image ``min(r_a, L_a − r_a)`` is at most ``R_a`` on every axis."""
    m = np.ones(shape3, bool)
    for a, L in enumerate(shape3):
        d = np.arange(L)
        ok = np.minimum(d, L - d) <= radii[a]
        m &= ok.reshape([L if b == a else 1 for b in range(3)])
    return m


def far_kernel(g3: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """``G^far``: the real-space kernel (padded to 3-d) with the patch set to 0."""
    out = np.array(g3, dtype=np.float64, copy=True)
    out[near_mask(out.shape, radii)] = 0.0
    return out


def far_bound(g3: np.ndarray, radii: np.ndarray) -> float:
    """``g_R = max |G(r)|`` over the offsets outside the patch (0 when the patch covers the lattice)."""
    far = np.abs(np.asarray(g3, dtype=np.float64))[~near_mask(g3.shape, radii)]
    return float(far.max()) if far.size else 0.0


@njit(inline="always", cache=True)
def _run_add(sigma, base, g, a, s0, g0, n):
    """``sigma[base + s0 + t] += a · g[g0 + t]`` for t < n (unsigned indices: a contiguous run LLVM vectorizes)."""
    for t in range(n):
        sigma[np.uint64(base + s0 + t)] += a * g[np.uint64(g0 + t)]


@njit(cache=True)
def add_near_column(sigma, g3, j, a, radii):
    """``sigma[i] += a · G(i − j)`` for the sites i of the patch around site ``j`` only (``(2R_0 + 1)(2R_1 +
    1)(2R_2 + 1)`` sites, not N); ``g3`` the kernel padded to 3-d, ``sigma`` flat. Along the last axis each row of
    the patch is added as at most four contiguous runs (where σ's row or the kernel's row wraps), so that it
    vectorizes; every site gets the one product ``a · G`` that a site-by-site loop would add."""
    L0, L1, L2 = g3.shape
    j0, j1, j2 = _coords(j, L1, L2)
    R0, R1, R2 = radii[0], radii[1], radii[2]
    av = sigma.dtype.type(a)
    n1 = min(R2 + 1, L2 - j2)  # offsets d2 = 0 .. n1 − 1 reach sites j2 + d2 < L2
    k = min(R2, j2)  # offsets d2 = −k .. −1 reach sites j2 + d2 ≥ 0
    for d0 in range(-R0, R0 + 1):
        i0 = (j0 + d0) % L0
        o0 = d0 % L0
        for d1 in range(-R1, R1 + 1):
            i1 = (j1 + d1) % L1
            g = g3[o0, (d1 % L1)]
            base = (i0 * L1 + i1) * L2
            _run_add(sigma, base, g, av, j2, 0, n1)  # d2 = 0 .. n1 − 1
            _run_add(sigma, base, g, av, 0, n1, R2 + 1 - n1)  # d2 = n1 .. R2: past the row's end, from its start
            _run_add(sigma, base, g, av, j2 - k, L2 - k, k)  # d2 = −k .. −1
            _run_add(sigma, base, g, av, L2 - (R2 - k), L2 - R2, R2 - k)  # d2 = −R2 .. −k − 1: wrapped to the end


@njit(cache=True)
def far_sum(i, g3, fsites, famps, nf, radii):
    """``Σ_{k<nf} G^far(i − fsites[k]) famps[k]``: the far field of the pending list F at site ``i`` (float64)."""
    return far_sum_from(i, g3, fsites, famps, 0, nf, radii, 0.0)


@njit(cache=True)
def far_sum_from(i, g3, fsites, famps, k0, k1, radii, s):
    """``s`` continued by the terms ``k0 ≤ k < k1`` of :func:`far_sum`, added one by one in F's order: continuing
    the sum over the first ``k0`` sources gives the sum over the first ``k1``, to the bit (the same additions)."""
    L0, L1, L2 = g3.shape
    i0, i1, i2 = _coords(i, L1, L2)
    for k in range(k0, k1):
        f0, f1, f2 = _coords(fsites[k], L1, L2)
        d0 = (i0 - f0) % L0
        d1 = (i1 - f1) % L1
        d2 = (i2 - f2) % L2
        if min(d0, L0 - d0) <= radii[0] and min(d1, L1 - d1) <= radii[1] and min(d2, L2 - d2) <= radii[2]:
            continue  # in the patch: already in σ
        s += g3[d0, d1, d2] * famps[k]
    return s


def far_spectrum(g3: np.ndarray, radii: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``G^far_q``: the half spectrum (real FFT) of the far kernel, for a lattice of ``shape``."""
    return sfft.rfftn(far_kernel(g3, radii).reshape(shape))


def add_far(sigma: np.ndarray, spectrum: np.ndarray, shape: tuple[int, ...], sites, amounts) -> None:
    """``sigma += G^far ∗ Σ_k amounts[k] δ_{sites[k]}`` by one FFT (float64, then the stress's dtype)."""
    field = np.zeros(int(np.prod(shape)), np.float64)
    np.add.at(field, np.asarray(sites, np.int64), np.asarray(amounts, np.float64))
    far = sfft.irfftn(sfft.rfftn(field.reshape(shape)) * spectrum, s=shape)
    sigma += far.reshape(-1).astype(sigma.dtype, copy=False)


class FarField:
    """The pending far field of a lattice operator ``op`` (a :class:`~epframework.engine.Propagator`) for patch
    radius ``radius``: the list F (sites, amounts, in the order added), ``B_far = g_R Σ |a|`` (the bound on the far
    sum at every site), and the flush that adds all of F to the stress by one FFT with ``G^far``'s spectrum."""

    def __init__(self, op, radius: int):
        self.op = op
        self.shape3 = pad3(op.shape)
        self.g3 = np.ascontiguousarray(op.greal.reshape(self.shape3), dtype=np.float64)
        self.radii = patch_radii(self.shape3, radius)
        self.g_far = far_bound(self.g3, self.radii)
        self._spectrum = far_spectrum(self.g3, self.radii, op.shape)
        self.sites = np.zeros(0, np.int64)
        self.amounts = np.zeros(0, np.float64)
        self.total = 0.0  # Σ |a| over F

    @property
    def bound(self) -> float:
        """``B_far = g_R Σ_F |a|``: no site's far sum exceeds it in magnitude."""
        return self.g_far * self.total

    def add(self, sigma: np.ndarray, sites, amounts) -> None:
        """Add sources: their near columns to ``sigma`` now, their far columns to F."""
        sites = np.asarray(sites, np.int64).ravel()
        amounts = np.asarray(amounts, np.float64).ravel()
        for j, a in zip(sites, amounts, strict=True):
            add_near_column(sigma, self.g3, int(j), float(a), self.radii)
        self.sites = np.concatenate([self.sites, sites])
        self.amounts = np.concatenate([self.amounts, amounts])
        self.total += float(np.abs(amounts).sum())

    def at(self, i: int) -> float:
        """The far sum of F at site ``i``."""
        return float(far_sum(int(i), self.g3, self.sites, self.amounts, self.sites.size, self.radii))

    def flush(self, sigma: np.ndarray) -> None:
        """``sigma += G^far ∗ (F's strains)`` by one FFT; F is emptied."""
        if self.sites.size:
            add_far(sigma, self._spectrum, self.op.shape, self.sites, self.amounts)
        self.sites = np.zeros(0, np.int64)
        self.amounts = np.zeros(0, np.float64)
        self.total = 0.0


@njit(inline="always", cache=True)
def _swap(keys, boxes, a, b):
    """Exchange heap entries ``a`` and ``b``."""
    keys[a], keys[b] = keys[b], keys[a]
    for c in range(4):
        boxes[a, c], boxes[b, c] = boxes[b, c], boxes[a, c]


@njit(cache=True)
def _push(keys, boxes, n, key, ell, b0, b1, b2):
    """Push a box on the binary min-heap ``(keys, boxes)`` of ``n`` entries; returns the new count."""
    i = n
    keys[i] = key
    boxes[i, 0], boxes[i, 1], boxes[i, 2], boxes[i, 3] = ell, b0, b1, b2
    while i > 0:
        p = (i - 1) // 2
        if keys[p] <= keys[i]:
            break
        _swap(keys, boxes, p, i)
        i = p
    return n + 1


@njit(cache=True)
def _pop(keys, boxes, n):
    """Remove the heap's top (the caller read it); returns the new count."""
    n -= 1
    keys[0] = keys[n]
    for c in range(4):
        boxes[0, c] = boxes[n, c]
    i = 0
    while True:
        a = 2 * i + 1
        if a >= n:
            break
        b = a + 1
        m = b if b < n and keys[b] < keys[a] else a
        if keys[i] <= keys[m]:
            break
        _swap(keys, boxes, m, i)
        i = m
    return n
