"""The mechanical_noise observable (docs/mechanical_noise.md): exact values, its estimators on
synthetic walks of known Hurst exponent, a short real run, bit-identical resume."""
import h5py
import numpy as np
import pytest
from conftest import picard_scene
from reliability_helpers import ROOT, assert_identical, datasets, small_scene

from ep_plugins.noise import MechanicalNoise, analyse, hill_tail, hurst, spread_sites
from epframework.config import load_scene, validate_scene
from epframework.errors import RunError, SceneError
from epframework.simulation import Simulation, resume_run

NOISE = {"name": "mechanical_noise", "sites": 8}


class Stop(BaseException):
    pass


def run(scene):
    sim = Simulation(validate_scene(scene))
    sim.run()
    return sim


def test_recorded_noise_is_the_kernel_sum_over_other_sites(tmp_path):
    sites = [0, 5, 17, 100, 255]
    sim = run(picard_scene(avalanches=300, path=tmp_path / "r.h5",
                           observables=[{"name": "mechanical_noise", "sites": sites}, {"name": "avalanches"}]))
    st, op = sim.state, sim.op
    eps = st["eps"]
    # Σ_{j≠i} G_ij ε_j, independently: the full convolution minus the self term G_ii ε_i = −g0 ε_i
    exact = op.convolve_exact(eps) - (-op.g0) * eps
    # and directly in real space, from the kernel's real-space array
    g = op.greal.reshape(-1)
    i = sites[2]
    n = eps.size
    shape = op.shape
    ci = np.unravel_index(i, shape)
    direct = sum(g[np.ravel_multi_index(tuple((a - b) % L for a, b, L in zip(ci, np.unravel_index(j, shape), shape, strict=True)), shape)]
                 * eps[j] for j in range(n) if j != i)
    assert abs(direct - exact[i]) < 1e-10
    with h5py.File(tmp_path / "r.h5") as f:
        g5 = f["observables/mechanical_noise"]
        assert g5["sites"][()].tolist() == sites
        last = np.array([g5[f"noise_{k:03d}"][-1] for k in range(len(sites))])
        assert all(g5[f"noise_{k:03d}"].shape == (300,) for k in range(len(sites)))
        mean = g5["lattice_mean"][-1]
    assert np.max(np.abs(last - exact[sites])) < 1e-10 and np.abs(exact[sites]).max() > 1e-3
    assert abs(mean - exact.mean()) < 1e-10


def test_observable_does_not_change_the_run(tmp_path):
    a = run(picard_scene(avalanches=100, path=tmp_path / "a.h5", observables=[{"name": "xmin"}]))
    b = run(picard_scene(avalanches=100, path=tmp_path / "b.h5", observables=[{"name": "xmin"}, NOISE]))
    for k in a.state.arrays:
        assert np.array_equal(a.state[k], b.state[k]), k
    with h5py.File(tmp_path / "a.h5") as fa, h5py.File(tmp_path / "b.h5") as fb:
        assert np.array_equal(fa["observables/xmin/x_min"][()], fb["observables/xmin/x_min"][()])


def test_spread_sites_are_distinct_and_spread():
    for shape, k in (((16, 16), 16), ((64, 64), 16), ((32, 32), 7), ((8, 8, 8), 20), ((4, 4), 16)):
        s = spread_sites(shape, k)
        assert np.unique(s).size == k and s.min() >= 0 and s.max() < np.prod(shape)
    rows, cols = np.unravel_index(spread_sites((64, 64), 16), (64, 64))
    assert np.unique(rows).size == 16 and np.unique(cols).size == 16
    with pytest.raises(RunError, match="mechanical_noise.sites"):
        spread_sites((4, 4), 17)


def test_needs_a_lattice_rule(tmp_path):
    scene = load_scene(ROOT / "configs" / "fig3_gaussian_walk.yaml").model_dump(mode="json")
    scene.update(observables=[{"name": "mechanical_noise"}], output={"path": str(tmp_path / "w.h5")})
    scene["lattice"]["shape"] = [100]
    scene["driver"].update(transient=10, avalanches=10)
    with pytest.raises(SceneError, match="observable.mechanical_noise: needs state 'sigma'"):  # declared state
        run(scene)


