"""Exact continuous-time integration of the Picard avalanche (no time step), compiled by numba.

The dynamics inside a quasistatic avalanche (γ̇ = 0, relaxation time τ = 1): every active site j relaxes
``ε̇_j = Σ_j``; the stress obeys ``dΣ/dt = G (n ⊙ Σ)``; an active site turns off at rate 1/τoff; an
inactive site with ``Σ_i > Σth_i`` turns on at rate 1/τon. With the active set A fixed the dynamics is
linear: ``Σ_A(t) = exp(G_AA t) Σ_A(0)``, solved with the eigen-decomposition ``G_AA = V Λ Vᵀ`` of the
symmetric negative semi-definite block; the relaxed strain is ``Δε_A(t) = V diag(t φ1(λt)) Vᵀ Σ_A(0)``
with ``φ1(z) = (e^z − 1)/z`` (:func:`phi1`, stable at z → 0); every other site moves by
``Σ_{j∈A} G_ij Δε_j(t)``. Deactivations are a Poisson clock of total rate |A|/τoff; activations are
sampled exactly by thinning: proposals at rate 1/τon on every site of a candidate set, accepted when the
site is above its threshold at the proposal time (its stress evaluated exactly then).

Bookkeeping (why an avalanche costs a number of switches, not duration/dt): the full stress array is
brought up to date only at *syncs*; in between, the plastic strain ``P_j`` accumulated since the last
sync is kept for the sites of ``K`` (the sites active at some time since the sync), and the stress of any
site is ``Σ_i(t) = σ_i + Σ_{j∈K} G_ij P_j(t)``, evaluated on demand in O(|K|). ``q_i = Σ_{j∈K, j≠i} G_ij²``
is maintained for every site, so that (Cauchy–Schwarz) ``|Σ_i(t) − σ_i| ≤ sqrt(q_i) ‖P_K(t)‖₂`` for
``i ∉ K``. A sync is made when ``‖P_K‖₂`` could exceed the budget ``B`` before the next event, when no
site is active any more, and at the end; the candidate set lists every ``i ∉ K`` with
``Σth_i − σ_i < sqrt(q_i) B`` plus the inactive sites j of ``K`` with ``Σth_j − σ_j − G_jj P_j <
sqrt(q_j) B``. The loop itself is :mod:`epframework.engine.schemes.exact_template` (specialized for
the law's renewal by :mod:`epframework.engine.codegen`). The argument that this set contains every
site that can be above threshold before the next event is in ``docs/architecture.md`` (section "The exact
scheme").

State kept between calls in small arrays (so the caller can leave for an FFT and re-enter):
``ints`` (see ``I_*``), ``flts`` (see ``F_*``); the active sites ``alist[:m]`` with their stresses
``sa[:m]`` at the current time; ``K`` in ``klist[:nk]`` with ``P[:nk]``, ``kpos[i]`` = position of site i
in K or −1; the candidates ``cand[:nc]`` with ``cpos[i]`` = position of site i in it or −1 (an activated
site leaves the list at once, so no proposal is wasted on an active site).
Every work array is back to zero (or −1 for ``kpos``) at the end of an avalanche, so none is part of a
checkpoint.

Time-driven segments (:class:`~epframework.engine.timed.TimedExact`) run the same loop for a fixed
duration, from the current active set, with every stress driven at a rate γ̇ (finite strain rate; 0
under imposed stress): between events ``dΣ_A/dt = G_AA Σ_A + γ̇ 1``, which :func:`advance` solves with
the forcing in the eigenbasis and ``φ2(z) = (e^z − 1 − z)/z²`` for its strain; an inactive site's
stress is ``σ_i + γ̇ (t − t_s) + Σ_{j∈K} G_ij P_j`` (t_s: the last sync, which adds the drift to σ).
A sync comes at least every ``tspan`` units of time, so the drift since it is at most ``γ̇ tspan``,
and the candidate test gets that margin: ``Σth_i − σ_i − γ̇ tspan < sqrt(q_i) B``. The strain
budget's horizon is taken on :func:`strain_bound`, a non-decreasing bound of ``‖Δε_A(τ)‖₂`` with
forcing. An avalanche is the case γ̇ = 0, no end time, no time span: the same operations, bit for bit.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .propagator import _row_add, threshold_at
from .rng import uniform
from .scheme import AvalancheStopped, run_with_fft

# status codes (PAUSED: the work quota ``ints[I_QUOTA]`` is reached; call again with entry 2 to go on)
# TOO_MUCH_WORK: the avalanche's work would pass ``ints[I_LIMIT]``
DONE, NEED_FFT, TOO_MANY_EVENTS, PAUSED, TOO_MUCH_WORK = 0, 1, 2, 3, 4
# ints[...]; I_WORK: the work done so far (kernel evaluations, see the loop), I_QUOTA: the work at which the
# loop pauses, I_PHASE: where it paused (0 between events, 1 within the thinning of an interval), I_LIMIT:
# the most work the avalanche may do, I_KEEP: 1 = copy σ, ε and the random stream before changing them
(I_M, I_NK, I_NC, I_NT, I_EVENTS, I_PROPOSALS, I_ACT, I_DEACT, I_SYNCS, I_COLUMNS, I_FFT, I_BUDGET, I_WORK, I_QUOTA,
 I_PHASE, I_LIMIT, I_KEEP) = range(17)
N_INTS = 17
# flts[...]: time, plastic strain, ‖P_K‖₂, time of the last sync, strain loaded by the drive (γ̇ t); at a pause
# within the thinning: the last proposal's time and the interval's deactivation time
F_T, F_SIZE, F_PNORM, F_TS, F_LOADED, F_TP, F_TOFF = range(7)
N_FLTS = 7

_SLACK = 1e-6  # relative safety margin of the candidate bound (covers round-off, float32 kernel values)


# --------------------------------------------------------------------------- spectral pieces
@njit(cache=True)
def phi1(z):
    """``(e^z − 1)/z``, equal to 1 at z = 0 and accurate for every z (expm1 has no cancellation)."""
    if z == 0.0:
        return 1.0
    return math.expm1(z) / z


@njit(cache=True)
def phi2(z):
    """``(e^z − 1 − z)/z²``, equal to 1/2 at z = 0; a Taylor series for |z| < 1e-2 (error < 1e-14)."""
    if abs(z) < 1e-2:
        return 0.5 + z * (1.0 / 6.0 + z * (1.0 / 24.0 + z * (1.0 / 120.0 + z / 720.0)))
    return (math.expm1(z) - z) / (z * z)


@njit(cache=True)
def kernel_at(g3, i, j):
    """``G(i − j)`` (periodic) for flat site indices ``i``, ``j`` of the padded 3-d kernel ``g3``."""
    L0, L1, L2 = g3.shape
    i0, i1, i2 = _coords(i, L1, L2)
    d0, d1, j2 = _row_offset(i0, i1, j, L0, L1, L2)
    d2 = i2 - j2
    if d2 < 0:
        d2 += L2
    return g3[d0, d1, d2]


@njit(inline="always", cache=True)
def _coords(i, L1, L2):
    L12 = L1 * L2
    i0 = i // L12
    r = i - i0 * L12
    i1 = r // L2
    return i0, i1, r - i1 * L2


@njit(inline="always", cache=True)
def _row_offset(i0, i1, j, L0, L1, L2):
    """The kernel row ``(d0, d1)`` linking lattice row ``(i0, i1)`` to site ``j`` (periodic), and ``j``'s
    position in its own row."""
    j0, j1, j2 = _coords(j, L1, L2)
    d0 = i0 - j0
    if d0 < 0:
        d0 += L0
    d1 = i1 - j1
    if d1 < 0:
        d1 += L1
    return d0, d1, j2


@njit(inline="always", cache=True)
def _g_at(g3, a0, a1, a2, b0, b1, b2):
    """``G`` at the periodic difference of two sites given by their coordinates (no division)."""
    L0, L1, L2 = g3.shape
    d0 = a0 - b0
    if d0 < 0:
        d0 += L0
    d1 = a1 - b1
    if d1 < 0:
        d1 += L1
    d2 = a2 - b2
    if d2 < 0:
        d2 += L2
    return g3[d0, d1, d2]


@njit(cache=True)
def block_spectrum(g3, sites, m):
    """Eigenvalues (clamped to ≤ 0) and orthonormal eigenvectors (columns) of ``G_AA`` for the ``m``
    sites ``sites[:m]``, in float64.

    ``G`` is negative semi-definite, so is every principal block; round-off can give eigenvalues of a
    (near-)singular block (κ → 0) a tiny positive sign, which would be an unphysical growing mode:
    they are set to 0, where :func:`phi1` gives the exact limit ``Δε = t Σ`` of that mode."""
    if m == 1:
        return np.full(1, min(float(g3[0, 0, 0]), 0.0)), np.ones((1, 1), np.float64)
    _, L1, L2 = g3.shape
    c0 = np.empty(m, np.int64)
    c1 = np.empty(m, np.int64)
    c2 = np.empty(m, np.int64)
    for k in range(m):
        c0[k], c1[k], c2[k] = _coords(sites[k], L1, L2)
    a = np.empty((m, m), np.float64)
    for k in range(m):
        for l in range(k, m):
            v = float(_g_at(g3, c0[k], c1[k], c2[k], c0[l], c1[l], c2[l]))
            a[k, l] = v
            a[l, k] = v
    lam, vec = np.linalg.eigh(a)
    for k in range(m):
        if lam[k] > 0.0:
            lam[k] = 0.0
    return lam, vec


@njit(cache=True)
def advance(lam, vec, c, d, tau, s_out, de_out):
    """Exact solution after a time ``tau`` of ``dΣ_A/dt = G_AA Σ_A + b``, ``dε_A/dt = Σ_A``.

    In the eigenbasis (``c = Vᵀ Σ_A(0)``, ``d = Vᵀ b``): ``Σ_A(τ) = V [e^{λτ} c + τ φ1(λτ) d]`` into
    ``s_out`` and ``Δε_A(τ) = V [τ φ1(λτ) c + τ² φ2(λτ) d]`` into ``de_out``. ``d = None`` is b = 0."""
    m = lam.size
    ys = np.empty(m, np.float64)
    ye = np.empty(m, np.float64)
    for k in range(m):
        z = lam[k] * tau
        f1 = tau * phi1(z)
        ys[k] = math.exp(z) * c[k]
        ye[k] = f1 * c[k]
        if d is not None:
            ys[k] += f1 * d[k]
            ye[k] += tau * tau * phi2(z) * d[k]
    for a in range(m):
        s = 0.0
        e = 0.0
        for k in range(m):
            s += vec[a, k] * ys[k]
            e += vec[a, k] * ye[k]
        s_out[a] = s
        de_out[a] = e


@njit(cache=True)
def strain_norm(lam, c, tau):
    """``‖Δε_A(τ)‖₂ = sqrt(Σ_k (c_k τ φ1(λ_k τ))²)`` (V is orthogonal); non-decreasing in τ, since
    every ``|τ φ1(λτ)|`` is for λ ≤ 0."""
    s = 0.0
    for k in range(lam.size):
        f = c[k] * tau * phi1(lam[k] * tau)
        s += f * f
    return math.sqrt(s)


@njit(cache=True)
def strain_bound(lam, c, d, tau):
    """A bound of ``‖Δε_A(τ)‖₂`` under forcing (``d = Vᵀ b``) that does not decrease with τ:
    ``sqrt(Σ_k (|c_k| τ φ1(λ_k τ) + |d_k| τ² φ2(λ_k τ))²)``. Each mode's strain is
    ``c_k τ φ1 + d_k τ² φ2`` (it may fall and rise again when c_k and d_k differ in sign), and both
    ``τ φ1(λτ)`` and ``τ² φ2(λτ)`` are non-negative and non-decreasing for λ ≤ 0 (the derivative of the
    second is the first)."""
    s = 0.0
    for k in range(lam.size):
        z = lam[k] * tau
        f = abs(c[k]) * tau * phi1(z) + abs(d[k]) * tau * tau * phi2(z)
        s += f * f
    return math.sqrt(s)


@njit(cache=True)
def _strain_at(lam, c, d, tau):
    """``strain_norm`` without forcing (``d`` None), ``strain_bound`` with it: both non-decreasing in τ."""
    if d is None:
        return strain_norm(lam, c, tau)
    return strain_bound(lam, c, d, tau)


@njit(cache=True)
def budget_time(lam, c, budget, tmax, d=None):
    """A τ ≤ ``tmax`` with ``strain_norm(τ) ≤ budget`` (under forcing ``d = Vᵀ b``: ``strain_bound(τ) ≤
    budget``): ``tmax`` if it is within the budget, else the largest such τ to a relative 1e-4, from
    below (it only sets when the next sync comes)."""
    if _strain_at(lam, c, d, tmax) <= budget:
        return tmax
    lo = 0.0
    hi = tmax
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _strain_at(lam, c, d, mid) <= budget:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-4 * hi:
            break
    return lo


@njit(cache=True)
def exponential(rng, mean):
    """Exponential deviate of the given mean (inversion of one uniform; ``1 − u`` is in (0, 1])."""
    return -mean * math.log(1.0 - uniform(rng))


# --------------------------------------------------------------------------- the O(N) pass
@njit(cache=True)
def sync_pass(sigma, greal3, csites, camt, ncol, q, g2_3, qsites, nq, qreset, thr, kpos, bound2, cand, cpos,
              drift=0.0, shift=0.0):
    """One sweep over the lattice, row by row along the last axis, that does three things.

    ``sigma += Σ_{k<ncol} camt[k] G(· − csites[k])`` (the same additions, in the same order per
    element, as that many :func:`~epframework.engine.add_column` calls), then ``sigma += drift`` (the
    drive since the last sync; skipped when 0); ``q`` is zeroed first if
    ``qreset`` and then gets ``Σ_{k<nq} G²(· − qsites[k])`` (``g2_3``: the squared kernel with its
    self term set to 0); and every site ``i`` with ``kpos[i] < 0`` and
    ``Σth_i − σ_i − shift < sqrt(q_i · bound2)`` (``shift``: the drive's margin until the next sync)
    is listed in ``cand`` in increasing order (``cpos[i]``: its position). Returns the number listed."""
    L0, L1, L2 = greal3.shape
    nc = 0
    dr = sigma.dtype.type(drift)
    for i0 in range(L0):
        for i1 in range(L1):
            base = (i0 * L1 + i1) * L2
            for k in range(ncol):
                d0, d1, j2 = _row_offset(i0, i1, csites[k], L0, L1, L2)
                _row_add(sigma, base, greal3[d0, d1], greal3.dtype.type(camt[k]), j2, L2)
            if drift != 0.0:
                for t in range(L2):
                    sigma[np.uint64(base + t)] += dr
            if qreset:
                for t in range(L2):
                    q[np.uint64(base + t)] = 0.0
            for k in range(nq):
                d0, d1, j2 = _row_offset(i0, i1, qsites[k], L0, L1, L2)
                _row_add(q, base, g2_3[d0, d1], 1.0, j2, L2)
            cnt = 0
            for t in range(L2):
                i = base + t
                x = float(threshold_at(thr, i)) - float(sigma[np.uint64(i)]) - shift
                cnt += (x < 0.0) | (x * x < q[np.uint64(i)] * bound2)
            if cnt > 0:
                for t in range(L2):
                    i = base + t
                    if kpos[i] >= 0:
                        continue
                    x = float(threshold_at(thr, i)) - float(sigma[i]) - shift
                    if x < 0.0 or x * x < q[i] * bound2:
                        cand[nc] = i
                        cpos[i] = nc
                        nc += 1
    return nc


# --------------------------------------------------------------------------- helpers of the loop
@njit(cache=True)
def _stress_now(i, sigma, g64, kc, P, nk, alist, kpos, de, m, drive=0.0):
    """Exact stress of site ``i`` now: ``σ_i + drive + Σ_{j∈K} G_ij (P_j + Δε_j)`` (Δε only for active j;
    ``drive``: γ̇ (t − t_s), the drive since the last sync); ``kc[k]``: the coordinates of the k-th site of K."""
    _, L1, L2 = g64.shape
    i0, i1, i2 = _coords(i, L1, L2)
    v = float(sigma[i])
    if drive != 0.0:
        v += drive
    for k in range(nk):
        v += _g_at(g64, i0, i1, i2, kc[k, 0], kc[k, 1], kc[k, 2]) * P[k]
    for a in range(m):
        k = kpos[alist[a]]
        v += _g_at(g64, i0, i1, i2, kc[k, 0], kc[k, 1], kc[k, 2]) * de[a]
    return v


@njit(cache=True)
def _k_candidate(j, sigma, thr, q, g00, P, kpos, bound2, shift=0.0):
    """Whether the inactive K site ``j`` can be above threshold while ``‖P_K‖₂ ≤ B`` (and the drive
    adds at most ``shift``): its own frozen strain moves it by exactly ``G_jj P_j``, the others by at
    most ``sqrt(q_j) B``."""
    x = float(threshold_at(thr, j)) - (float(sigma[j]) + g00 * P[kpos[j]]) - shift
    return x < 0.0 or x * x < q[j] * bound2


@njit(cache=True)
def _relist(sigma, greal3, q, g2_3, qsites, nq, thr, kpos, bound2, cand, cpos, nc_old, klist, nk, active, g00, P,
            shift=0.0):
    """Add the ``G²`` columns of ``qsites[:nq]`` to ``q`` and rebuild the candidate list: the pass's
    sites outside K, then the inactive sites of K that can be above threshold (``shift``: the drive's
    margin until the next sync)."""
    for k in range(nc_old):
        cpos[cand[k]] = -1
    nc = sync_pass(sigma, greal3, qsites, q, 0, q, g2_3, qsites, nq, False, thr, kpos, bound2, cand, cpos, 0.0, shift)
    for k in range(nk):
        j = klist[k]
        if active[j] == 0 and _k_candidate(j, sigma, thr, q, g00, P, kpos, bound2, shift):
            cand[nc] = j
            cpos[j] = nc
            nc += 1
    return nc


@njit(cache=True)
def _finish_sync(sigma, greal3, csites, camt, ncol, q, g2_3, thr, kpos, cpos, klist, kc, P, alist, m, budget,
                 cand, ints, flts, rate=0.0, shift=0.0):
    """The sync's sweep: ``σ`` gets the pending strain ``camt`` of the sites ``csites[:ncol]`` (none
    when the caller did it by FFT) and the drive ``γ̇ (t − t_s)`` since the last sync (``rate`` = γ̇);
    K becomes the active set; ``q`` is rebuilt from it (a sum of
    non-negative terms, no cancellation); the candidates are listed anew (``shift``: the drive's margin
    until the next sync)."""
    drift = 0.0
    if rate != 0.0:
        drift = float(sigma.dtype.type(rate * (flts[F_T] - flts[F_TS])))
        flts[F_LOADED] += drift
    flts[F_TS] = flts[F_T]
    nk = ints[I_NK]
    for k in range(nk):
        kpos[klist[k]] = -1
    for k in range(ints[I_NC]):
        cpos[cand[k]] = -1
    _, L1, L2 = greal3.shape
    for a in range(m):
        klist[a] = alist[a]
        kpos[alist[a]] = a
        kc[a, 0], kc[a, 1], kc[a, 2] = _coords(alist[a], L1, L2)
        P[a] = 0.0
    ints[I_NK] = m
    flts[F_PNORM] = 0.0
    b2 = (budget * (1.0 + _SLACK)) ** 2 if m > 0 else 0.0
    ints[I_NC] = sync_pass(sigma, greal3, csites, camt, ncol, q, g2_3, alist, m, True, thr, kpos, b2, cand, cpos,
                           drift, shift)
    ints[I_COLUMNS] += ncol + m


# --------------------------------------------------------------------------- Python side
class ExactAvalanche:
    """The exact continuous-time avalanche on one lattice: its buffers and the FFT hand-off.

    Built once per run from the :class:`~epframework.engine.Propagator` ``op``; :meth:`run` relaxes one
    avalanche started at a trigger site with ``loop.avalanche``, the exact scheme's template
    (:mod:`epframework.engine.schemes.exact_template`) specialized for a renewal piece (default: the
    threshold is kept) whose parameters are ``p_renew``. ``budget`` is the bound
    ``B`` on the 2-norm of the plastic strain pending between two syncs (a cost trade-off only: any
    ``B > 0`` gives the same dynamics in law). Counters of the run so far are in :attr:`counts`.
    """

    COUNTS = ("events", "proposals", "activations", "deactivations", "syncs", "budget_syncs", "fft_syncs",
              "columns")
    _SLOTS = (I_EVENTS, I_PROPOSALS, I_ACT, I_DEACT, I_SYNCS, I_BUDGET, I_FFT, I_COLUMNS)
    #: work (kernel evaluations) between two pauses of the compiled loop: a few ms to some tens of ms, so
    #: that a signal or a progress line is seen within a fraction of a second, at a cost well below 1%
    #: of the loop (a pause is one return to Python and one block spectrum)
    PAUSE_WORK = 1 << 22

    def __init__(self, op, tau_on: float, tau_off: float, rng: np.ndarray, fft_threshold: int, max_events: int,
                 loop=None, p_renew=(), budget: float = 2.0, max_work: float = math.inf, watch=None):
        from threadpoolctl import threadpool_limits

        from .propagator import pad3

        # the block diagonalizations are small LAPACK calls, for which a multi-threaded BLAS only adds
        # overhead (3× at 40 active sites on a loaded 2-core machine): the process's BLAS gets one thread
        threadpool_limits(1, user_api="blas")

        n = op.n
        self.op = op
        self.tau_on, self.tau_off = float(tau_on), float(tau_off)
        self.rng = rng
        self.fft_threshold = int(fft_threshold)
        self.max_events = int(max_events)
        if loop is None:
            from .codegen import specialize
            from .laws import kept

            loop = specialize("epframework.engine.schemes.exact_template", {"renew": kept(), "initial": kept()})
        self.loop = loop
        self.p_renew = np.asarray(p_renew, dtype=np.float64)
        self.budget = float(budget)
        g64 = np.ascontiguousarray(op.greal.reshape(pad3(op.shape)), dtype=np.float64)
        self.g64 = g64
        g2 = g64 * g64
        g2[0, 0, 0] = 0.0
        self.g2 = g2
        self.q = np.zeros(n, np.float64)
        self.alist = np.zeros(n, np.int64)
        self.sa = np.zeros(n, np.float64)
        self.klist = np.zeros(n, np.int64)
        self.kpos = np.full(n, -1, np.int64)
        self.kc = np.zeros((n, 3), np.int64)
        self.P = np.zeros(n, np.float64)
        self.cand = np.zeros(n, np.int64)
        self.cpos = np.full(n, -1, np.int64)
        self.touched = np.zeros(n, np.int64)
        self.tflag = np.zeros(n, np.uint8)
        self.amt = np.zeros(n, op.dtype)
        self.deps = np.zeros(n, op.dtype)
        self.ints = np.zeros(N_INTS, np.int64)
        self.flts = np.zeros(N_FLTS, np.float64)
        self.counts = dict.fromkeys(self.COUNTS, 0)
        self.max_work = float(max_work)  # an avalanche (segment) that does more work returns TOO_MUCH_WORK
        self.work_limit = int(min(self.max_work, 2.0 ** 62))
        self.watch = watch  # watch(events, active_sites) at every pause: True gives the avalanche up
        self.work = 0  # the work of the last avalanche or segment (kernel evaluations)
        # what the loop copies σ, ε and the random stream into before it changes them, when keeping (a
        # watched run: an avalanche given up is undone from them); empty (and not written) otherwise
        self.keeping = False
        self.kept = (np.zeros(0, op.dtype), np.zeros(0, np.float64), np.zeros(0, rng.dtype))

    def run(self, sigma, thr, active, eps, trigger: int, thr_arr=None):
        """Relax the avalanche started by activating ``trigger`` (at once) to its end; ``thr`` is the
        threshold array or its uniform value, ``thr_arr`` the array the renewal may write (default:
        ``thr`` itself, or a one-element array for a scalar ``thr``, which a renewal must not write).

        Returns ``(status, size, events, duration, n_sites)``: the status code (``DONE`` or
        ``TOO_MANY_EVENTS``), the plastic strain ``Σ_i Δε_i``, the events (switches and syncs), the
        physical duration and the number of distinct sites that were active."""
        if thr_arr is None:
            thr_arr = thr if np.ndim(thr) else np.full(1, thr, dtype=sigma.dtype)
        ints, flts = self.ints, self.flts
        ints[:] = 0
        flts[:] = 0.0
        ints[I_KEEP] = self.keeping
        ints[I_M] = 1
        ints[I_NT] = 1
        self.alist[0] = trigger
        active[trigger] = 1
        self.touched[0] = trigger
        self.tflag[trigger] = 1
        # the drive's defaults passed explicitly: numba types omitted optional arguments only on its slow
        # compile path (Dispatcher._compile_for_args), ~1 ms per avalanche
        call = self._call(sigma, thr, thr_arr, active, eps, 0.0, math.inf, math.inf)
        status = self._run(call, sigma, 0)
        return (status, *self._finish())

    def _run(self, call, sigma, entry):
        """``run_with_fft`` in quotas of :attr:`PAUSE_WORK`: at every pause the watcher is told the events
        and the active sites (and may give the avalanche up: :class:`AvalancheStopped`, the work arrays
        cleaned), and an avalanche past :attr:`max_work` ends with ``TOO_MUCH_WORK``."""
        ints = self.ints
        ints[I_QUOTA] = self.PAUSE_WORK
        ints[I_LIMIT] = self.work_limit
        while True:
            status = run_with_fft(call, self.op, sigma, self.deps, self._pending, entry=entry)
            self.work = int(ints[I_WORK])
            if status != PAUSED:
                return status
            if self.watch is not None and self.watch(int(ints[I_EVENTS]), int(ints[I_M])):
                self._abandon()
                raise AvalancheStopped(int(ints[I_EVENTS]), int(ints[I_M]))
            if self.work > self.max_work:
                return TOO_MUCH_WORK
            ints[I_QUOTA] = self.work + self.PAUSE_WORK
            entry = 2

    def _abandon(self):
        """Leave the work arrays as an avalanche's end does (the caller puts the state back)."""
        ints = self.ints
        self.kpos[self.klist[: ints[I_NK]]] = -1
        self.cpos[self.cand[: ints[I_NC]]] = -1
        self.tflag[self.touched[: ints[I_NT]]] = 0
        self.deps[:] = 0

    def _call(self, sigma, thr, thr_arr, active, eps, *drive):
        """The compiled loop as a function of its entry (``drive``: rate, end time, time span of a segment)."""
        loop = self.loop.avalanche

        def call(entry):
            return loop(sigma, thr, thr_arr, active, eps, self.op.greal3, self.g64, self.g2, self.q, self.alist,
                        self.sa, self.klist, self.kpos, self.kc, self.P, self.cand, self.cpos, self.touched,
                        self.tflag, self.amt, self.deps, self.tau_on, self.tau_off, self.budget, self.p_renew,
                        self.rng, self.fft_threshold, self.max_events, *self.kept, entry, self.ints, self.flts,
                        *drive)
        return call

    def _pending(self):
        """The sites whose pending strain a sync left in ``deps`` for the FFT (K; already in ``eps``)."""
        return self.klist[: self.ints[I_NK]]

    def _finish(self):
        """Clear the touched flags, add this call's counters to :attr:`counts`; return (size, events, time,
        touched sites)."""
        ints, flts = self.ints, self.flts
        nt = int(ints[I_NT])
        self.tflag[self.touched[:nt]] = 0
        for name, slot in zip(self.COUNTS, self._SLOTS, strict=True):
            self.counts[name] += int(ints[slot])
        return float(flts[F_SIZE]), int(ints[I_EVENTS]), float(flts[F_T]), nt

    def segment(self, sigma, thr, active, eps, rate: float, duration: float, tspan: float, thr_arr=None):
        """Run the dynamics exactly for ``duration`` units of time from the current active sites, with every
        stress driven at ``rate`` (γ̇ ≥ 0; a sync at least every ``tspan``, finite when γ̇ > 0); the sites
        active at the end stay active. Stops early when γ̇ = 0 and no site is active or unstable (arrest).

        Returns ``(status, size, events, time, n_sites, loaded)``: as :meth:`run`, with ``time`` the time
        run (``duration`` unless it arrested) and ``loaded`` the drive added to every stress (γ̇ × time,
        as added in the run's dtype)."""
        if thr_arr is None:
            thr_arr = thr if np.ndim(thr) else np.full(1, thr, dtype=sigma.dtype)
        ints, flts = self.ints, self.flts
        ints[:] = 0
        flts[:] = 0.0
        ints[I_KEEP] = self.keeping
        sites = np.flatnonzero(active)
        m = sites.size
        ints[I_M] = m
        ints[I_NT] = m
        self.alist[:m] = sites
        self.sa[:m] = sigma[sites]
        self.touched[:m] = sites
        self.tflag[sites] = 1
        # entry 1: a sync with nothing pending: K = A, q and the candidates from the current state
        call = self._call(sigma, thr, thr_arr, active, eps, float(rate), float(duration), float(tspan))
        status = self._run(call, sigma, 1)
        # the sites still active stay in K and some sites in the candidate list: leave the lookups clean
        self.kpos[self.klist[: ints[I_NK]]] = -1
        self.cpos[self.cand[: ints[I_NC]]] = -1
        loaded = float(flts[F_LOADED])
        return (status, *self._finish(), loaded)
