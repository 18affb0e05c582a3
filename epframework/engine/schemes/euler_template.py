"""Template of the Euler scheme of the time-stepped family: forward-Euler avalanche with stochastic switching.

The lines marked ``# law`` and ``# flag`` are rewritten by :mod:`epframework.engine.codegen` for each
law; everything else is the scheme, shared by every law of the time-stepped family.
"""
from numba import njit

from epframework.engine.laws import delayed_onset as law_onset  # law
from epframework.engine.laws import keep_threshold as law_renew  # law
from epframework.engine.laws import linear_relax as law_relax  # law
from epframework.engine.laws import rate_offset as law_offset  # law
from epframework.engine.laws import uniform_threshold as law_initial  # law
from epframework.engine.propagator import add_column, add_columns_scan, scan_unstable, threshold_at
from epframework.engine.slots import (
    E_ACTIVE,
    E_CALL_STEPS,
    E_CAND,
    E_COLUMNS,
    E_DONE,
    E_FFT_STEPS,
    E_LOADED,
    E_QUOTA,
    E_SIZE,
    E_STEPS,
    E_TOUCHED,
)
from epframework.engine.two_sided import add_columns_scan_two_sided, scan_unstable_two_sided, unstable_two_sided

ONSET_EVERY_SITE = False  # flag
ONSET_TWO_SIDED = False  # flag
RENEW_CHANGES_THRESHOLD = False  # flag
RENEW_KICKS = False  # flag


@njit(cache=True)
def initial_thresholds(p, rng, sigma, thr):
    """Set every threshold, in site order, with the law's initial piece."""
    for i in range(thr.size):
        law_initial(p, rng, i, sigma, thr)


@njit(inline="always", cache=True)
def unstable(s, thr, lo, i):
    """Whether site ``i`` of stress ``s`` is beyond its threshold: ``s > thr_i``, or (two-sided law)
    ``s < −lo_i`` too."""
    if ONSET_TWO_SIDED:
        return unstable_two_sided(s, thr, lo, i)
    return s > threshold_at(thr, i)


@njit(inline="always", cache=True)
def scan(sigma, thr, lo, cand):
    """List the unstable sites into ``cand`` (increasing order); return the count."""
    if ONSET_TWO_SIDED:
        return scan_unstable_two_sided(sigma, thr, lo, cand)
    return scan_unstable(sigma, thr, cand)


@njit(inline="always", cache=True)
def stop(i, active, p_renew, rng, sigma, thr_arr, lo, kick_i, kick_a, nk):
    """Site ``i`` stops yielding and is renewed; a renewal's extra plastic strain is queued (``kick_*``).
    A two-sided law whose renewal writes thresholds renews the negative one too (``lo``, the same piece
    called again, after the positive one; what that second call returns is not a kick)."""
    active[i] = 0
    a = law_renew(p_renew, rng, i, sigma, thr_arr)
    if ONSET_TWO_SIDED and RENEW_CHANGES_THRESHOLD:
        law_renew(p_renew, rng, i, sigma, lo)
    if RENEW_KICKS and a != 0.0:
        kick_i[nk] = i
        kick_a[nk] = a
        nk += 1
    return nk


@njit(inline="always", cache=True)
def start(i, active, alist, na, tflag, touched, nt):
    """Site ``i`` starts yielding: listed as active, and as touched by the avalanche if new."""
    active[i] = 1
    alist[na] = i
    na += 1
    if tflag[i] == 0:
        tflag[i] = 1
        touched[nt] = i
        nt += 1
    return na, nt


@njit(inline="always", cache=True)
def relax_active(sigma, thr, lo, eps, deps, alist, amt, cand, greal3, p_relax, dt, fft_threshold, na, nc, cols, size):
    """The step's relaxation: every active site's δε_j = relax(Σ_j) from the stresses at the start of the
    step, added to ε and, as kernel columns, to Σ in one pass that lists the unstable sites into
    ``cand``; or, for more than ``fft_threshold`` active sites, left in ``deps`` for the caller's FFT.
    Returns (whether the FFT is needed, nc, columns, size)."""
    for k in range(na):
        amt[k] = law_relax(p_relax, sigma[alist[k]], dt)
    if na > fft_threshold:
        for k in range(na):
            deps[alist[k]] = amt[k]
        return True, nc, cols, size
    for k in range(na):
        j = alist[k]
        a = amt[k]
        eps[j] += a
        size += a
    if ONSET_TWO_SIDED:
        nc = add_columns_scan_two_sided(sigma, greal3, alist, amt, na, thr, lo, cand)
    else:
        nc = add_columns_scan(sigma, greal3, alist, amt, na, thr, cand)
    return False, nc, cols + na, size