def test_site_outside_the_lattice(tmp_path):
    with pytest.raises(RunError, match="outside the lattice"):
        run(picard_scene(avalanches=5, path=tmp_path / "r.h5", observables=[{"name": "mechanical_noise", "sites": [256]}]))


# --------------------------------------------------------------------------- estimators on synthetic walks
def stable(rng, alpha, size):
    """Symmetric α-stable variates (Chambers–Mallows–Stuck)."""
    v = rng.uniform(-np.pi / 2, np.pi / 2, size)
    w = rng.exponential(1.0, size)
    return np.sin(alpha * v) / np.cos(v) ** (1 / alpha) * (np.cos((1 - alpha) * v) / w) ** ((1 - alpha) / alpha)


@pytest.mark.parametrize("alpha", [2.0, 1.7, 1.5])
@pytest.mark.slow
def test_hurst_of_levy_flights_is_one_over_mu(alpha):
    """16 walks of 20 000 steps (α = 2: Brownian, H = 1/2). The median absolute displacement of a
    stable walk scales exactly as k^{1/α}: the estimator has no bias beyond sampling, so it must be
    within 4 of its own block error bars (plus 0.01 for the error bar's own uncertainty, 8 blocks).
    The drift is removed with the sample mean kick, whose error falls as n^{1/α − 1}: slowly near α = 1
    (at α = 1.2 and this length the residual drift biases H by ~0.05, docs/mechanical_noise.md)."""
    rng = np.random.default_rng(int(alpha * 10))
    x = np.cumsum(stable(rng, alpha, (16, 20000)) + 0.3, axis=1)  # with a drift, removed by analyse
    out = analyse(x)
    assert 0 < out["hurst_err"] < 0.03
    assert abs(out["hurst"] - 1 / alpha) < 4 * out["hurst_err"] + 0.01, out
    if alpha < 2:  # the mean square displacement does not see μ (it scales as k for iid kicks)
        assert abs(out["hurst_msd"] - 0.5) < abs(out["hurst"] - 0.5)


def skewed_stable(rng, alpha, size):
    """Totally skewed (β = 1) α-stable variates (Chambers–Mallows–Stuck), 1 < α < 2."""
    v = rng.uniform(-np.pi / 2, np.pi / 2, size)
    w = rng.exponential(1.0, size)
    t = np.tan(np.pi * alpha / 2)
    b = np.arctan(t) / alpha
    return ((1 + t * t) ** (1 / (2 * alpha)) * np.sin(alpha * (v + b)) / np.cos(v) ** (1 / alpha)
            * (np.cos(v - alpha * (v + b)) / w) ** ((1 - alpha) / alpha))


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.slow
def test_hurst_of_a_skewed_levy_flight(seed):
    """One-sided heavy tail compensated by a drift (like the noise: rare large kicks of one sign, the
    mean removed): still H = 1/α. The sample mean of skewed kicks converges more slowly, so the
    tolerance adds 0.04 (the spread seen over seeds, n^{1/α−1} ≈ 0.015 relative drift error)."""
    x = np.cumsum(skewed_stable(np.random.default_rng(seed), 1.5, (16, 20000)), axis=1)
    out = analyse(x)
    assert abs(out["hurst"] - 1 / 1.5) < 4 * out["hurst_err"] + 0.04, out


def test_hill_recovers_a_pareto_tail():
    rng = np.random.default_rng(3)
    mu = 1.5
    x = rng.pareto(mu, 200000) + 1.0  # P(>t) = t^{-μ}, t ≥ 1: exact power law, Hill unbiased
    t = hill_tail(x * rng.choice([-1, 1], x.size))
    assert abs(t["mu"] - mu) < 4 * t["mu_err"]


def test_hurst_without_data():
    assert np.isnan(hurst(np.zeros((2, 5)))["hurst"])
    assert analyse(np.zeros((3, 1))) == {"sites": 3, "count": 1}


