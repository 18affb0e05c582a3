"""Law pieces with the mistakes a new plugin author makes (module level, so numba can compile them)."""
from numba import njit


@njit(cache=True)
def writes_thr_undeclared(p, rng, i, sigma, thr):
    thr[i] = 1.5
    return 0.0


@njit(cache=True)
def writes_sigma(p, rng, i, sigma, thr):
    sigma[i] = 0.0
    return 0.0


@njit(cache=True)
def writes_neighbour(p, rng, i, sigma, thr):
    thr[i - 1] = 2.0
    return 0.0


@njit(cache=True)
def kicks_undeclared(p, rng, i, sigma, thr):
    return 0.25


@njit(cache=True)
def three_args(p, rng, i):
    return 0.0


@njit(cache=True)
def does_not_type(p, rng, i, sigma, thr):
    return sigma.nosuchattribute


@njit(cache=True)
def onset_returns_float(p, rng, s, t, dt):
    return 1.0


def plain_python(p, rng, i, sigma, thr):
    return 0.0
