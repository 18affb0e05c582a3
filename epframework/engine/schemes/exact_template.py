"""Template of the exact continuous-time scheme of the time-stepped (Picard) family.

The avalanche loop of :mod:`epframework.engine.exact` (which holds its pieces and explains the method;
the argument for the candidate set is in docs/architecture.md, The exact scheme), specialized by
:mod:`epframework.engine.codegen` for the law's renewal: the lines marked ``# law`` and ``# flag`` are
rewritten per law. Onset, relaxation and offset are not called: the scheme integrates them exactly
(rate 1/τon above threshold, ``ε̇ = Σ``, rate 1/τoff), and accepts only those laws.

The loop takes one bundle of arrays, ``w`` (:data:`~epframework.engine.schemes.work.ExactWork`: the
state, the kernel, the work buffers and the named counters, one-element arrays that hold the loop's
state between calls), and ``law`` (:data:`~epframework.engine.schemes.work.ExactLaw`: τon, τoff, the
renewal's parameters). Each part of an event is a helper inlined into :func:`avalanche`.
"""
import math

import numpy as np
from numba import njit

from epframework.engine.exact import (
    _SLACK,
    DONE,
    NEED_FFT,
    TOO_MANY_EVENTS,
    _coords,
    _finish_sync,
    _g_at,
    _k_candidate,
    _relist,
    _stress_now,
    advance,
    block_spectrum,
    budget_time,
    exponential,
)
from epframework.engine.laws import keep_threshold as law_renew  # law
from epframework.engine.laws import uniform_threshold as law_initial  # law
from epframework.engine.propagator import threshold_at
from epframework.engine.rng import uniform
from epframework.engine.schemes.work import ExactLaw, ExactWork  # noqa: F401  (the bundles the loop takes)

RENEW_CHANGES_THRESHOLD = False  # flag
RENEW_KICKS = False  # flag


@njit(cache=True)
def initial_thresholds(p, rng, sigma, thr):
    """Set every threshold, in site order, with the law's initial piece."""
    for i in range(thr.size):
        law_initial(p, rng, i, sigma, thr)


@njit(inline="always", cache=True)
def begin(w, budget, entry, rate, shift):
    """Entry 0: K = {the trigger ``alist[0]``}, its column in ``q``, the candidates; entry 1: a sync
    (after the caller added ``G ∗ deps`` to ``sigma``, or at the start of a segment)."""
    if entry == 0:
        k = w.alist[0]
        w.sa[0] = float(w.sigma[k])
        w.klist[0] = k
        w.kpos[k] = 0
        w.kc[0, 0], w.kc[0, 1], w.kc[0, 2] = _coords(k, w.greal3.shape[1], w.greal3.shape[2])
        w.P[0] = 0.0
        w.nk[0] = 1
        w.pnorm[0] = 0.0
        w.nc[0] = _relist(w, w.alist, 1, (budget * (1.0 + _SLACK)) ** 2, 0, float(w.g64[0, 0, 0]), shift)
        w.columns[0] += 1
    else:
        _finish_sync(w, w.klist, 0, budget, rate, shift)


@njit(inline="always", cache=True)
def eigen_coordinates(w, vec, m, driven, rate):
    """``c = Vᵀ Σ_A`` and ``d = Vᵀ γ̇ 1`` (the drive in the eigenbasis; zeros when not driven)."""
    c = np.empty(m, np.float64)
    d = np.zeros(m, np.float64)
    for kk in range(m):
        s = 0.0
        for a in range(m):
            s += vec[a, kk] * w.sa[a]
        c[kk] = s
        if driven:
            s = 0.0
            for a in range(m):
                s += vec[a, kk]
            d[kk] = rate * s
    return c, d


@njit(inline="always", cache=True)
def horizon_of(w, law, rng, lam, c, d, t, t_sync, m, driven, budget):
    """The next deactivation time ``t_off`` (Poisson clock of rate m/τoff) and the interval's horizon:
    ``t_off``, or sooner when the strain budget would be used up, or the drive's sync ``t_sync``."""
    t_off = t + exponential(rng, law.tau_off / m)
    rest = budget - w.pnorm[0]
    if rest <= 0.0:
        tau_b = 0.0
    elif driven:
        tau_b = budget_time(lam, c, rest, t_off - t, d)
    else:
        tau_b = budget_time(lam, c, rest, t_off - t)
    horizon = t_off if tau_b >= t_off - t else t + tau_b
    if t_sync < horizon:
        horizon = t_sync
    return t_off, horizon