# --------------------------------------------------------------------------- a real run and resume
@pytest.mark.slow
def test_short_run_gives_a_superdiffusive_hurst_exponent(tmp_path):
    """2D Picard L = 32, 4000 avalanches: the walk is between Brownian and ballistic (the value at
    larger sizes and its dependence on the lag window: docs/mechanical_noise.md)."""
    p = tmp_path / "r.h5"
    run(picard_scene(shape=(32, 32), avalanches=4000, transient=3.0, path=p, observables=[{"name": "mechanical_noise"}]))
    with h5py.File(p) as f:
        s = MechanicalNoise.summarize(f["observables/mechanical_noise"])
    assert s["sites"] == 16 and s["count"] == 4000
    assert 0.5 < s["hurst"] < 1.0 and 0 < s["hurst_err"] < 0.05
    assert 1.0 < s["kick_tail_mu"] < 2.5


@pytest.mark.slow
def test_resume_is_bit_identical(tmp_path):
    obs = [{"name": "xmin"}, NOISE, {"name": "avalanches"}]
    ref = tmp_path / "ref.h5"
    run(small_scene(ref, observables=obs))
    p = tmp_path / "r.h5"

    def progress(sim):
        if sim.state.counters["avalanches"] == 137:
            raise Stop

    with pytest.raises(Stop):
        Simulation(validate_scene(small_scene(p, observables=obs))).run(progress=progress)
    resume_run(p)
    assert_identical(p, ref)
    assert any(k.startswith("observables/mechanical_noise/noise_") for k in datasets(p))


# --------------------------------------------------------------------------- pinned test sites (lattice.pinned)
PINNED = [3, 100, 201]


@pytest.mark.parametrize("scheme,dtype", [("exact", "float64"), ("euler", "float64"), ("euler", "float32")])
@pytest.mark.slow
def test_pinned_sites_never_yield_and_feel_only_the_kicks(tmp_path, scheme, dtype):
    """A pinned site keeps ε = 0 and threshold +∞; its stress is Σ(0) + γ + Σ_{j≠i} G_ij ε_j exactly, and
    the recorded noise is that sum; the others yield as usual."""
    p = tmp_path / "r.h5"
    scene = picard_scene(avalanches=400, path=p, scheme=scheme, dtype=dtype,
                         observables=[{"name": "mechanical_noise", "sites": "pinned"}, {"name": "avalanches"},
                                      {"name": "distance_histogram"}, {"name": "xmin"}])
    scene["lattice"]["pinned"] = PINNED
    sim = run(scene)
    st, op = sim.state, sim.op
    eps = st["eps"]
    assert np.all(eps[PINNED] == 0.0) and np.all(np.isposinf(st["threshold"][PINNED]))
    assert np.count_nonzero(eps) > 200  # the free sites yielded
    kicks = op.convolve_exact(eps)  # ε_i = 0: the convolution at i is the sum over j ≠ i
    expect = st["sigma0"][PINNED].astype(float) + st.counters["strain"] + kicks[PINNED]
    tol = 1e-10 if dtype == "float64" else 1e-4
    assert np.max(np.abs(st["sigma"][PINNED] - expect)) < tol
    assert np.abs(kicks[PINNED]).max() > 1e-2  # they did feel kicks
    with h5py.File(p) as f:
        g = f["observables/mechanical_noise"]
        assert g["sites"][()].tolist() == PINNED and bool(g.attrs["pinned"])
        last = np.array([g[f"noise_{k:03d}"][-1] for k in range(3)])
        assert np.max(np.abs(last - kicks[PINNED])) < tol
        # P(x): the pinned sites (x = +∞) are neither in a bin nor counted as samples
        assert int(f["observables/distance_histogram/samples"][0]) == 400 * (256 - 3)
        assert np.all(np.isfinite(f["observables/xmin/x_min"][()]))


