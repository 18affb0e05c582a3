"""The kernel's near/far split (``epframework/engine/farfield.py``): the bound on the pending far field, near columns
plus one FFT flush against full columns, and the decay of the bound with the patch radius."""
from __future__ import annotations

import numpy as np
from engine_helpers import eshelby_gq
from hypothesis import given, settings
from hypothesis import strategies as st

from epframework.engine import Propagator
from epframework.engine import farfield as ff
from epframework.engine import local as lo
from epframework.engine.propagator import add_column, reflect

SHAPES = [(16, 8), (12, 10), (24, 6), (8, 8, 4), (6, 5, 4), (4, 8, 12), (7, 9), (32, 32), (1, 16), (2, 2)]


def kernel(rng, shape, kind):
    """Eshelby of random κ down to 0, a symmetrized random kernel, or a heavy-tailed random one (quenched-like)."""
    if kind == "eshelby":
        return Propagator(eshelby_gq(shape, float(rng.choice([0.0, 1e-6, rng.uniform(0, 1)]))))
    u = rng.uniform(0, 1, shape) if kind == "symmetrized" else rng.pareto(1.5, shape)
    return Propagator(-(u + reflect(u)) / 2)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), shape=st.sampled_from(SHAPES),
       kind=st.sampled_from(["eshelby", "symmetrized", "quenched"]), radius=st.integers(0, 20),
       nf=st.integers(1, 40))
def test_the_far_sum_at_every_site_is_within_its_bound_and_near_plus_flush_is_full_columns(seed, shape, kind, radius,
                                                                                          nf):
    """For a random list F (sites may repeat, strains of either sign over six decades): at every site, the far
    sum evaluated directly (far_sum) equals full columns minus near columns, and its magnitude is at most
    ``g_R Σ |a|``; after the flush the stress equals the full columns' to round-off."""
    rng = np.random.default_rng(seed)
    op = kernel(rng, shape, kind)
    n = op.n
    sites = rng.integers(0, n, nf)
    amps = rng.normal(size=nf) * 10 ** rng.uniform(-3, 3, nf)
    sigma0 = rng.uniform(0, 1, n)
    full = sigma0.copy()
    for j, a in zip(sites, amps, strict=True):
        add_column(full, op.greal3, int(j), float(a))
    far = ff.FarField(op, radius)
    near = sigma0.copy()
    far.add(near, sites, amps)
    scale = float(np.abs(amps).sum() * np.abs(far.g3).max() + 1.0)
    direct = np.array([far.at(i) for i in range(n)])
    assert np.allclose(near + direct, full, rtol=0, atol=1e-12 * scale)
    assert np.all(np.abs(direct) <= far.bound * (1 + 1e-12) + 1e-300)
    if np.all(far.radii >= (np.array(far.shape3) - 1) // 2) and all(L % 2 for L in far.shape3):
        assert far.g_far == 0.0  # the patch covers an odd lattice: nothing is far
    far.flush(near)
    assert np.allclose(near, full, rtol=0, atol=1e-11 * scale)
    assert far.bound == 0.0 and far.sites.size == 0


def test_the_eshelby_far_bound_decays_as_one_over_r_to_the_dimension():
    """``g_R`` of the Eshelby kernel (κ = 1) at R = 8, 16, 32 in 2D (L = 256) and R = 4, 8 in 3D (L = 32): each
    doubling of R divides it by about 2^d (the kernel's 1/r^d tail), within a factor 1.5."""
    for shape, radii in (((256, 256), (8, 16, 32)), ((32, 32, 32), (4, 8))):
        op = Propagator(eshelby_gq(shape, 1.0))
        g3 = np.ascontiguousarray(op.greal.reshape(ff.pad3(op.shape)))
        g = [ff.far_bound(g3, ff.patch_radii(g3.shape, r)) for r in radii]
        d = len(shape)
        for a, b in zip(g, g[1:], strict=False):
            assert 2 ** d / 1.5 < a / b < 2 ** d * 1.5, (shape, g)


def test_patch_radii_never_wrap_and_refuse_a_negative_radius():
    assert list(ff.patch_radii((16, 7, 1), 100)) == [7, 3, 0]
    m = ff.near_mask((16, 7, 1), ff.patch_radii((16, 7, 1), 100))
    assert m.sum() == 15 * 7 * 1
    try:
        ff.patch_radii((4, 4, 1), -1)
    except ValueError as e:
        assert "≥ 0" in str(e)
    else:
        raise AssertionError("a negative radius was taken")


def watched_mask(w, n):
    """Which sites' σ holds the pending far field (the watched level-1 boxes')."""
    m = np.zeros(n, bool)
    m[lo.watched_sites(w)] = True
    return m


def pending(op, radius, sigma, sites, amounts):
    """A :class:`FarField` with these sources (their near columns added to ``sigma``) and the local scheme's work
    bundle holding the same F and its box-wise bound."""
    from epframework.engine import local as lo

    far = ff.FarField(op, radius)
    far.add(sigma, sites, amounts)
    w, _ = lo.deferring_work(lo.make_work(op), radius, max(len(sites), 1))
    nf = len(sites)
    w.fsites[:nf], w.famps[:nf] = sites, amounts
    w.far[0]["nf"] = nf
    lo.far_add_bounds(w, 0, nf)
    return far, w


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), shape=st.sampled_from(SHAPES),
       kind=st.sampled_from(["eshelby", "symmetrized", "quenched"]), radius=st.integers(0, 12), nf=st.integers(0, 30),
       uniform=st.booleans(), ties=st.booleans(), big=st.booleans())
