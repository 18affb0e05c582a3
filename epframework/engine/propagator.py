"""Stress propagation on a periodic lattice of any dimension (1 to 3).

A :class:`Propagator` is built once per run from ``G_q`` (real, on the full FFT grid). It checks the
kernel (finite, ``G_{-q} = G_q``, every ``G_q ≤ 0``: a positive mode grows exponentially), derives the
real-space kernel ``G_ij = G(i − j)`` and offers two exact ways to apply ``Σ += G ∗ δε``:

- :func:`add_column` (compiled): add ``amount × G(· − j)`` for one active site ``j``, O(N);
- :meth:`Propagator.apply_fft`: real-to-complex FFT convolution of a whole ``δε`` field, O(N log N),
  with pyfftw plans made once (on first use) or scipy.fft.

Arrays are flat, C-ordered over the lattice shape; internally the shape is padded to 3 dimensions with
leading 1s so that one compiled loop serves 1D, 2D and 3D.
"""
from __future__ import annotations

import importlib.util
import math
from typing import ClassVar

import numpy as np
from numba import njit, types
from numba.extending import overload

from ..errors import RunError
from ..lattice import lattice_q2  # noqa: F401  (re-exported)

# pyfftw is optional at run time, and imported only when a plan is made (its import, which also imports
# scipy.fftpack and dask.array, takes about half a second: most of the start of a small run)
HAVE_PYFFTW = importlib.util.find_spec("pyfftw") is not None


def pad3(shape: tuple[int, ...]) -> tuple[int, int, int]:
    """The lattice shape padded with leading 1s to three axes (``(L,)`` → ``(1, 1, L)``)."""
    z, y, x = (1,) * (3 - len(shape)) + tuple(int(s) for s in shape)  # lattices have 1 to 3 axes
    return z, y, x


def reflect(gq: np.ndarray) -> np.ndarray:
    """``G_{-q}`` on the FFT grid (index m → (L − m) mod L on every axis)."""
    idx = np.ix_(*[(-np.arange(L)) % L for L in gq.shape])
    return gq[idx]


@njit(cache=True)
def add_column(sigma, greal3, j, amount):
    """``sigma[i] += amount * G(i − j)`` for every site ``i`` (periodic), O(N)."""
    L0, L1, L2 = greal3.shape
    j0 = j // (L1 * L2)
    r = j - j0 * (L1 * L2)
    j1 = r // L2
    j2 = r - j1 * L2
    a = greal3.dtype.type(amount)
    for i0 in range(L0):
        d0 = i0 - j0
        if d0 < 0:
            d0 += L0
        for i1 in range(L1):
            d1 = i1 - j1
            if d1 < 0:
                d1 += L1
            _row_add(sigma, (i0 * L1 + i1) * L2, greal3[d0, d1], a, j2, L2)


@njit(inline="always", cache=True)
def _row_add(sigma, base, g, a, j2, L2):
    """``sigma[base + i2] += a * g[(i2 − j2) mod L2]`` for i2 in 0..L2−1, as two contiguous runs.

    Unsigned indices: numba then knows no index is negative, drops its wrap-around handling and
    LLVM vectorizes the runs (3× faster than signed indexing)."""
    off = L2 - j2
    for t in range(j2):  # i2 < j2 ↔ d2 = i2 − j2 + L2
        sigma[np.uint64(base + t)] += a * g[np.uint64(t + off)]
    b2 = base + j2
    for t in range(off):  # i2 ≥ j2 ↔ d2 = i2 − j2
        sigma[np.uint64(b2 + t)] += a * g[np.uint64(t)]


@njit(cache=True)
def cuts4(j2s, L2):
    """The segments of a row on which four columns of last coordinates ``j2s[0..3]`` each read their
    kernel row contiguously (the row split where any of them wraps around): ``(cuts, offs)`` with
    segment s = ``cuts[s] .. cuts[s + 1] − 1`` and column u reading ``g_u[t + offs[s, u]]`` there."""
    cuts = np.empty(6, np.int64)
    cuts[0] = 0
    cuts[1:5] = np.sort(j2s[:4])
    cuts[5] = L2
    offs = np.empty((5, 4), np.int64)
    for s in range(5):
        for u in range(4):
            offs[s, u] = (L2 if cuts[s] < j2s[u] else 0) - j2s[u]
    return cuts, offs