def test_pinned_count_pins_the_spread_sites(tmp_path):
    p = tmp_path / "r.h5"
    scene = picard_scene(avalanches=50, path=p, observables=[{"name": "mechanical_noise", "sites": "pinned"}])
    scene["lattice"]["pinned"] = 5
    sim = run(scene)
    sites = np.sort(spread_sites((16, 16), 5))
    assert np.all(np.isposinf(sim.state["threshold"][sites]))
    assert np.isfinite(sim.state["threshold"]).sum() == 256 - 5
    with h5py.File(p) as f:
        assert f["observables/mechanical_noise/sites"][()].tolist() == sites.tolist()


@pytest.mark.slow
def test_pinned_run_resumes_bit_identically(tmp_path):
    obs = [{"name": "xmin"}, {"name": "mechanical_noise", "sites": "pinned"}, {"name": "distance_histogram"}]
    ref = tmp_path / "ref.h5"
    sc = small_scene(ref, observables=obs)
    sc["lattice"]["pinned"] = 4
    run(sc)
    p = tmp_path / "r.h5"
    sc = small_scene(p, observables=obs)
    sc["lattice"]["pinned"] = 4

    def progress(sim):
        if sim.state.counters["avalanches"] == 137:
            raise Stop

    with pytest.raises(Stop):
        Simulation(validate_scene(sc)).run(progress=progress)
    resume_run(p)
    assert_identical(p, ref)


@pytest.mark.parametrize("value,message", [
    (True, "pinned"), ([True, 3], "pinned"), (-1, "pinned"), ([3, 3], "distinct"), ([256], "outside the lattice"),
    ([], "empty list"), (256, "at least one site must be free"), (2**70, "pinned"), (1.5, "pinned"),
    ("all", "pinned"), ([-1], "pinned"), (list(range(256)), "at least one site must be free")])
def test_pinned_edges_are_refused_in_one_line(tmp_path, value, message):
    scene = picard_scene(avalanches=5, path=tmp_path / "r.h5")
    scene["lattice"]["pinned"] = value
    with pytest.raises(SceneError, match=message) as e:
        validate_scene(scene)
    assert "\n" not in str(e.value)


def test_pinned_from_a_yaml_file_refuses_a_boolean(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("lattice: {shape: [16, 16], pinned: true}\nkernel: {name: eshelby}\nrule: {name: picard}\n"
                 "driver: {name: quasistatic, avalanches: 5}\n")
    with pytest.raises(SceneError, match="lattice.pinned"):
        load_scene(f)


def test_pinned_needs_a_rule_that_pins(tmp_path):
    scene = load_scene(ROOT / "configs" / "fig3_gaussian_walk.yaml").model_dump(mode="json")
    scene["lattice"]["pinned"] = 2
    scene["output"] = {"path": str(tmp_path / "w.h5")}
    with pytest.raises(SceneError, match="lattice.pinned: rule .* cannot keep sites from yielding; rules that can: .*picard"):
        validate_scene(scene)


def test_noise_on_pinned_sites_needs_pinned_sites(tmp_path):
    with pytest.raises(RunError, match="'pinned' needs pinned sites"):
        run(picard_scene(avalanches=5, path=tmp_path / "r.h5", observables=[{"name": "mechanical_noise", "sites": "pinned"}]))


def test_pinned_sites_never_fail_under_the_event_driven_rule(tmp_path):
    """The event-driven family redraws a threshold at each failure; a pinned site never fails, so its
    threshold stays +∞ and its plastic strain 0."""
    p = tmp_path / "e.h5"
    scene = load_scene(ROOT / "configs" / "event_driven2d.yaml",
                       ["lattice.shape=[16, 16]", "lattice.pinned=[5, 77]", "driver.avalanches=300", f"output.path={p}"])
    sim = Simulation(scene)
    sim.run()
    st = sim.state
    assert np.all(st["eps"][[5, 77]] == 0.0) and np.all(np.isposinf(st["threshold"][[5, 77]]))
    assert st.counters["failures"] > 2 * 256 and np.count_nonzero(st["eps"]) > 200
