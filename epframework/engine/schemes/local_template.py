"""Template of the local exact scheme of the time-stepped (Picard) family (quasistatic avalanches).

The loop of :mod:`epframework.engine.local` (which holds its pieces and explains the method; the
argument for the candidate list is in docs/architecture.md, The local scheme), specialized by
:mod:`epframework.engine.codegen` for the law's renewal: the lines marked ``# law`` and ``# flag`` are
rewritten per law. Onset, relaxation and offset are integrated exactly, as by the exact scheme.
"""
import math

import numpy as np
from numba import njit

from epframework.engine.exact import _coords, _g_at, _stress_now, advance, block_spectrum, budget_time, exponential
from epframework.engine.laws import keep_threshold as law_renew  # law
from epframework.engine.laws import uniform_threshold as law_initial  # law
from epframework.engine.local import (
    DONE,
    NEED_FFT,
    TOO_MANY_EVENTS,
    build_tree,
    flush,
    k_candidate,
    keep_unstable,
    relist,
    watch,
)
from epframework.engine.propagator import threshold_at
from epframework.engine.rng import uniform

RENEW_CHANGES_THRESHOLD = False  # flag
RENEW_KICKS = False  # flag


@njit(cache=True)
def initial_thresholds(p, rng, sigma, thr):
    """Set every threshold, in site order, with the law's initial piece."""
    for i in range(thr.size):
        law_initial(p, rng, i, sigma, thr)


@njit(cache=True)
def _enter_k(w, site):
    """Append ``site`` to K with no pending strain."""
    st = w.st[0]
    nk = st.nk
    w.klist[nk] = site
    w.kpos[site] = nk
    w.kc[nk, 0], w.kc[nk, 1], w.kc[nk, 2] = _coords(site, w.g64.shape[1], w.g64.shape[2])
    w.P[nk] = 0.0
    st.nk = nk + 1


@njit(cache=True)
def _activate(active, w, site, val):
    """``site`` (a candidate) turns on with stress ``val``."""
    st = w.st[0]
    st.activations += 1
    active[site] = 1
    p = w.cpos[site]  # leave the candidate list
    st.nc -= 1
    last = w.cand[st.nc]
    w.cand[p] = last
    w.cpos[last] = p
    w.cpos[site] = -1
    w.alist[st.m] = site
    w.sa[st.m] = val
    st.m += 1
    if w.tflag[site] == 0:
        w.tflag[site] = 1
        w.touched[st.nt] = site
        st.nt += 1
    if w.kpos[site] < 0:
        _enter_k(w, site)


@njit(cache=True)
def _deactivate(sigma, thr, thr_arr, active, w, p_renew, rng):
    """A uniformly chosen active site turns off; the law's renewal runs for it. Returns whether the
    candidate list must be rebuilt (a kick changed the site's pending strain)."""
    st = w.st[0]
    st.deactivations += 1
    a = int(uniform(rng) * st.m)
    j = w.alist[a]
    st.m -= 1
    w.alist[a] = w.alist[st.m]
    w.sa[a] = w.sa[st.m]
    active[j] = 0
    kick = law_renew(p_renew, rng, j, sigma, thr_arr)
    if RENEW_KICKS and kick != 0.0:  # an extra plastic strain of j, at once: pending like any other
        kj = w.kpos[j]
        w.P[kj] += kick
        for a_ in range(st.m):  # the active sites feel it now
            kk = w.kpos[w.alist[a_]]
            w.sa[a_] += kick * _g_at(w.g64, w.kc[kj, 0], w.kc[kj, 1], w.kc[kj, 2], w.kc[kk, 0], w.kc[kk, 1],
                                     w.kc[kk, 2])
        return True
    if w.cpos[j] < 0 and k_candidate(j, sigma, thr, w, st.nk):
        w.cand[st.nc] = j
        w.cpos[j] = st.nc
        st.nc += 1
    return False


@njit(cache=True)
def _propose(sigma, thr, w, lam, vec, c, t, horizon, tau_on, rng, max_events):
    """Thinning: proposals at rate nc/τon until one is accepted or the horizon comes. Returns (time,
    site or −1, its stress; site −2: rejections without end)."""
    st = w.st[0]
    m = st.m
    de = np.zeros(m, np.float64)
    snew = np.empty(m, np.float64)
    tp = t
    while st.nc > 0:
        tp += exponential(rng, tau_on / st.nc)
        if tp >= horizon:
            break
        st.proposals += 1
        i = w.cand[int(uniform(rng) * st.nc)]
        if m > 0:  # the active sites' strain since the interval's start (none active: nothing moves)
            advance(lam, vec, c, None, tp - t, snew, de)
        # σ_i holds the pending far field: a candidate's box was watched when it was listed (engine/local.py)
        val = _stress_now(i, sigma, w.g64, w.kc, w.P, st.nk, w.alist, w.kpos, de, m)
        if val > threshold_at(thr, i):
            return tp, i, val
        if st.proposals > 64 * max_events:
            return tp, -2, 0.0
    return horizon, -1, 0.0