@njit(inline="always", cache=True)
def propose(w, law, rng, lam, vec, c, d, snew, de, t, horizon, driven, rate, max_events):
    """Thinning: proposals at rate nc/τon on the candidates until one is above its threshold at the
    proposal time (its stress evaluated exactly then) or the horizon comes. Returns (site or −1, its
    stress, the proposal time, TOO_MANY_EVENTS after rejections without end or else DONE)."""
    m = w.m[0]
    nc = w.nc[0]
    tp = t
    while nc > 0:
        tp += exponential(rng, law.tau_on / nc)
        if tp >= horizon:
            break
        w.proposals[0] += 1
        i = w.cand[int(uniform(rng) * nc)]
        if driven:
            advance(lam, vec, c, d, tp - t, snew, de)
            val = _stress_now(i, w.sigma, w.g64, w.kc, w.P, w.nk[0], w.alist, w.kpos, de, m,
                              rate * (tp - w.t_last_sync[0]))
        else:
            advance(lam, vec, c, None, tp - t, snew, de)
            val = _stress_now(i, w.sigma, w.g64, w.kc, w.P, w.nk[0], w.alist, w.kpos, de, m)
        if val > threshold_at(w.thr, i):
            return i, val, tp, DONE
        if w.proposals[0] > 64 * max_events:  # rejections without end (no event can come)
            return -1, 0.0, tp, TOO_MANY_EVENTS
    return -1, 0.0, tp, DONE


@njit(inline="always", cache=True)
def bring_active(w, lam, vec, c, d, snew, de, tau, driven):
    """The active sites after a time ``tau``: their stresses ``sa`` and pending strains ``P``, ‖P_K‖₂."""
    m = w.m[0]
    if driven:
        advance(lam, vec, c, d, tau, snew, de)
    else:
        advance(lam, vec, c, None, tau, snew, de)
    pn = 0.0
    for a in range(m):
        w.P[w.kpos[w.alist[a]]] += de[a]
        w.sa[a] = snew[a]
    for kk in range(w.nk[0]):
        pn += w.P[kk] * w.P[kk]
    w.pnorm[0] = math.sqrt(pn)


@njit(inline="always", cache=True)
def activate(w, site, val, budget, shift):
    """``site`` turns on: it leaves the candidates, joins A (and K, with its ``G²`` column in ``q`` and
    the candidates relisted, if it was not in K)."""
    cpos, cand = w.cpos, w.cand
    w.activations[0] += 1
    w.active[site] = 1
    p = cpos[site]  # leave the candidate list
    nc = w.nc[0] - 1
    last = cand[nc]
    cand[p] = last
    cpos[last] = p
    cpos[site] = -1
    w.nc[0] = nc
    m = w.m[0]
    w.alist[m] = site
    w.sa[m] = val
    m += 1
    w.m[0] = m
    if w.tflag[site] == 0:
        w.tflag[site] = 1
        w.touched[w.nt[0]] = site
        w.nt[0] += 1
    if w.kpos[site] < 0:
        nk = w.nk[0]
        w.klist[nk] = site
        w.kpos[site] = nk
        w.kc[nk, 0], w.kc[nk, 1], w.kc[nk, 2] = _coords(site, w.greal3.shape[1], w.greal3.shape[2])
        w.P[nk] = 0.0
        w.nk[0] = nk + 1
        w.nc[0] = _relist(w, w.alist[m - 1:m], 1, (budget * (1.0 + _SLACK)) ** 2, nc, float(w.g64[0, 0, 0]), shift)
        w.columns[0] += 1


@njit(inline="always", cache=True)
def deactivate(w, law, rng, budget, shift):
    """A uniformly chosen active site turns off and is renewed (its kick, if any, pending like any other
    strain); it becomes a candidate if it can be above threshold. Returns whether a sync is due."""
    g64, kc, P, kpos = w.g64, w.kc, w.P, w.kpos
    w.deactivations[0] += 1
    m = w.m[0]
    a = int(uniform(rng) * m)
    j = w.alist[a]
    m -= 1
    w.alist[a] = w.alist[m]
    w.sa[a] = w.sa[m]
    w.m[0] = m
    w.active[j] = 0
    kick = law_renew(law.renew, rng, j, w.sigma, w.thr_arr)
    if RENEW_KICKS and kick != 0.0:  # an extra plastic strain of j, at once: pending like any other
        kj = kpos[j]
        P[kj] += kick
        for a_ in range(m):  # the active sites feel it now
            kk = kpos[w.alist[a_]]
            w.sa[a_] += kick * _g_at(g64, kc[kj, 0], kc[kj, 1], kc[kj, 2], kc[kk, 0], kc[kk, 1], kc[kk, 2])
        pn = 0.0
        for kk in range(w.nk[0]):
            pn += P[kk] * P[kk]
        w.pnorm[0] = math.sqrt(pn)
    if w.cpos[j] < 0 and _k_candidate(j, w.sigma, w.thr, w.q, float(g64[0, 0, 0]), P, kpos,
                                      (budget * (1.0 + _SLACK)) ** 2, shift):
        nc = w.nc[0]
        w.cand[nc] = j
        w.cpos[j] = nc
        w.nc[0] = nc + 1
    return m == 0 or w.pnorm[0] >= budget  # a kick may use up the budget