@njit(inline="always", cache=True)
def switch_every_site(sigma, thr, thr_arr, lo, active, alist, aold, nold, touched, tflag, kick_i, kick_a, p_onset,
                      p_offset, p_renew, rng, dt, nt):
    """The switching pass over every site in increasing order (``ONSET_EVERY_SITE``): the active sites of
    ``aold[:nold]`` may stop, every other site may start; the unstable sites are counted on the way.
    Returns (na, nt, nc, kicks queued, renewals)."""
    na = 0
    renewed = 0
    nk = 0
    ka = 0
    nc = 0
    for i in range(sigma.size):
        if ka < nold and aold[ka] == i:
            ka += 1
            if law_offset(p_offset, rng, sigma[i], threshold_at(thr, i), dt):
                nk = stop(i, active, p_renew, rng, sigma, thr_arr, lo, kick_i, kick_a, nk)
                renewed += 1
                if unstable(sigma[i], thr, lo, i):
                    nc += 1
            else:
                alist[na] = i
                na += 1
        else:
            if unstable(sigma[i], thr, lo, i):
                nc += 1
            if law_onset(p_onset, rng, sigma[i], threshold_at(thr, i), dt):
                na, nt = start(i, active, alist, na, tflag, touched, nt)
    return na, nt, nc, nk, renewed


@njit(inline="always", cache=True)
def switch_listed(sigma, thr, thr_arr, lo, active, alist, aold, nold, cand, nc, touched, tflag, kick_i, kick_a,
                  p_onset, p_offset, p_renew, rng, dt, nt):
    """The switching pass over the merge of the (sorted) active list ``aold[:nold]`` and the (sorted)
    unstable list ``cand[:nc]``, in increasing site order: an active site may stop, an unstable one may
    start. Returns (na, nt, kicks queued, renewals)."""
    na = 0
    renewed = 0
    nk = 0
    ka = 0
    kc = 0
    while ka < nold or kc < nc:
        ia = aold[ka] if ka < nold else -1
        ic = cand[kc] if kc < nc else -1
        if ia >= 0 and (ic < 0 or ia <= ic):
            i = ia
            ka += 1
            if ic == ia:
                kc += 1
            if law_offset(p_offset, rng, sigma[i], threshold_at(thr, i), dt):
                nk = stop(i, active, p_renew, rng, sigma, thr_arr, lo, kick_i, kick_a, nk)
                renewed += 1
            else:
                alist[na] = i
                na += 1
        else:
            i = ic
            kc += 1
            if law_onset(p_onset, rng, sigma[i], threshold_at(thr, i), dt):
                na, nt = start(i, active, alist, na, tflag, touched, nt)
    return na, nt, nk, renewed


@njit(inline="always", cache=True)
def add_kicks(sigma, greal3, eps, touched, tflag, kick_i, kick_a, nk, nt, size):
    """The renewals' extra plastic strains queued in the pass: each to ε and, as a kernel column, to Σ;
    its site counts as touched. Returns (nt, size)."""
    for k in range(nk):
        i = kick_i[k]
        a = greal3.dtype.type(kick_a[k])
        eps[i] += a
        size += a
        add_column(sigma, greal3, i, a)
        if tflag[i] == 0:
            tflag[i] = 1
            touched[nt] = i
            nt += 1
    return nt, size


