"""Kernel sign and sums for every lattice kernel plugin, on random shapes (odd, even, non-square)."""
import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from epframework.engine import Propagator
from epframework.errors import RunError
from epframework.lattice import lattice_q2
from epframework.registry import get_registry

REG = get_registry()
FOURIER_KERNELS = {n: c for n, c in REG.plugins("kernel").items() if hasattr(c, "fourier")}
DIMS = {"eshelby": (2, 3), "eshelby_symmetrized": (3,), "eshelby_cubic": (3,), "quenched_random": (1, 2, 3), "eshelby_normalized": (2, 3)}


def shapes(d):
    side = st.integers(2, 12) if d == 3 else st.integers(2, 40)
    return st.tuples(*[side] * d)


def kernel_cases():
    return st.sampled_from(sorted(FOURIER_KERNELS)).flatmap(
        lambda n: st.tuples(st.just(n), st.sampled_from(DIMS[n]).flatmap(shapes), st.floats(0.0, 3.0), st.integers(0, 2**31))
    )


def test_every_kernel_plugin_is_covered():
    assert set(FOURIER_KERNELS) <= set(DIMS), "add the new kernel's dimensions to DIMS"


@settings(max_examples=60, deadline=None)
@given(kernel_cases())
def test_sign_and_sums(case):
    name, shape, kappa, seed = case
    k = FOURIER_KERNELS[name](kappa=kappa)
    gq = k.fourier(shape, np.random.default_rng(seed))
    assert gq.shape == shape and np.all(np.isfinite(gq))
    assert np.all(gq <= 0.0), "a positive mode grows exponentially"
    assert gq.flat[0] == -kappa
    greal_c = np.fft.ifftn(gq)
    assert np.max(np.abs(greal_c.imag)) < 1e-12, "real-space kernel must be real"
    g = greal_c.real
    assert g.sum() == pytest.approx(-kappa, abs=1e-10)  # Σ_j G_ij = G_{q=0}
    op = Propagator(gq)
    assert op.g0 == pytest.approx(-g.flat[0])
    assert op.kappa == kappa
    if np.any(gq.reshape(-1)[1:] < 0):
        assert op.g0 > 0, "G_ii = −g0 < 0: an active site relaxes its own stress"


@settings(max_examples=30, deadline=None)
@given(shapes(2), st.floats(0.0, 2.0))
def test_eshelby_2d_zero_modes(shape, kappa):
    gq = FOURIER_KERNELS["eshelby"](kappa=kappa).fourier(shape, None)
    qx2, qy2 = lattice_q2(shape)
    zero = ((qx2 == 0) | (qy2 == 0)) & ((qx2 + qy2) > 0)
    assert np.all(gq[zero] == 0.0)
    assert np.all(gq[~zero].reshape(-1)[1:] < 0.0)
    # the 2D formula itself: the diagonal qx = qy gives −1
    if shape[0] == shape[1]:
        d = np.arange(1, shape[0])
        assert np.allclose(gq[d, d], -1.0)


@settings(max_examples=20, deadline=None)
@given(shapes(3))
def test_eshelby_3d_zero_modes_and_2d_limit(shape):
    gq = FOURIER_KERNELS["eshelby"](kappa=1.0).fourier(shape, None)
    qx2, qy2, qz2 = lattice_q2(shape)
    zero = (qz2 == 0) & ((qx2 * qy2) == 0) & ((qx2 + qy2) > 0)
    zero = np.broadcast_to(zero, shape)
    assert np.all(gq[zero] == 0.0)
    # at qz = 0 the 3D kernel reduces to the 2D one
    g2 = FOURIER_KERNELS["eshelby"](kappa=1.0).fourier(shape[:2], None)
    assert np.allclose(gq[:, :, 0], g2)


def _permutation_symmetric(name: str, n: int, kappa: float = 1.0):
    """The kernel ``name`` on an n³ lattice, checked symmetric under every permutation of the axes."""
    cube = (n, n, n)
    g = FOURIER_KERNELS[name](kappa=kappa).fourier(cube, None)
    for perm in itertools.permutations(range(3)):
        assert np.allclose(g, np.transpose(g, perm))
    return cube, g


@settings(max_examples=20, deadline=None)
@given(shapes(3))
def test_symmetrized_is_permutation_symmetric(shape):
    cube, g = _permutation_symmetric("eshelby_symmetrized", min(shape))
    g3 = FOURIER_KERNELS["eshelby"](kappa=1.0).fourier(cube, None)
    avg = (g3 + np.transpose(g3, (2, 1, 0)) + np.transpose(g3, (0, 2, 1))) / 3.0
    assert np.allclose(g.reshape(-1)[1:], avg.reshape(-1)[1:])


@settings(max_examples=20, deadline=None)
@given(shapes(3))
def test_cubic_kernel_symmetric_with_soft_axes(shape):
    """The second symmetrization: permutation symmetric, zero exactly on the three axes of q-space (a
    superset of the 3D Eshelby kernel's soft lines), −1 on the diagonals, 3/4 of the 2D kernel at qz = 0."""
    n = min(shape)
    _, g = _permutation_symmetric("eshelby_cubic", n, kappa=0.5)
    gq = FOURIER_KERNELS["eshelby_cubic"](kappa=0.5).fourier(shape, None)
    qx2, qy2, qz2 = np.broadcast_arrays(*lattice_q2(shape))
    nonzero = (qx2 > 0).astype(int) + (qy2 > 0) + (qz2 > 0)
    assert np.all(gq[nonzero == 1] == 0.0)
    assert np.all(gq[nonzero >= 2] < 0.0) and np.all(gq >= -1.0 - 1e-12)
    g3 = FOURIER_KERNELS["eshelby"](kappa=1.0).fourier(shape, None)
    assert np.all(gq[(g3 == 0.0) & (nonzero > 0)] == 0.0), "every soft mode of the 3D kernel stays soft"
    d = np.arange(1, n)
    assert np.allclose(g[d, d, d], -1.0)
    g2 = FOURIER_KERNELS["eshelby"](kappa=1.0).fourier(shape[:2], None)
    assert np.allclose(gq[:, :, 0].reshape(-1)[1:], 0.75 * g2.reshape(-1)[1:])


def test_quenched_random_is_uniform_and_seeded():
    k = FOURIER_KERNELS["quenched_random"](kappa=1.0)
    g = k.fourier((64, 64), np.random.default_rng(3))
    vals = -g.reshape(-1)[1:]
    assert vals.min() >= 0 and vals.max() <= 1
    assert abs(vals.mean() - 0.5) < 0.02
    assert np.array_equal(g, k.fourier((64, 64), np.random.default_rng(3)))
    assert not np.array_equal(g, k.fourier((64, 64), np.random.default_rng(4)))


def test_positive_mode_is_refused():
    gq = FOURIER_KERNELS["eshelby"](kappa=1.0).fourier((8, 8), None)
    gq[2, 3] = gq[6, 5] = 0.1
    with pytest.raises(RunError, match="positive Fourier mode"):
        Propagator(gq)


def test_asymmetric_kernel_is_refused():
    gq = -np.ones((8, 8))
    gq[1, 2] = -0.5
    with pytest.raises(RunError, match="not symmetric"):
        Propagator(gq)