@njit(inline="always", cache=True)
def _row_add4(sigma, base, g0, g1, g2, g3, a0, a1, a2, a3, cuts, offs):
    """Four :func:`_row_add` calls in one pass over the row: every element gets ``+ a0 g0[·]``, then
    ``+ a1 g1[·]``, ``+ a2 g2[·]``, ``+ a3 g3[·]``, in that order (the same arithmetic, bit for bit),
    with one load and one store of the element instead of four. ``cuts, offs``: :func:`cuts4`."""
    for s in range(5):
        o0, o1, o2, o3 = offs[s, 0], offs[s, 1], offs[s, 2], offs[s, 3]
        for t in range(cuts[s], cuts[s + 1]):
            x = sigma[np.uint64(base + t)]
            x += a0 * g0[np.uint64(t + o0)]
            x += a1 * g1[np.uint64(t + o1)]
            x += a2 * g2[np.uint64(t + o2)]
            x += a3 * g3[np.uint64(t + o3)]
            sigma[np.uint64(base + t)] = x


def threshold_at(thr, i):
    """``thr[i]`` for a threshold array, ``thr`` for a uniform (scalar) threshold; resolved at
    compile time, so the engine's loops take either (a scalar saves one memory stream)."""
    return thr if np.ndim(thr) == 0 else thr[i]


@overload(threshold_at, inline="always")
def _threshold_at(thr, i):
    if isinstance(thr, types.Array):
        return lambda thr, i: thr[np.uint64(i)]
    return lambda thr, i: thr


@njit(inline="always", cache=True)
def _row_add_count(sigma, base, g, a, j2, L2, thr):
    """:func:`_row_add` that also counts the row's sites with ``sigma > threshold`` after the update,
    in the same vectorized loop."""
    off = L2 - j2
    b2 = base + j2
    cnt = 0
    for t in range(j2):
        v = sigma[np.uint64(base + t)] + a * g[np.uint64(t + off)]
        sigma[np.uint64(base + t)] = v
        cnt += v > threshold_at(thr, base + t)
    for t in range(off):
        v = sigma[np.uint64(b2 + t)] + a * g[np.uint64(t)]
        sigma[np.uint64(b2 + t)] = v
        cnt += v > threshold_at(thr, b2 + t)
    return cnt


@njit(cache=True)
def add_columns_scan(sigma, greal3, sites, amounts, na, thr, cand):
    """``sigma += Σ_{k<na} amounts[k] G(· − sites[k])`` in one pass, listing the unstable sites.

    The pass goes row by row along the last axis; each row receives the ``na`` columns in the order
    k = 0, 1, … while it is in cache, so every element gets exactly the additions of ``na`` successive
    :func:`add_column` calls, in the same order (bit-identical results), with one sweep over ``sigma``.
    Fused into the last column's loop: a count of the sites with ``sigma > thr``; rows where it is
    not zero are listed into ``cand`` (increasing site order). Returns the number listed.
    ``thr`` is the threshold array or a scalar (uniform threshold: one memory stream less).
    O(na N) additions, one read/write of ``sigma``; ``na ≥ 1``.
    """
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
    last = na - 1
    nc = 0
    for i0 in range(L0):
        for i1 in range(L1):
            base = (i0 * L1 + i1) * L2
            for k in range(last):
                d0 = i0 - j0[k]
                if d0 < 0:
                    d0 += L0
                d1 = i1 - j1[k]
                if d1 < 0:
                    d1 += L1
                _row_add(sigma, base, greal3[d0, d1], a[k], j2[k], L2)
            d0 = i0 - j0[last]
            if d0 < 0:
                d0 += L0
            d1 = i1 - j1[last]
            if d1 < 0:
                d1 += L1
            cnt = _row_add_count(sigma, base, greal3[d0, d1], a[last], j2[last], L2, thr)
            if cnt > 0:
                for i2 in range(L2):
                    if sigma[base + i2] > threshold_at(thr, base + i2):
                        cand[nc] = base + i2
                        nc += 1
    return nc


@njit(cache=True)
def scan_unstable(sigma, thr, cand):
    """Write every site with ``sigma > thr`` (array or scalar) to ``cand`` in increasing order;
    return the count."""
    nc = 0
    for i in range(sigma.size):
        if sigma[np.uint64(i)] > threshold_at(thr, i):
            cand[nc] = i
            nc += 1
    return nc


@njit(cache=True)
def is_uniform(a):
    """Whether every element of ``a`` equals the first (stops at the first that does not)."""
    v = a[0]
    for i in range(1, a.size):
        if a[i] != v:
            return False
    return True


@njit(cache=True)
def distances_uniform(thr, sigma, out):
    """``out = thr − sigma`` in one pass; returns whether every threshold equals the first."""
    v = thr[0]
    same = True
    for i in range(sigma.size):
        t = thr[i]
        out[i] = t - sigma[i]
        same &= t == v
    return same


@njit(cache=True)
def stream_pass(sigma, c):
    """The memory floor of one integration step: read and write the whole stress array once
    (``sigma += c``; the benchmarks call it with c = 0, which the compiler cannot assume)."""
    for i in range(sigma.size):
        sigma[np.uint64(i)] += c