@njit(cache=True, nogil=True)  # nogil: the run's heartbeat thread reports a long avalanche meanwhile
def avalanche(sigma, thr, thr_arr, lo, active, eps, deps, alist, aold, amt, cand, touched, tflag, kick_i, kick_a, greal3,
              dt, p_onset, p_offset, p_relax, p_renew, rng, fft_threshold, max_steps, entry, ints, acc):
    """Forward-Euler avalanche: relax the active sites, propagate, switch; until nothing is active or unstable.

    Per step: every active site j relaxes δε_j = relax(Σ_j) (all amounts from the stresses at the start
    of the step), Σ += G ∗ δε (real-space columns here, in one pass that also lists the sites with
    Σ_i > thr_i into ``cand``; or by FFT in the caller when more than ``fft_threshold`` sites are
    active: status 1, re-entered with entry = 1, which rebuilds ``cand`` by a scan); then the switching
    pass over the active sites and ``cand`` (or every site, ``ONSET_EVERY_SITE``) in increasing site
    order: an active site stops if ``offset`` says so and is renewed (``renew``), an inactive site in
    the pass starts if ``onset`` says so. A step with no active site changes no stress, so ``cand``
    stays valid — unless a renewal changed a threshold or kicked the stress: then the sites are
    scanned again. Ends when no site is active and every Σ_i ≤ thr_i.

    The random draws happen for the same sites in the same order as in a full scan of the lattice.
    ``thr_arr`` is the threshold array (renewals write it); ``thr`` is the same array, or its value when
    every site has the same threshold and the law never changes it (the caller checks both at the start
    of the avalanche; one memory stream less in the column passes, same comparisons). ``lo`` is the
    negative threshold array of a two-sided law (``ONSET_TWO_SIDED``: a site is unstable when Σ_i > thr_i
    or Σ_i < −lo_i; unused otherwise, any array).
    ints: E_ACTIVE, E_TOUCHED, E_STEPS, E_CAND, E_COLUMNS, E_FFT_STEPS; acc: E_SIZE (engine/slots.py). Returns 0 (done),
    1 (propagate by FFT, then re-enter) or 2 (max_steps reached).
    """
    na = ints[E_ACTIVE]
    nt = ints[E_TOUCHED]
    steps = ints[E_STEPS]
    nc = ints[E_CAND]
    cols = ints[E_COLUMNS]
    size = acc[E_SIZE]
    status = 0
    skip_prop = entry == 1
    if skip_prop:
        nc = scan(sigma, thr, lo, cand)
    while True:
        if not skip_prop and na > 0:
            fft, nc, cols, size = relax_active(sigma, thr, lo, eps, deps, alist, amt, cand, greal3, p_relax, dt,
                                               fft_threshold, na, nc, cols, size)
            if fft:
                ints[E_FFT_STEPS] += 1
                status = 1
                break
        skip_prop = False
        steps += 1
        nold = na
        for k in range(nold):
            aold[k] = alist[k]
        if ONSET_EVERY_SITE:
            na, nt, nc, nk, renewed = switch_every_site(sigma, thr, thr_arr, lo, active, alist, aold, nold, touched,
                                                        tflag, kick_i, kick_a, p_onset, p_offset, p_renew, rng, dt, nt)
        else:
            na, nt, nk, renewed = switch_listed(sigma, thr, thr_arr, lo, active, alist, aold, nold, cand, nc, touched,
                                                tflag, kick_i, kick_a, p_onset, p_offset, p_renew, rng, dt, nt)
        if RENEW_KICKS and nk > 0:
            nt, size = add_kicks(sigma, greal3, eps, touched, tflag, kick_i, kick_a, nk, nt, size)
            cols += nk
        if na == 0 and ((RENEW_KICKS and nk > 0) or (RENEW_CHANGES_THRESHOLD and renewed > 0)):
            nc = scan(sigma, thr, lo, cand)  # cand must list the sites above their new thresholds
        if na == 0 and nc == 0:
            break
        if steps >= max_steps:
            status = 2
            break
    ints[E_ACTIVE] = na
    ints[E_TOUCHED] = nt
    ints[E_STEPS] = steps
    ints[E_CAND] = nc
    ints[E_COLUMNS] = cols
    acc[E_SIZE] = size
    return status


@njit(inline="always", cache=True)
def idle_steps(sigma, thr, lo, inc, kmax):
    """Steps of ``inc`` (γ̇ dt) after which no site is beyond a threshold yet, at most ``kmax``, when none is
    now: the least distance to the threshold the drive moves every stress toward, over ``|inc|``, rounded
    down. ``inc > 0``: ``min_i (thr_i − Σ_i)``. ``inc < 0``: ``min_i (Σ_i + lo_i)`` under a two-sided law;
    a one-sided law's stresses move away from their thresholds, so every remaining step is idle."""
    if inc > 0.0:
        x = threshold_at(thr, 0) - sigma[0]
        for i in range(1, sigma.size):
            v = threshold_at(thr, i) - sigma[i]
            if v < x:
                x = v
        q = x / inc
    elif ONSET_TWO_SIDED:
        x = sigma[0] + threshold_at(lo, 0)
        for i in range(1, sigma.size):
            v = sigma[i] + threshold_at(lo, i)
            if v < x:
                x = v
        q = x / -inc
    else:
        return kmax
    return kmax if q >= kmax else int(q)  # compared as floats first: a huge quotient does not overflow the int