@njit(inline="always", cache=True)
def sync(w, budget, fft_threshold, rate, shift):
    """Bring every stress up to date: the pending strain ``P_K`` goes to ``eps`` and (real-space
    columns here, or by FFT in the caller: NEED_FFT with the amounts in ``deps``) to ``sigma``; K
    becomes A. Returns NEED_FFT or DONE."""
    w.syncs[0] += 1
    nk = w.nk[0]
    tot = 0.0
    for kk in range(nk):
        a_ = w.sigma.dtype.type(w.P[kk])
        w.amt[kk] = a_
        w.eps[w.klist[kk]] += a_
        tot += a_
    w.size[0] += tot
    if nk > fft_threshold:
        for kk in range(nk):
            w.deps[w.klist[kk]] = w.amt[kk]
        w.fft_syncs[0] += 1
        return NEED_FFT
    csites = w.klist[:nk].copy()
    _finish_sync(w, csites, nk, budget, rate, shift)
    return DONE


@njit(cache=True)
def avalanche(w, law, rng, budget, fft_threshold, max_events, entry, rate=0.0, t_end=math.inf, tspan=math.inf):
    """Run (entry 0: start at the trigger site ``alist[0]``, already active; entry 1: continue after
    the caller added ``G ∗ deps`` to ``sigma`` for a sync, or start a segment from the active sites
    ``alist[:w.m]`` with their stresses in ``sa``) the avalanche to its end, exactly.

    Time-driven segments: every stress is driven at ``rate`` (γ̇ ≥ 0), the run stops at time ``t_end``
    (after a sync; the active sites stay active), and a sync comes at least every ``tspan`` (finite
    when γ̇ > 0). It also stops, before ``t_end``, when no site is active or can become so (γ̇ = 0:
    arrested). The defaults (γ̇ = 0, no end, no span) are the quasistatic avalanche.

    ``w``: ``sigma`` (run dtype); ``thr``: per-site thresholds (array) or a uniform scalar; ``eps``:
    plastic strain (float64); ``greal3``: real-space kernel (run dtype, padded to 3-d); ``g64``: the same
    in float64 (block spectra and exact evaluations); ``g2_3``: ``G²`` with its self term 0 (float64);
    ``thr_arr``: the threshold array (the law's renewal writes it; ``thr`` is that array, or its value
    when it is uniform and never written). A sync whose pending strain spans more than
    ``fft_threshold`` sites returns ``NEED_FFT`` with the amounts in ``deps`` (run dtype; already added
    to ``eps``): the caller adds ``G ∗ deps`` to ``sigma``, zeroes ``deps`` and calls again with entry
    1. Returns ``DONE`` or ``TOO_MANY_EVENTS``.
    """
    driven = rate != 0.0
    shift = rate * tspan if driven else 0.0  # the drive's largest increase between two syncs
    begin(w, budget, entry, rate, shift)
    lam = np.zeros(0, np.float64)
    vec = np.zeros((0, 0), np.float64)
    respec = True  # the active set changed: its block's spectrum is needed anew
    while True:
        t = w.t[0]
        if t >= t_end:
            break  # the segment's end (synced there)
        # ---- interval data for the current active set
        t_sync = min(w.t_last_sync[0] + tspan, t_end)  # the drive's next sync (∞ for an avalanche)
        m = w.m[0]
        if m > 0:
            if respec:
                lam, vec = block_spectrum(w.g64, w.alist, m)
            c, d = eigen_coordinates(w, vec, m, driven, rate)
            t_off, horizon = horizon_of(w, law, rng, lam, c, d, t, t_sync, m, driven, budget)
        else:
            c = np.zeros(0, np.float64)
            d = np.zeros(0, np.float64)
            t_off = math.inf
            horizon = t_sync
            if w.nc[0] == 0 and not driven:
                break  # no active site, nothing unstable: the avalanche is over (a segment: arrested)
        de = np.zeros(m, np.float64)
        snew = np.empty(m, np.float64)
        site, val, tp, status = propose(w, law, rng, lam, vec, c, d, snew, de, t, horizon, driven, rate, max_events)
        if status != DONE or w.events[0] >= max_events:  # stop before this event: the state is the last one's
            return TOO_MANY_EVENTS
        t1 = tp if site >= 0 else horizon
        if m > 0:  # ---- bring the active sites to t1
            bring_active(w, lam, vec, c, d, snew, de, t1 - t, driven)
        w.t[0] = t1
        w.events[0] += 1
        do_sync = False
        respec = True
        if site >= 0:
            activate(w, site, val, budget, shift)
        elif horizon == t_off:
            do_sync = deactivate(w, law, rng, budget, shift)
        else:  # ---- the strain budget is used up, or the drive's sync (or the segment's end) is due
            w.budget_syncs[0] += 1
            do_sync = True
            respec = False  # same active set, same block
        if do_sync and sync(w, budget, fft_threshold, rate, shift) == NEED_FFT:
            return NEED_FFT
    return DONE