def best_time(f, reps: int, repeats: int = 5) -> float:
    """Seconds per call of ``f``: one warm-up call, then the best of ``repeats`` timings of ``reps`` calls."""
    import time

    f()
    t = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(reps):
            f()
        t = min(t, (time.perf_counter() - t0) / reps)
    return t


class Propagator:
    """Exact stress redistribution for a translation-invariant kernel given by ``G_q``."""

    def __init__(self, gq: np.ndarray, dtype: np.dtype | type | str = np.float64, backend: str = "auto", name: str = "kernel"):
        gq = np.asarray(gq, dtype=np.float64)
        self.name = name
        self.shape = tuple(int(s) for s in gq.shape)
        self.n = int(gq.size)
        self.dtype = np.dtype(dtype)
        if not np.all(np.isfinite(gq)):
            raise RunError(f"kernel {name}: G_q has non-finite values")
        if np.max(np.abs(gq - reflect(gq))) > 1e-12 * max(1.0, np.max(np.abs(gq))):
            raise RunError(f"kernel {name}: G_q is not symmetric under q → −q, so G_ij would not be real")
        gmax = float(gq.max())
        if gmax > 0.0:
            where = np.unravel_index(int(np.argmax(gq)), gq.shape)
            raise RunError(
                f"kernel {name}: positive Fourier mode G_q = {gmax:.3g} at m = {tuple(int(w) for w in where)}; "
                "every G_q must be ≤ 0 or that mode grows exponentially"
            )
        self.gq = gq
        self.kappa = -float(gq.flat[0])
        greal = np.fft.ifftn(gq)
        self.greal = np.ascontiguousarray(greal.real)
        self.g0 = -float(self.greal.flat[0])
        self.greal3 = np.ascontiguousarray(self.greal.reshape(pad3(self.shape)).astype(self.dtype))
        self.backend = self._pick_backend(backend)
        self._plan: bool | None = None
        self.fft_calls = 0

    # ------------------------------------------------------------------ FFT path
    #: ``fft_backend: auto`` takes scipy.fft up to this many sites, pyfftw above (when installed): pyfftw's import
    #: (which imports scipy.fftpack and dask.array) costs about half a second, once per process, while at these
    #: sizes a convolution costs 20–40 µs with scipy and FFT steps are rare (docs/performance.md)
    SCIPY_UP_TO_SITES: ClassVar[int] = 4096

    def _pick_backend(self, backend: str) -> str:
        if backend == "auto":
            return "pyfftw" if HAVE_PYFFTW and self.n > self.SCIPY_UP_TO_SITES else "scipy"
        if backend == "pyfftw" and not HAVE_PYFFTW:
            raise RunError("numerics.fft_backend: pyfftw is not installed")
        return backend

    def _make_plan(self) -> None:
        half = self.gq[..., : self.shape[-1] // 2 + 1]
        cdtype = np.complex64 if self.dtype == np.float32 else np.complex128
        self._mult = np.ascontiguousarray(half.astype(self.dtype))
        if self.backend == "pyfftw":
            import pyfftw

            self._in = pyfftw.empty_aligned(self.shape, dtype=self.dtype)
            self._freq = pyfftw.empty_aligned(half.shape, dtype=cdtype)
            self._out = pyfftw.empty_aligned(self.shape, dtype=self.dtype)
            axes = tuple(range(len(self.shape)))
            self._fwd = pyfftw.FFTW(self._in, self._freq, axes=axes, direction="FFTW_FORWARD", flags=("FFTW_ESTIMATE",))
            self._bwd = pyfftw.FFTW(
                self._freq, self._out, axes=axes, direction="FFTW_BACKWARD", flags=("FFTW_ESTIMATE", "FFTW_DESTROY_INPUT")
            )
        self._plan = True

    def convolve(self, field: np.ndarray) -> np.ndarray:
        """``G ∗ field`` (flat or shaped input; flat output of the propagator's dtype)."""
        if self._plan is None:
            self._make_plan()
        self.fft_calls += 1
        f = np.asarray(field).reshape(self.shape)
        if self.backend == "pyfftw":
            self._in[...] = f
            self._fwd()
            self._freq *= self._mult
            self._bwd()  # pyfftw normalizes the backward transform by 1/N
            return self._out.reshape(-1).copy()
        import scipy.fft as sfft

        out = sfft.irfftn(sfft.rfftn(f.astype(self.dtype, copy=False)) * self._mult, s=self.shape)
        return np.asarray(out, dtype=self.dtype).reshape(-1)

    def convolve_exact(self, field: np.ndarray) -> np.ndarray:
        """``G ∗ field`` in float64 whatever the run's dtype (scipy.fft, no plan kept: used rarely,
        for the exact recomputation of the stress). Flat float64 output."""
        import scipy.fft as sfft

        f = np.asarray(field, dtype=np.float64).reshape(self.shape)
        half = self.gq[..., : self.shape[-1] // 2 + 1]
        return sfft.irfftn(sfft.rfftn(f) * half, s=self.shape).reshape(-1)

    def apply_fft(self, sigma: np.ndarray, deps: np.ndarray) -> None:
        """``sigma += G ∗ deps`` in place by FFT."""
        sigma += self.convolve(deps)

    def apply_columns(self, sigma: np.ndarray, sites: np.ndarray, amounts: np.ndarray) -> None:
        """``sigma += Σ_k amounts[k] G(· − sites[k])`` in place, by real-space columns."""
        for j, a in zip(np.asarray(sites), np.asarray(amounts), strict=True):
            add_column(sigma, self.greal3, int(j), float(a))

    # ------------------------------------------------------------------ cost model
    # One integration step with k active sites costs about k·T_COL by columns, with
    # T_COL = C_COL0 + C_ROW·(N / L_last) + C_COL·N (the fused pass works row by row along the last
    # axis), and T_FFT = C_FFT0 + C_FFT·N·log2(N) by FFT (rfft, multiply, irfft, the return to Python,
    # the unstable-site scan). Constants in seconds, fitted to `measure_costs` at L = 32…512 in 2D
    # and 16, 32 in 3D on the development machine (Xeon, AVX-512; benchmarks/bench.py prints the
    # model against the measured crossover at every size). Only ratios matter, so machines of similar
    # vector width give a similar crossover; `numerics.fft_threshold: measured` times this machine.
    C_COL0 = 0.2e-6
    C_ROW = 3.4e-9
    C_COL = 0.27e-9
    C_FFT0 = 8e-6
    C_FFT = 0.65e-9

    def model_costs(self) -> tuple[float, float]:
        """The cost in seconds of one kernel column and of one FFT step, from the calibrated cost model."""
        n = self.n
        rows = n // pad3(self.shape)[2]
        col = self.C_COL0 + self.C_ROW * rows + self.C_COL * n
        return col, self.C_FFT0 + self.C_FFT * n * math.log2(max(n, 2))

    def auto_fft_threshold(self) -> int:
        """Active-site count above which one FFT step is cheaper than that many kernel columns
        (calibrated cost model: deterministic, so a run does not depend on the machine's load)."""
        col, fft = self.model_costs()
        return max(1, int(fft / col))

    def measure_costs(self, repeats: int = 5) -> tuple[float, float]:
        """Time, on this machine, one kernel column (the fused pass with one active site, per column)
        and one FFT step (convolution + the unstable-site scan); best of ``repeats``. Makes the FFT plan."""
        sigma = np.zeros(self.n, dtype=self.dtype)
        deps = np.zeros(self.n, dtype=self.dtype)
        cand = np.zeros(self.n, dtype=np.int64)
        k = 8
        sites = np.arange(k, dtype=np.int64) * (self.n // k)
        amounts = np.zeros(k, dtype=self.dtype)
        thr = self.dtype.type(1.0)

        def best(f, reps):
            return best_time(f, reps, repeats)

        reps = max(1, 200_000 // self.n)
        col = best(lambda: add_columns_scan(sigma, self.greal3, sites, amounts, k, thr, cand), reps) / k

        def fft_step():
            self.apply_fft(sigma, deps)
            scan_unstable(sigma, thr, cand)

        fft = best(fft_step, max(1, reps // 4))
        self.fft_calls = 0
        return col, fft

    def measured_fft_threshold(self) -> int:
        """Active-site count above which one FFT step is cheaper than that many kernel columns, timed on this machine."""
        col, fft = self.measure_costs()
        return max(1, int(fft / col))


def initial_stress(kind: str, std: float, op: Propagator | None, n: int, rng: np.random.Generator, dtype) -> np.ndarray:
    """Initial stress field (flat).

    ``zero``; ``compatible``: ``G ∗ η`` for white noise η without its q = 0 part, scaled to standard
    deviation ``std`` — it has no component on the kernel's zero modes, which plastic activity can
    never change; ``iid``: i.i.d. Gaussian (quenched disorder on the zero modes).
    """
    if kind == "zero" or std == 0.0:
        return np.zeros(n, dtype=dtype)
    if kind == "iid":
        return (std * rng.standard_normal(n)).astype(dtype)
    if kind == "compatible":
        if op is None:
            raise RunError("lattice.initial_stress: compatible needs a lattice kernel")
        eta = rng.standard_normal(op.shape)
        eta -= eta.mean()
        s = np.fft.ifftn(np.fft.fftn(eta) * op.gq).real.reshape(-1)
        sd = s.std()
        if sd == 0.0:
            return np.zeros(n, dtype=dtype)
        return (s * (std / sd)).astype(dtype)
    raise RunError(f"lattice.initial_stress: unknown kind {kind!r}")
