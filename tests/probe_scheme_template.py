"""A scheme template written outside the engine (tests/test_laws.py plugs it in): deterministic
relaxation, every site above threshold relaxes with the law's ``relax`` piece until none is left."""
from numba import njit

from epframework.engine.laws import linear_relax as law_relax  # law
from epframework.engine.laws import uniform_threshold as law_initial  # law
from epframework.engine.propagator import add_column


@njit(cache=True)
def initial_thresholds(p, rng, sigma, thr):
    """Set every threshold with the law's initial piece."""
    for i in range(thr.size):
        law_initial(p, rng, i, sigma, thr)


@njit(cache=True)
def avalanche(sigma, thr, eps, greal3, dt, p_relax, trigger, max_steps, out):
    """Relax the trigger once, then every site above threshold by ``relax(Σ_i, dt)`` per step
    (sequentially) until none is left."""
    a = greal3.dtype.type(law_relax(p_relax, sigma[trigger], dt))
    eps[trigger] += a
    size = a + 0.0
    add_column(sigma, greal3, trigger, a)
    steps = 1
    while steps < max_steps:
        moved = False
        for i in range(sigma.size):
            if sigma[i] > thr[i]:
                a = greal3.dtype.type(law_relax(p_relax, sigma[i], dt))
                eps[i] += a
                size += a
                add_column(sigma, greal3, i, a)
                moved = True
        if not moved:
            break
        steps += 1
    out[0] = size
    return steps
