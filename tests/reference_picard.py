"""The foundation's Picard avalanche loop (one O(N) switching scan per step, one column pass per
active site), frozen as a reference: the optimized loop in ``ep_plugins.rules`` must reproduce it
bit for bit (same additions in the same order per site, same random draws in the same order)."""
from numba import njit

from epframework.engine import add_column, uniform


@njit(cache=True)
def reference_avalanche(sigma, thr, active, eps, deps, alist, amt, touched, tflag, greal3,
                     dt, p_on, p_off, rng, fft_threshold, max_steps, entry, ints, acc):
    """Forward-Euler avalanche of the Picard model (γ̇ = 0, τ = 1).

    Per step: every active site j relaxes δε_j = Σ_j dt (all amounts from the stresses at the
    start of the step), Σ += G ∗ δε (real-space columns here, or by FFT in the caller when more
    than ``fft_threshold`` sites are active: status NEED_FFT, re-entered with entry = 1); then the
    switching pass: an active site turns off with probability p_off, an inactive site with
    Σ_i > Σth_i turns on with probability p_on. Ends when no site is active and every Σ_i ≤ Σth_i.

    ints = [n_active, n_touched, steps]; acc = [size]. Returns a status code.
    """
    n = sigma.size
    na = ints[0]
    nt = ints[1]
    steps = ints[2]
    size = acc[0]
    skip_prop = entry == 1
    while True:
        if not skip_prop:
            for k in range(na):
                amt[k] = sigma[alist[k]] * dt
            if na > fft_threshold:
                for k in range(na):
                    deps[alist[k]] = amt[k]
                ints[0] = na
                ints[1] = nt
                ints[2] = steps
                acc[0] = size
                return 1
            for k in range(na):
                j = alist[k]
                a = amt[k]
                eps[j] += a
                size += a
                add_column(sigma, greal3, j, a)
        skip_prop = False
        steps += 1
        na = 0
        unstable = False
        for i in range(n):
            if active[i]:
                if uniform(rng) < p_off:
                    active[i] = 0
                    if sigma[i] > thr[i]:
                        unstable = True
                else:
                    alist[na] = i
                    na += 1
            elif sigma[i] > thr[i]:
                unstable = True
                if uniform(rng) < p_on:
                    active[i] = 1
                    alist[na] = i
                    na += 1
                    if tflag[i] == 0:
                        tflag[i] = 1
                        touched[nt] = i
                        nt += 1
        if na == 0 and not unstable:
            status = 0
            break
        if steps >= max_steps:
            status = 2
            break
    ints[0] = na
    ints[1] = nt
    ints[2] = steps
    acc[0] = size
    return status