@njit(cache=True)
def _move_active(w, lam, vec, c, tau):
    """Bring the active sites ``tau`` further; their strain goes to P; the budget used grows by its norm."""
    st = w.st[0]
    m = st.m
    de = np.empty(m, np.float64)
    snew = np.empty(m, np.float64)
    advance(lam, vec, c, None, tau, snew, de)
    n2 = 0.0
    for a in range(m):
        w.P[w.kpos[w.alist[a]]] += de[a]
        w.sa[a] = snew[a]
        n2 += de[a] * de[a]
    st.used += math.sqrt(n2)


@njit(cache=True)
def avalanche(sigma, thr, thr_arr, active, eps, w, tau_on, tau_off, budget, kmax, p_renew, rng, fft_threshold,
              max_events, entry):
    """Run the avalanche to its end (entry 0: from the trigger ``w.alist[0]``, already active, with
    ``w.st`` zeroed; entry 1: after the caller added ``G ∗ deps`` to ``sigma`` for a sync of more than
    ``fft_threshold`` sites: after the avalanche's last sync, ``st.final``, it returns ``DONE`` at once).
    Returns ``DONE``, ``NEED_FFT`` (the amounts are in ``w.deps``) or ``TOO_MANY_EVENTS``.

    ``budget``: the strain ``b`` an active site may gain before the candidate list is rebuilt;
    ``kmax``: the most inactive sites K may hold before a sync. ``thr`` is the threshold array, or its uniform value."""
    st = w.st[0]
    if entry == 1 and st.final:  # the FFT of the avalanche's last sync is done: nothing is left
        return DONE
    if entry == 0:
        st.m = 1
        st.nt = 1
        watch(sigma, w.alist[0], w)
        w.sa[0] = float(sigma[w.alist[0]])
        _enter_k(w, w.alist[0])
    build_tree(sigma, thr, w)  # σ changed everywhere: the load, or the FFT of a sync
    relist(sigma, thr, active, w, budget)
    t = st.t
    lam = np.zeros(0, np.float64)
    vec = np.zeros((0, 0), np.float64)
    respec = True
    while True:
        m = st.m
        if m == 0:  # nothing moves: the candidates are exactly the unstable sites
            if keep_unstable(sigma, thr, w) == 0:
                break
            c = np.zeros(0, np.float64)
            t_off = math.inf
            horizon = math.inf
        else:
            if respec:
                lam, vec = block_spectrum(w.g64, w.alist, m)
            c = np.empty(m, np.float64)
            for kk in range(m):
                s = 0.0
                for a in range(m):
                    s += vec[a, kk] * w.sa[a]
                c[kk] = s
            t_off = t + exponential(rng, tau_off / m)
            rest = budget - st.used
            tau_b = budget_time(lam, c, rest, t_off - t) if rest > 0.0 else 0.0
            horizon = t_off if tau_b >= t_off - t else t + tau_b
        t1, site, val = _propose(sigma, thr, w, lam, vec, c, t, horizon, tau_on, rng, max_events)
        if site == -2 or st.events >= max_events:
            st.t = t
            return TOO_MANY_EVENTS
        if m > 0:
            _move_active(w, lam, vec, c, t1 - t)
        t = t1
        st.events += 1
        respec = True
        if site >= 0:  # ---- activation: a new source, or a source whose strain grows again
            _activate(active, w, site, val)
            again = True
        elif horizon == t_off:  # ---- deactivation
            again = _deactivate(sigma, thr, thr_arr, active, w, p_renew, rng) or st.m == 0
        else:  # ---- the strain budget is used up
            st.budget_relists += 1
            respec = False
            again = True
        if st.nk - st.m > kmax and st.m > 0:  # too many frozen sources: move them into σ
            st.t = t
            if flush(sigma, thr, eps, active, w, fft_threshold, True):
                st.final = 0
                return NEED_FFT
            again = True
        if again:
            relist(sigma, thr, active, w, budget)
    st.t = t
    if flush(sigma, thr, eps, active, w, fft_threshold, False):
        st.final = 1
        return NEED_FFT
    return DONE