def test_the_best_first_weakest_site_is_numpys_argmin_of_the_exact_gaps(seed, shape, kind, radius, nf, uniform, ties,
                                                                         big):
    """With F pending, the site of least ``Σth_i − (σ_i + far_i)`` found best first over the local scheme's tree
    (stale σ, the box-wise far bound; ``local.weakest_far``) is numpy's argmin of the exact gaps (first index on
    ties), its gap the same number; stresses of order 1 or 10⁶, uniform or per-site thresholds, ties."""
    rng = np.random.default_rng(seed)
    op = kernel(rng, shape, kind)
    n = op.n
    scale = 1e6 if big else 1.0
    sigma = (rng.integers(0, 4, n) * 0.25 if ties else rng.uniform(0, 1, n)) * scale
    thr = np.full(n, scale) if uniform else rng.uniform(0.8, 1.2, n) * scale
    far, w = pending(op, radius, sigma, rng.integers(0, n, nf), rng.normal(size=nf) * 10 ** rng.uniform(-4, 0, nf) * scale)
    targ = thr.dtype.type(thr[0]) if uniform and seed % 2 else thr  # the loop passes a uniform threshold as its value
    lo.build_tree(sigma, targ, w)
    tol = 1e-12 * (np.abs(sigma).max() + np.abs(thr).max() + far.bound)
    k, xk, evaluated = lo.weakest_far(sigma, targ, w, tol)  # it watches the boxes it reaches: σ there holds far
    held = watched_mask(w, n)
    x = np.array([float(thr[i]) - (float(sigma[i]) + (0.0 if held[i] else far.at(i))) for i in range(n)])
    assert k == int(np.argmin(x)) and xk == x[k]
    assert 1 <= evaluated <= n


def test_the_best_first_search_evaluates_few_sites_when_the_far_bound_is_small():
    """2D L = 64, σ uniform in (0, 1) under a uniform threshold, F of strains 10⁻³: the search evaluates a small
    part of the lattice (the boxes whose minimum is within the bound of the weakest site), not all of it."""
    rng = np.random.default_rng(5)
    op = Propagator(eshelby_gq((64, 64), 1.0))
    sigma = rng.uniform(0, 1, op.n)
    thr = np.ones(op.n)
    far, w = pending(op, 8, sigma, rng.integers(0, op.n, 20), np.full(20, 1e-3))
    lo.build_tree(sigma, thr, w)
    k, _, evaluated = lo.weakest_far(sigma, thr, w, 1e-12)
    held = watched_mask(w, op.n)
    x = thr - sigma - np.array([0.0 if held[i] else far.at(i) for i in range(op.n)])
    assert k == int(np.argmin(x))
    assert evaluated <= op.n // 16, evaluated


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**31), shape=st.sampled_from(SHAPES + [(9, 7), (5, 1, 3), (16, 16), (1, 1)]),
       radius=st.integers(0, 20), dtype=st.sampled_from([np.float32, np.float64]))
def test_a_near_column_adds_the_kernel_on_the_patch_only_to_the_bit(seed, shape, radius, dtype):
    """``add_near_column`` (contiguous runs along the last axis, split where σ's row or the kernel's wraps) adds
    ``a · G(i − j)`` in the run dtype at exactly the sites of the patch, each once, and nothing elsewhere: equal, to
    the bit, to numpy's ``σ + a · G`` on the patch's sites (odd axes, one-site axes, patches as wide as the axis)."""
    rng = np.random.default_rng(seed)
    op = Propagator(eshelby_gq(shape, 1.0), dtype=dtype)
    s3 = ff.pad3(op.shape)
    g3 = np.ascontiguousarray(op.greal.reshape(s3), dtype=dtype)
    radii = ff.patch_radii(s3, radius)
    j = int(rng.integers(0, op.n))
    a = dtype(rng.normal())
    sigma = rng.normal(size=op.n).astype(dtype)
    want = sigma.copy()
    shifted = np.roll(g3, np.unravel_index(j, s3), axis=(0, 1, 2))  # G(i − j) at site i
    mask = np.roll(ff.near_mask(s3, radii), np.unravel_index(j, s3), axis=(0, 1, 2)).ravel()
    want[mask] = sigma[mask] + a * shifted.ravel()[mask]
    ff.add_near_column(sigma, g3, j, a, radii)
    assert np.array_equal(sigma, want)