@njit(cache=True, nogil=True)
def drive(sigma, thr, thr_arr, lo, active, eps, deps, alist, aold, amt, cand, touched, tflag, kick_i, kick_a, greal3,
          dt, p_onset, p_offset, p_relax, p_renew, rng, fft_threshold, inc, nsteps, entry, ints, acc):
    """``nsteps`` steps of ``dΣ_i/dt = γ̇ + Σ_j G_ij ε̇_j`` (``inc = γ̇ dt``), no separation into avalanches.

    ``inc > 0`` (finite strain rate): each step adds ``inc`` to every stress, then runs one step of
    :func:`avalanche` (relax the active sites from the stresses after the drive, propagate, switch: a
    first-order splitting of the two terms). A step that starts with no active and no unstable site
    is skipped ahead in one addition to the first step at which a site can be beyond a threshold
    (:func:`idle_steps`: the positive one while ``inc > 0``, the negative one of a two-sided law while
    ``inc < 0``; the steps skipped change nothing else, draw nothing), never past the segment's end.
    ``inc == 0`` (imposed stress with a stress-conserving kernel): :func:`avalanche` runs the
    remaining steps at once; when it stops because no site is active or unstable the system has
    arrested (status 3), for nothing changes any more — unless the onset is offered to every site
    (``ONSET_EVERY_SITE``: a rate below threshold), which never arrests and is never skipped ahead.

    ints: the avalanche's slots, E_DONE (steps done in this segment), E_CALL_STEPS (the step limit of the
    current avalanche call) and E_QUOTA (avalanche calls left before a pause, counted down across FFT
    re-entries); acc: E_SIZE (plastic strain), E_LOADED (loaded strain) (engine/slots.py). Returns 2 (segment
    done), 1 (propagate by FFT, then re-enter with entry = 1), 3 (arrested) or 4 (paused: the quota is used up,
    between two steps; with E_QUOTA refilled and re-entered with entry = 0 it goes on as if it had not
    returned, so a caller can look at a stop request meanwhile).
    """
    done = ints[E_DONE]
    one = sigma.dtype.type(inc)
    while done < nsteps:
        if entry != 1:  # (the re-entry after an FFT finishes the step it left)
            if ints[E_QUOTA] <= 0:
                ints[E_DONE] = done
                return 4
            ints[E_QUOTA] -= 1
        if entry == 1:
            e = 1
        else:
            e = 0 if ints[E_ACTIVE] > 0 else 1
            ints[E_STEPS] = 0
            if inc != 0.0:
                if not ONSET_EVERY_SITE and ints[E_ACTIVE] == 0 and scan(sigma, thr, lo, cand) == 0:
                    k = idle_steps(sigma, thr, lo, inc, nsteps - done - 1)
                    if k > 0:
                        add = sigma.dtype.type(k * inc)
                        for i in range(sigma.size):
                            sigma[i] += add
                        acc[E_LOADED] += float(add)
                        done += k
                for i in range(sigma.size):
                    sigma[i] += one
                acc[E_LOADED] += float(one)
                ints[E_CALL_STEPS] = 1
            else:
                ints[E_CALL_STEPS] = nsteps - done
        st = avalanche(sigma, thr, thr_arr, lo, active, eps, deps, alist, aold, amt, cand, touched, tflag, kick_i, kick_a,
                       greal3, dt, p_onset, p_offset, p_relax, p_renew, rng, fft_threshold, ints[E_CALL_STEPS], e, ints, acc)
        entry = 0
        if st == 1:
            ints[E_DONE] = done
            return 1
        done += ints[E_STEPS]
        if st == 0 and inc == 0.0 and not ONSET_EVERY_SITE:  # an onset below threshold never arrests
            ints[E_DONE] = done
            return 3
    ints[E_DONE] = done
    return 2
