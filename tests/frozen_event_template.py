"""Frozen copy of the event-driven scheme's template as it was before the unstable-site scan was fused
into the column's pass (one column pass, then one scan of the lattice, per failure): the reference the
fused loop must reproduce bit for bit for every law, kicks and threshold redraws included
(tests/test_event_driven.py). Not to be edited.

The lines marked ``# law`` and ``# flag`` are rewritten by :mod:`epframework.engine.codegen` for each
law; everything else is the scheme, shared by every law of the event-driven family.
"""
from numba import njit

from epframework.engine.laws import abs_excess as law_excess  # law
from epframework.engine.laws import abs_unstable as law_unstable  # law
from epframework.engine.laws import noisy_drop as law_drop  # law
from epframework.engine.laws import normal_threshold as law_initial  # law
from epframework.engine.laws import normal_threshold as law_renew  # law
from epframework.engine.propagator import add_column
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
def fail(i, a, p_renew, rng, sigma, thr, eps, greal3):
    """Site ``i`` releases ``a``: ``ε_i += a``, ``Σ += a G(· − i)``, then its renewal (and the renewal's
    extra plastic strain, propagated the same way); returns the plastic strain added."""
    eps[i] += a
    add_column(sigma, greal3, i, a)
    k = law_renew(p_renew, rng, i, sigma, thr)
    if RENEW_KICKS and k != 0.0:
        b = greal3.dtype.type(k)
        eps[i] += b
        add_column(sigma, greal3, i, b)
        return a + b
    return a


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

    ints: V_FAILURES, V_TOUCHED, V_STEPS (failures for RANDOM/EXTREMAL, sweeps for
    SYNCHRONOUS); acc: V_SIZE (Σ dσ) (engine/slots.py). Returns 0 (stable) or 2 (max_steps reached).
    """
    failures = 0
    nt = 0
    steps = 0
    size = 0.0
    if trigger >= 0:
        a = greal3.dtype.type(law_drop(p_drop, rng, sigma[trigger], thr[trigger]))
        size += fail(trigger, a, p_renew, rng, sigma, thr, eps, greal3)
        failures += 1
        steps += 1
        nt = touch(trigger, touched, tflag, nt)
    status = 0
    while True:
        nc = scan(p_unstable, sigma, thr, cand)
        if nc == 0:
            break
        if steps >= max_steps:
            status = 2
            break
        if order == SYNCHRONOUS:
            for m in range(nc):
                i = cand[m]
                amt[m] = greal3.dtype.type(law_drop(p_drop, rng, sigma[i], thr[i]))
            for m in range(nc):
                i = cand[m]
                k = law_renew(p_renew, rng, i, sigma, thr)
                if RENEW_KICKS:
                    amt[m] += k
            for m in range(nc):
                i = cand[m]
                a = amt[m]
                eps[i] += a
                add_column(sigma, greal3, i, a)
                size += a
                nt = touch(i, touched, tflag, nt)
            failures += nc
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
            size += fail(i, a, p_renew, rng, sigma, thr, eps, greal3)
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
