"""Stress conservation and the exact invariants of the propagation and of whole runs."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ep_plugins.kernels import Eshelby, QuenchedRandom
from epframework.engine import Propagator
from epframework.simulation import Simulation


def kernel_and_field():
    return st.tuples(
        st.sampled_from(["eshelby2", "eshelby3", "random2"]),
        st.integers(3, 14), st.integers(3, 14), st.integers(2, 6),
        st.floats(0.0, 2.0), st.integers(0, 2**31), st.integers(1, 12),
    )


def build(kind, a, b, c, kappa, seed):
    rng = np.random.default_rng(seed)
    if kind == "eshelby2":
        gq = Eshelby(kappa=kappa).fourier((a, b), rng)
    elif kind == "eshelby3":
        gq = Eshelby(kappa=kappa).fourier((a, b, c), rng)
    else:
        gq = QuenchedRandom(kappa=kappa).fourier((a, b), rng)
    return gq, rng


@settings(max_examples=60, deadline=None)
@given(kernel_and_field())
def test_one_redistribution_step(case):
    kind, a, b, c, kappa, seed, nact = case
    gq, rng = build(kind, a, b, c, kappa, seed)
    op = Propagator(gq)
    n = op.n
    sigma = rng.normal(0.0, 1.0, n)
    sites = rng.choice(n, size=min(nact, n), replace=False)
    amounts = rng.normal(0.0, 0.5, sites.size)
    before = sigma.copy()
    op.apply_columns(sigma, sites, amounts)
    # mean stress drops by exactly κ × plastic strain / N (κ = 0: Σ_i Σ_i conserved)
    assert sigma.sum() - before.sum() == pytest.approx(-kappa * amounts.sum(), abs=1e-11 * n)
    # both exact methods agree to round-off
    deps = np.zeros(n)
    deps[sites] = amounts
    via_fft = before + op.convolve(deps)
    assert np.max(np.abs(via_fft - sigma)) < 1e-12


def test_kappa_zero_conserves_exactly():
    gq = Eshelby(kappa=0.0).fourier((32, 32), None)
    op = Propagator(gq)
    rng = np.random.default_rng(0)
    sigma = rng.normal(size=op.n)
    total = sigma.sum()
    for _ in range(50):
        j = int(rng.integers(op.n))
        op.apply_columns(sigma, [j], [sigma[j] * 0.05])
    assert abs(sigma.sum() - total) < 1e-11


def zero_mode_mask(shape):
    from epframework.lattice import lattice_q2

    q2 = lattice_q2(shape)
    if len(shape) == 2:
        m = ((q2[0] == 0) | (q2[1] == 0))
    else:
        m = (q2[2] == 0) & ((q2[0] * q2[1]) == 0)
    m = np.broadcast_to(m, shape).copy()
    m.flat[0] = False
    return m


@pytest.mark.parametrize("shape,initial", [((16, 12), "iid"), ((16, 16), "compatible"), ((6, 6, 5), "iid")])
@pytest.mark.slow
def test_zero_modes_never_change_during_a_run(make_scene, shape, initial):
    scene = make_scene(shape=shape, avalanches=300, transient=0.0, observables=[])
    scene = scene.model_copy(update={"lattice": scene.lattice.model_copy(update={"initial_stress": initial})})
    sim = Simulation(scene)
    sim.run()
    s0 = np.fft.fftn(sim.state["sigma0"].reshape(shape))
    s1 = np.fft.fftn(sim.state["sigma"].reshape(shape))
    m = zero_mode_mask(shape)
    assert sim.state["eps"].sum() > 1.0  # plastic activity happened
    np.testing.assert_allclose(s1[m], s0[m], atol=1e-9 * np.sqrt(sim.op.n))
    if initial == "compatible":
        assert np.max(np.abs(s0[m])) < 1e-9
    else:
        assert np.max(np.abs(s0[m])) > 1e-3  # i.i.d. stress does load the zero modes (quenched disorder)


def test_stress_equals_initial_plus_load_plus_kernel_times_strain(make_scene):
    """Σ = Σ(0) + γ + G ∗ ε exactly (to round-off) after a run."""
    sim = Simulation(make_scene(shape=(20, 20), avalanches=400, transient=0.0, observables=[]))
    sim.run()
    st_ = sim.state
    rebuilt = st_["sigma0"] + st_.counters["strain"] + sim.op.convolve(st_["eps"])
    assert np.max(np.abs(rebuilt - st_["sigma"])) < 1e-10
    assert np.all(st_["sigma"] <= st_["threshold"])  # stable at the end
    assert not st_["active"].any()
