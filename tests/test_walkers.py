"""Random-walk and mean-field systems (docs/physics.md, section 3) checked against exact results.

Error bars: walkers of different runs (seeds) are independent, so for the Gaussian walk the spread
of K independent runs gives the error of each bin; near a wall a walker stays for about one step in
a window of width < σ (the walk jumps over it), so counts there are close to Poisson and the Poisson
error is used (histograms every 2 steps to make successive samples nearly independent).
"""
import math

import h5py
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import special, stats

from ep_plugins.walkers import GAUSS, PARETO, TRUNCATED, KickSampler, _Scratch, compiled, free_kicks
from epframework.config import load_scene, validate_scene
from epframework.errors import SceneError
from epframework.simulation import Simulation

ELL = -special.zeta(0.5) / math.sqrt(2.0 * math.pi)  # Milne length / σ = 0.5826


def walker_scene(n, kernel, rule, driver, path, seed=1, hist=None, observables=()):
    h = {"name": "distance_histogram", "log_min": 1e-7, "log_max": 2.0, "bins_per_decade": 10,
         "lin_max": 1.0, "lin_bins": 20}
    h.update(hist or {})
    return validate_scene({"lattice": {"shape": [n]}, "kernel": kernel, "rule": rule, "driver": driver,
                           "observables": [h, {"name": "xmin"}, *observables], "output": {"path": str(path)},
                           "seed": seed})


def run_hist(scene):
    sim = Simulation(scene)
    path = sim.run(force=True)
    with h5py.File(path) as f:
        g = f["observables/distance_histogram"]
        return sim, {k: g[k][()] for k in g}


def lin_density(d):
    e = d["lin_edges"]
    return e, d["lin_counts"] / (d["samples"][0] * np.diff(e))


def counts_below(d, x):
    """Counts of the linear bins below x (x must be a bin edge) and the density there."""
    e = d["lin_edges"]
    k = int(round(x / (e[1] - e[0])))
    assert abs(e[k] - x) < 1e-9 * x
    c = int(d["lin_counts"][:k].sum())
    return c, c / (d["samples"][0] * x)


def bin_avg(f, e, n=101):
    return np.array([f(np.linspace(a, b, n)).mean() for a, b in zip(e[:-1], e[1:], strict=True)])


# --------------------------------------------------------------------------- structure
@pytest.mark.slow
def test_walker_scene_builds_no_lattice_and_no_fft(tmp_path, monkeypatch):
    """A walker scene allocates one array of N values and never builds a Propagator or an FFT plan."""
    import epframework.engine.propagator as prop

    def forbidden(*a, **k):
        raise AssertionError("a walker scene built lattice machinery")

    monkeypatch.setattr(prop.Propagator, "__init__", forbidden)
    monkeypatch.setattr(prop.Propagator, "_make_plan", forbidden)
    if prop.HAVE_PYFFTW:
        import pyfftw

        monkeypatch.setattr(pyfftw, "FFTW", forbidden)
    for name in ("fig3_gaussian_walk", "fig5_walkers_drift", "lin_wyart"):
        scene = load_scene(f"configs/{name}.yaml", ["driver.avalanches=20", "driver.transient=5",
                                                     "lattice.shape=[500]", f"output.path={tmp_path / name}.h5"])
        sim = Simulation(scene)
        sim.build()
        s0 = math.fsum(sim.state["x"])
        sim = Simulation(scene)
        sim.run()
        assert isinstance(sim.op, KickSampler)
        assert set(sim.state.arrays) == {"x"} and sim.state["x"].shape == (500,)
        if name == "lin_wyart":  # the flowing state: unstable sites (x ≤ 0) exist between events; Σ x is exact
            assert abs(math.fsum(sim.state["x"]) - s0) < 1e-9 * 500
        else:
            assert np.all(sim.state["x"] > 0)


@pytest.mark.slow
def test_show_json_reports_the_histogram(tmp_path):
    import json
    import subprocess
    import sys

    out = tmp_path / "w.h5"
    r = subprocess.run([sys.executable, "-m", "epframework.cli", "run", "configs/fig5_walkers_no_drift.yaml", "-q",
                        "--set", "lattice.shape=[300]", "--set", "driver.avalanches=50", "--set", "driver.transient=10",
                        "-o", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([sys.executable, "-m", "epframework.cli", "show", str(out), "--json"], capture_output=True, text=True)
    info = json.loads(r.stdout)
    h = info["observables"]["distance_histogram"]
    assert len(h["log_edges"]) == len(h["P"]) + 1 and sum(h["P"]) > 0
    assert info["observables"]["xmin"]["count"] == 50


# --------------------------------------------------------------------------- kick laws
@settings(max_examples=25, deadline=None)
@given(mu=st.floats(1.02, 1.98), A=st.floats(0.05, 0.9), m=st.floats(2.0, 1e5))
def test_truncated_law_normalization_and_cutoffs(mu, A, m):
    """w(ξ) = (A/M)|ξ|^-(μ+1) on (ξlo, ξup) has total weight 1 − 1/M (the rest is a zero kick)."""
    ks = KickSampler(TRUNCATED, "t", m_n="fixed", mu=mu, A=A)
    up, lo = ks.cutoffs(m)
    weight = 2.0 * A / m * (lo ** -mu - up ** -mu) / mu
    assert weight == pytest.approx(1.0 - 1.0 / m, rel=1e-9)
    x = ks.sample(4000, np.random.default_rng(0), m)
    nz = np.abs(x[x != 0.0])
    assert nz.min() >= lo * (1 - 1e-12) and nz.max() <= up * (1 + 1e-12)


@pytest.mark.parametrize("ks,m", [
    (KickSampler(GAUSS, "g", sigma=0.3), 1.0),
    (KickSampler(PARETO, "p", xi0=0.01, hurst=2 / 3), 1.0),
    (KickSampler(TRUNCATED, "t", m_n="fixed", mu=1.5, A=0.1), 300.0),
    (KickSampler(TRUNCATED, "t", m_n="fixed", mu=1.95, A=0.5), 50.0),
])
@pytest.mark.parametrize("split", [False, True])
def test_compiled_kicks_follow_the_law(ks, m, split):
    """Kicks drawn inside the compiled loop (a walker at 0.5 in a huge box) have the law of the
    sampler: KS test against numpy draws; mean |ξ| against the exact width (PARETO: σ = ξ0/(1−H)).
    Both paths: the fused compiled loop and the split one the rules use (compiled draws, numpy
    ``np.power``, compiled update; 20000 walkers span two chunks)."""
    fn = compiled()
    n = 20000
    x = np.full(n, 0.0)
    x += 1e6
    rng = np.array([11, 22, 33, 44], dtype=np.uint64)
    if split:
        free_kicks(fn, x, ks.kind, ks.derived(m), rng, 0.0, 2e6, _Scratch(n))
    else:
        fn["free_step"](x, ks.kind, ks.derived(m), rng, 0.0, 2e6)
    xi = x - 1e6
    ref = ks.sample(n, np.random.default_rng(1), m)
    assert stats.ks_2samp(xi, ref).pvalue > 1e-3
    if ks.kind != PARETO:  # Pareto with H = 2/3 has infinite variance: mean |ξ| converges too slowly
        a = np.abs(xi)
        assert abs(a.mean() - ks.width(m)) < 5 * a.std() / math.sqrt(n)
    else:
        assert np.median(np.abs(xi)) == pytest.approx(0.01 * 2 ** (2 / 3), rel=0.05)  # ξ0 (1/2)^-H


# --------------------------------------------------------------------------- Gaussian walk
def gaussian_runs(tmp_path, sigma, walkers, steps, transient, runs, hist):
    out = []
    for seed in range(runs):
        sc = walker_scene(walkers, {"name": "gaussian_kicks", "sigma": sigma}, {"name": "reinject_uniform"},
                          {"name": "free_walk", "transient": transient, "avalanches": steps},
                          tmp_path / f"g{sigma}_{seed}.h5", seed=seed, hist=hist)
        out.append(run_hist(sc)[1])
    return out


@pytest.mark.slow
def test_gaussian_walk_finite_step_formula(tmp_path):
    """σ = 0.05: in the bulk [4σ, 1−4σ] P(x) = a (x+ℓ)(1+ℓ−x); the fitted ℓ/σ agrees with the
    Milne length 0.5826 within 3 error bars (error: spread over 4 independent runs of 10⁴ walkers ×
    1500 steps after 600, ≈ 7 relaxation times 2/(π²σ²)); the continuum (ℓ = 0) is excluded.
    The amplitude a is fitted because the formula's normalization ∫₀¹ misses the wall layer, an O(σ²)
    effect (0.2 % at σ = 0.05, larger than the statistical error of the bins)."""
    s = 0.05
    ds = gaussian_runs(tmp_path, s, 10000, 1500, 600, 4, {"lin_max": 1.0, "lin_bins": 20, "every": 5})
    ells = []
    for d in ds:
        e, p = lin_density(d)
        sel = (e[:-1] >= 0.2 - 1e-9) & (e[1:] <= 0.8 + 1e-9)
        g = bin_avg(lambda u: u * (1 - u), e)[sel]
        (a, b), *_ = np.linalg.lstsq(np.vstack([g, np.ones_like(g)]).T, p[sel], rcond=None)
        ells.append((-1 + math.sqrt(1 + 4 * b / a)) / 2 / s)  # b/a = ℓ + ℓ²
    ells = np.array(ells)
    m, err = ells.mean(), ells.std(ddof=1) / math.sqrt(len(ells))
    assert abs(m - ELL) < 3 * err + 0.005, (m, err, ells)
    assert m > 10 * err  # ℓ = 0 (continuum) is excluded
    # and the formula itself, normalization included, is within 0.6 % of every bulk bin
    e, p = lin_density({k: sum(d[k] for d in ds) if k.endswith("counts") or k == "samples" else ds[0][k] for k in ds[0]})
    ell = ELL * s
    fin = bin_avg(lambda u: (u + ell) * (1 + ell - u) / (1 / 6 + ell + ell ** 2), e)
    sel = (e[:-1] >= 0.2 - 1e-9) & (e[1:] <= 0.8 + 1e-9)
    assert np.max(np.abs(p[sel] / fin[sel] - 1)) < 0.006


@pytest.mark.slow
def test_gaussian_walk_continuum_limit(tmp_path):
    """σ = 0.01 (ℓ = 0.0058): P(x) in the bulk is within 2.5 % of 6x(1−x) (the finite-step shift is
    1.1 %; 20 000 walkers × 4000 steps after 10 000 ≈ 5 relaxation times: the spread of a bin over seeds
    is ≈ 0.5 %, measured with 4 seeds — successive histograms are correlated over a relaxation time, so
    with 5000 walkers it was ≈ 1.2 %, not the Poisson 0.7 %, and the check failed for some seeds), and
    much closer than at σ = 0.1 (where the formula predicts 9 % below at x = 1/2, seen clearly)."""
    dev = {}
    for s, walkers, steps, tr in ((0.01, 20000, 4000, 10000), (0.1, 5000, 1000, 300)):
        d = gaussian_runs(tmp_path, s, walkers, steps, tr, 1, {"lin_max": 1.0, "lin_bins": 10, "every": 4})[0]
        e, p = lin_density(d)
        sel = (e[:-1] >= 0.2 - 1e-9) & (e[1:] <= 0.8 + 1e-9)
        cont = bin_avg(lambda u: 6 * u * (1 - u), e)
        dev[s] = np.max(np.abs(p[sel] / cont[sel] - 1))
    assert dev[0.01] < 0.025, dev
    assert dev[0.1] > 0.06 and dev[0.1] > 3 * dev[0.01], dev


@pytest.mark.slow
def test_gaussian_walk_p0_over_sigma_is_constant(tmp_path):
    """P0 = density in x < σ/4 over a decade of σ (0.01, 0.03, 0.1). Near the wall P(x) = A σ m(x/σ)
    (the Milne problem), A the bulk slope at the wall, A = 6(1+ℓ)/(1+6ℓ+6ℓ²) from the finite-step
    formula: P0/(σ A) is constant within 3 Poisson error bars. Raw P0/σ drifts by that known factor
    (23 % at σ = 0.1), which the check divides out; the constant is near m(0) = 1/√2."""
    ratios = []
    for s, walkers, steps, tr in ((0.01, 5000, 8000, 8000), (0.03, 5000, 3000, 1500), (0.1, 5000, 1500, 300)):
        d = gaussian_runs(tmp_path, s, walkers, steps, tr, 1, {"lin_max": 1.0, "lin_bins": 40000, "every": 2})[0]
        c, p0 = counts_below(d, s / 4)
        ell = ELL * s
        slope = 6 * (1 + ell) / (1 + 6 * ell + 6 * ell ** 2)
        ratios.append((p0 / (s * slope), p0 / (s * slope) / math.sqrt(c)))
    r = np.array(ratios)
    mean = np.average(r[:, 0], weights=r[:, 1] ** -2)
    assert np.all(np.abs(r[:, 0] - mean) < 3 * r[:, 1]), r
    assert 0.6 < mean < 0.85, r


@pytest.mark.slow
def test_gaussian_walk_sigma_1e4_plateau_resolved(tmp_path):
    """Hard case σ = 1e-4: bins of 5e-6 (linear, 20 below σ) resolve the plateau: the density in
    [0, σ/4] and in [σ/4, σ/2] agree within 4 Poisson errors. The bulk would need ~10⁸ steps to relax
    (2/(π²σ²)); the wall layer is in local equilibrium after ~(x/σ)² steps, so steps 3–42 after a
    uniform start (10⁶ walkers; wall density ~ 1/√t) show the plateau; the bulk is not tested."""
    sc = walker_scene(1_000_000, {"name": "gaussian_kicks", "sigma": 1e-4}, {"name": "reinject_uniform"},
                      {"name": "free_walk", "transient": 2, "avalanches": 40}, tmp_path / "s4.h5",
                      hist={"lin_max": 1.0, "lin_bins": 200000, "every": 1})
    d = run_hist(sc)[1]
    c1, p1 = counts_below(d, 2.5e-5)
    c2, p2 = counts_below(d, 5e-5)
    c2, p2 = c2 - c1, (p2 * 2 - p1)
    assert c1 > 80 and c2 > 80
    assert abs(p1 - p2) < 4 * math.hypot(p1 / math.sqrt(c1), p2 / math.sqrt(c2)), (p1, p2, c1, c2)


# --------------------------------------------------------------------------- heavy-tailed walk
def heavy_run(tmp_path, xi0, walkers, steps, transient, hist, hurst=2 / 3):
    sc = walker_scene(walkers, {"name": "heavy_tailed_kicks", "hurst": hurst, "xi0": xi0}, {"name": "reinject_uniform"},
                      {"name": "free_walk", "transient": transient, "avalanches": steps}, tmp_path / f"h{xi0}.h5", hist=hist)
    return run_hist(sc)[1]


@pytest.mark.slow
def test_heavy_tailed_walk_p0_exponent(tmp_path):
    """H = 2/3: P0 (density in x < σ/2) against σ = ξ0/(1−H) = 0.002, 0.0063, 0.02 (a decade); the
    weighted fit of log(P0/a) against log σ gives 0.75 = 1/(2H) within 3 errors. ``a`` is the bulk
    amplitude (P/continuum on [0.2, 0.8], 1 − O(σ): 0.99 at σ = 0.02), divided out because the scaling
    argument P0 = C σ^θ holds at fixed bulk amplitude C. Errors: Poisson on the near-wall counts (a
    walker jumps over a window narrower than ξ0 = σ/3; histograms every 2 steps). Transients 2.5 σ^-μ."""
    mu = 1.5
    pts = []
    for s, steps, tr in ((0.002, 8000, 28000), (0.0063, 3000, 5000), (0.02, 1500, 900)):
        d = heavy_run(tmp_path, s / 3, 10000, steps, tr, {"lin_max": 1.0, "lin_bins": 20000, "every": 2})
        c, p0 = counts_below(d, round(s / 2, 10))
        e, p = lin_density(d)
        e, p = e[::1000], p.reshape(-1, 1000).mean(axis=1)
        sel = (e[:-1] >= 0.2 - 1e-9) & (e[1:] <= 0.8 + 1e-9)
        cont = bin_avg(lambda u: (u * (1 - u)) ** (mu / 2) / special.beta(1 + mu / 2, 1 + mu / 2), e)
        amp = float(np.mean(p[sel] / cont[sel]))
        pts.append((s, p0 / amp, p0 / amp / math.sqrt(c)))
    s, p, e = map(np.array, zip(*pts, strict=True))
    from epframework.analysis import fit_power_law

    slope, err = fit_power_law(s, p, e)
    assert abs(slope - 0.75) < 3 * err, (slope, err, pts)
    assert err < 0.05


@pytest.mark.slow
def test_heavy_tailed_walk_continuum_shape(tmp_path):
    """ξ0 → 0: P(x) approaches [x(1−x)]^{μ/2}/B(1+μ/2,1+μ/2) in the bulk: max relative deviation on
    [0.2, 0.8] shrinks with ξ0 and is < 3 % at ξ0 = 0.002 (σ = 0.006)."""
    mu = 1.5
    dev = []
    for xi0, tr in ((0.02, 300), (0.002, 10000)):
        d = heavy_run(tmp_path, xi0, 10000, 2000, tr, {"lin_max": 1.0, "lin_bins": 10, "every": 4})
        e, p = lin_density(d)
        sel = (e[:-1] >= 0.2 - 1e-9) & (e[1:] <= 0.8 + 1e-9)
        cont = bin_avg(lambda u: (u * (1 - u)) ** (mu / 2) / special.beta(1 + mu / 2, 1 + mu / 2), e)
        dev.append(np.max(np.abs(p[sel] / cont[sel] - 1)))
    assert dev[1] < 0.03 and dev[1] < dev[0], dev


# --------------------------------------------------------------------------- N walkers
def nwalkers(tmp_path, n, shift, events, transient, mu=1.5, A=0.1, m_n="xmin", every=10, name="nw", kernel=None):
    sc = walker_scene(n, kernel or {"name": "power_law_kicks", "mu": mu, "A": A, "m_n": m_n}, {"name": "reset"},
                      {"name": "extremal", "shift": shift, "transient": transient, "avalanches": events},
                      tmp_path / f"{name}.h5", hist={"bins_per_decade": 5, "lin_max": 2.0, "lin_bins": 200, "every": every})
    sim, d = run_hist(sc)
    with h5py.File(sim.scene.output.path) as f:
        xm = f["observables/xmin/x_min"][()]
    e = d["log_edges"]
    return sim, e, d["log_counts"], d["log_counts"] / (d["samples"][0] * np.diff(e)), xm


def local_slope(e, counts, dens, x):
    """d ln P / d ln x around x from the two log bins on either side."""
    xc = np.sqrt(e[1:] * e[:-1])
    k = int(np.searchsorted(xc, x))
    return math.log(dens[k + 1] / dens[k - 2]) / math.log(xc[k + 1] / xc[k - 2])


def levy_green_box_factor(x, mu, y=1.0):
    """G(x, y)/x^{μ/2}: the continuum Green function of the Lévy flight of index μ killed outside
    (0, 2) (the fractional Laplacian's, Blumenthal–Getoor–Ray), source at y, up to a constant, divided
    by its wall power law. It tends to a constant as x → 0; it is the exact "box" correction of the
    no-drift system's P(x) far from the wall layer (local slope 0.75 → 0.77 at x = 0.1, 0.83 at 0.3)."""
    from scipy import integrate

    out = []
    for xx in np.atleast_1d(x):
        X, Y = xx - 1.0, y - 1.0
        r = (1 - X * X) * (1 - Y * Y) / (X - Y) ** 2
        i = integrate.quad(lambda t: t ** (mu / 2 - 1) / math.sqrt(t + 1), 0, r)[0]
        out.append(abs(X - Y) ** (mu - 1) * i / xx ** (mu / 2))
    return np.array(out)


def theta_fit(e, c, p, sigma, mu, lo=0.3, hi=0.5):
    """Fit P(x) = C (x + ℓ)^θ g(x) on [lo σ, hi] (log bins; Poisson errors), g the box factor above,
    ℓ the wall-layer offset (the analogue of the Gaussian walk's Milne length). Returns θ, its error,
    ℓ/σ, χ²/dof."""
    from scipy import optimize

    xc = np.sqrt(e[1:] * e[:-1])
    sel = (xc > lo * sigma) & (xc < hi) & (c > 0)
    g = levy_green_box_factor(xc[sel], mu)
    err = p[sel] / np.sqrt(c[sel])
    f = lambda x, C, ell, th: C * (x + ell) ** th * g  # noqa: E731
    popt, pcov = optimize.curve_fit(f, xc[sel], p[sel], p0=[0.5, sigma, mu / 2], sigma=err, absolute_sigma=True)
    chi2 = float(np.sum(((p[sel] - f(xc[sel], *popt)) / err) ** 2) / (sel.sum() - 3))
    return float(popt[2]), math.sqrt(pcov[2, 2]), float(popt[1] / sigma), chi2


@pytest.mark.slow
def test_theta_is_mu_over_2_without_drift(tmp_path):
    """N walkers without drift, A = 0.75 (ξup = 1: no truncation inside the relevant range), M_N = 1/x_min,
    N = 2·10⁴, 2·10⁴ events after 10⁴ (σ ≈ 0.03: the walk relaxes in ~(1/σ)^μ ≈ 200 events). Raw
    log-log slopes never settle (the plateau ends at x ~ σ and the box bends P(x) up from x ~ 0.2), so
    θ is fitted with the exact continuum shape: P = C (x+ℓ)^θ G(x,1)/x^{μ/2} on [0.3σ, 0.5], θ free.
    Measured for μ = 3/2: θ = 0.7226(37), 0.7255(19), 0.7278(10) at N = 5·10³, 2·10⁴, 10⁵ (σ = 0.062,
    0.034, 0.017): 3 % below μ/2, creeping up as σ falls; other fit ranges ([σ, 0.5], [3σ, 0.5],
    [0.3σ, 0.2]) move it by < 0.008. For μ = 1.2: 0.593(1) (μ/2 = 0.6). Tolerance: |θ − μ/2| < 0.04
    (that finite-σ systematic; the statistical error is < 0.005), and θ(1.5) − θ(1.2) = 0.15 within
    0.04: the exponent follows μ/2 (a diffusive tail would give 1, the raw slopes 0.5–0.85)."""
    th = {}
    for mu in (1.5, 1.2):
        sim, e, c, p, xm = nwalkers(tmp_path, 20000, False, 20000, 10000, mu=mu, A=0.75, name=f"th{mu}")
        sigma = sim.op.width(1.0 / xm.mean())
        th[mu] = theta_fit(e, c, p, sigma, mu)
        assert th[mu][1] < 0.005, th
        assert abs(th[mu][0] - mu / 2) < 0.04, th
        assert th[mu][3] < 15, th
    assert abs((th[1.5][0] - th[1.2][0]) - 0.15) < 0.04, th


@pytest.mark.slow
def test_plateau_scales_as_sigma_theta_without_drift(tmp_path):
    """Same system (μ = 3/2, A = 0.75, no drift) at N = 2000, 5000, 20 000 (σ = <|ξ|> at M_N = 1/<x_min>:
    0.090, 0.062, 0.034, σ ∝ M_N^{-1/μ}): the plateau P0 = density of x below 0.1σ (flat there) scales
    as σ^a with a = μ/2 within 3 errors (measured 0.747 ± 0.024; Poisson errors on the 3000–5000 counts
    of each window). A wider window (x < 0.3σ) takes in the start of the rise and gives 0.69 ± 0.013."""
    from epframework.analysis import fit_power_law

    pts = []
    for n, ev in ((2000, 40000), (5000, 30000), (20000, 20000)):
        sim, e, c, p, xm = nwalkers(tmp_path, n, False, ev, 10000, mu=1.5, A=0.75, name=f"p0{n}")
        sigma = sim.op.width(1.0 / xm.mean())
        sel = e[1:] <= 0.1 * sigma
        w, cc = e[1:][sel].max(), c[sel].sum()
        p0 = cc / (c.sum() * w)
        assert cc > 1000
        pts.append((sigma, p0, p0 / math.sqrt(cc)))
    s, p, err = map(np.array, zip(*pts, strict=True))
    assert s[0] / s[-1] > 2.5
    a, da = fit_power_law(s, p, err)
    assert abs(a - 0.75) < 3 * da and da < 0.04, (a, da, pts)


@pytest.mark.slow
def test_belly_with_drift_only(tmp_path):
    """N = 1000, μ = 3/2, A = 0.1, M_N = 1/x_min. With the drift P(x) bends over between x = 0.03 and
    0.3 (the log-log slope falls: the "belly" of figure 5b); without it the slope keeps rising up to the
    reinjection point. Slopes from bins with > 10⁴ counts (statistical error < 0.02)."""
    out = {}
    for shift in (True, False):
        _, e, c, p, xm = nwalkers(tmp_path, 1000, shift, 40000, 20000, name=f"b{shift}")
        s_lo, s_hi = local_slope(e, c, p, 0.03), local_slope(e, c, p, 0.3)
        out[shift] = (s_lo, s_hi, xm.mean())
    assert out[True][1] < out[True][0] - 0.1, out
    assert out[False][1] > out[False][0] + 0.1, out
    # the drift makes x_min smaller (it pushes everyone to the wall)
    assert out[True][2] < out[False][2]


@pytest.mark.parametrize("mu", [1.05, 1.95])
@pytest.mark.slow
def test_mu_close_to_1_and_2(tmp_path, mu):
    """Hard cases μ → 1 and μ → 2: the runs are stationary (x_min of the two halves agree within
    4 block errors) and P(x) has its plateau at small x: the log-log slope between the decades
    [1e-5, 1e-4] and [1e-4, 1e-3] (below <x_min>) is below θ/2 = μ/4, far from the power law x^{μ/2}."""
    from epframework.analysis import block_sem

    _, e, c, p, xm = nwalkers(tmp_path, 1000, True, 20000, 10000, mu=mu, name=f"mu{mu}", every=1)
    a, b = xm[: xm.size // 2], xm[xm.size // 2:]
    assert abs(a.mean() - b.mean()) < 4 * math.hypot(block_sem(a), block_sem(b))
    c1 = c[(e[:-1] >= 1e-5 * 0.999) & (e[1:] <= 1e-4 * 1.001)].sum()
    c2 = c[(e[:-1] >= 1e-4 * 0.999) & (e[1:] <= 1e-3 * 1.001)].sum()
    assert c1 > 100, c1
    slope = math.log((c2 / 9e-4) / (c1 / 9e-5)) / math.log(10.0)
    err = math.sqrt(1 / c1 + 1 / c2) / math.log(10.0)
    assert slope < mu / 4 - 3 * err, (slope, err, xm.mean())


@pytest.mark.slow
def test_hebraud_lequeux_gaussian_kicks(tmp_path):
    """μ = 2 Hébraud–Lequeux-like noise: Gaussian kicks of variance σ²/M_N, M_N = N, runs with the reset rule."""
    sim, e, c, p, xm = nwalkers(tmp_path, 2000, True, 2000, 2000, name="hl",
                                kernel={"name": "gaussian_kicks", "sigma": 0.5, "m_n": "n_sites"})
    assert sim.op.derived(2000.0)[0] == pytest.approx(0.5 / math.sqrt(2000))
    assert np.all(np.isfinite(xm)) and xm.mean() > 0


@pytest.mark.slow
def test_one_million_walkers(tmp_path):
    """Hard case N = 10⁶: a few events run; every walker stays in (0, 2); x_min ~ 1/N."""
    sim, e, c, p, xm = nwalkers(tmp_path, 1_000_000, True, 5, 5, every=1, name="n1e6")
    x = sim.state["x"]
    assert x.size == 1_000_000 and np.all((x > 0) & (x < 2))
    assert np.all(xm < 1e-3) and np.all(xm > 0)


# --------------------------------------------------------------------------- Lin–Wyart
@pytest.mark.slow
def test_lin_wyart_conserves_sum_of_x(tmp_path):
    """Eq. 8 conserves Σ x_i up to the zero-mean kicks: with tiny kicks (A = 1e-6) the mean x stays at
    its initial value (≈ 1) to 1e-3 through 300 events with avalanches; the stress observable reads
    1 − <x>. (Initial x uniform in (0, 2): density 1/2 < 1 at x → 0, so an avalanche — each yield
    lowers everyone by ~1/N — dies out: branching ratio P(0) < 1.)"""
    sc = walker_scene(500, {"name": "power_law_kicks", "mu": 1.0, "A": 1e-6, "m_n": "n_sites"},
                      {"name": "reset_lin_wyart", "initial_max": 2.0, "max_yields": 100000},
                      {"name": "extremal", "shift": False, "transient": 0, "avalanches": 300}, tmp_path / "lw.h5",
                      observables=[{"name": "stress"}, {"name": "avalanches"}])
    sim = Simulation(sc)
    x0 = None
    sim.build()
    x0 = float(sim.state["x"].mean())
    sim = Simulation(sc)
    sim.run(force=True)
    with h5py.File(sc.output.path) as f:
        stress = f["observables/stress/stress"][()]
    assert abs(sim.state["x"].mean() - x0) < 1e-3
    assert np.allclose(stress, 1 - x0, atol=1e-3)


@pytest.mark.slow
def test_lin_wyart_zero_sum_kicks_conserve_sum_exactly(tmp_path):
    """With ``zero_sum`` (the default) the kicks of each yield are re-centred to zero sum, so eq. 8
    conserves Σ x exactly: through 300 events of the flowing state (A = 0.1, 300 yields each, ~10⁵
    yields in all) Σ x changes only by round-off (< 1e-9 relative; measured ~1e-14). With zero-mean
    kicks that do not sum to zero (``zero_sum: false``) Σ x diffuses by far more (per yield variance
    ≈ N·Var ξ = N · 2A ξup/N = 0.04, so |ΔΣx| ~ 60 after 10⁵ yields; required > 1)."""
    out = {}
    for zs in (True, False):
        sc = walker_scene(300, {"name": "power_law_kicks", "mu": 1.0, "A": 0.1, "m_n": "n_sites"},
                          {"name": "reset_lin_wyart", "initial_max": 1.0, "window": 300, "zero_sum": zs},
                          {"name": "extremal", "shift": False, "transient": 0, "avalanches": 300},
                          tmp_path / f"lwz{zs}.h5", observables=[{"name": "avalanches"}])
        sim = Simulation(sc)
        sim.build()
        s0 = math.fsum(sim.state["x"])
        sim = Simulation(sc)
        sim.run(force=True)
        with h5py.File(sc.output.path) as f:
            size = f["observables/avalanches/size"][()]
        out[zs] = (math.fsum(sim.state["x"]) - s0, size.sum())
    assert abs(out[True][0]) < 1e-9 * 150, out
    assert out[True][1] > 5e4  # it did flow (yields happened)
    assert abs(out[False][0]) > 1.0, out


@pytest.mark.slow
def test_lin_wyart_flowing_state_is_stationary(tmp_path):
    """The scene's state: fixed stress above the yield stress (x uniform in (0, 1) at the start, Σ ≈ 0.5;
    Σ x exactly conserved), events of N yields. The flow never stops (every event is a full window),
    and the block means of x_min (the most unstable site) in the two halves of the measured run agree
    within 4 block errors (N = 500, 100 + 400 events, 2·10⁵ yields)."""
    from epframework.analysis import block_sem

    sc = load_scene("configs/lin_wyart.yaml", ["lattice.shape=[500]", "rule.window=500", "driver.transient=100",
                                               "driver.avalanches=400", f"output.path={tmp_path / 'lwf.h5'}"])
    Simulation(sc).run(force=True)
    with h5py.File(sc.output.path) as f:
        xm = f["observables/xmin/x_min"][()]
        size = f["observables/avalanches/size"][()]
        stress = f["observables/stress/stress"][()]
    assert np.all(size == 500)
    assert np.ptp(stress) < 1e-12
    a, b = xm[: xm.size // 2], xm[xm.size // 2:]
    assert abs(a.mean() - b.mean()) < 4 * math.hypot(block_sem(a), block_sem(b)), (a.mean(), b.mean())


@pytest.mark.slow
def test_lin_wyart_quench_relaxes_to_an_arrested_state_at_the_same_stress(tmp_path):
    """The quench of ``docs/figures/make_lin_wyart_theta.py``: x uniform in (initial_min, initial_max) with
    initial_min < 0 starts with unstable sites (here about a fifth); with ``window: null`` the first event
    yields every one of them (and those they destabilise) until no x ≤ 0 is left, and Σ x is the same
    before and after to round-off (N = 500, Σ ≈ 0.3)."""
    sc = load_scene("configs/lin_wyart.yaml", [f"output.path={tmp_path / 'q.h5'}"],
                    values={"lattice.shape": [500], "rule.initial_min": -0.5, "rule.initial_max": 1.9,
                            "rule.window": None, "driver.transient": 0, "driver.avalanches": 1, "observables": []})
    sim = Simulation(sc)
    sim.build()
    x0 = sim.state["x"].copy()
    sim = Simulation(sc)
    sim.run(force=True)
    x = sim.state["x"]
    assert 60 < np.sum(x0 <= 0) < 140
    assert np.all(x > 0)
    assert sim.state.counters["steps"] >= np.sum(x0 <= 0)  # every initially unstable site yielded at least once
    assert abs(math.fsum(x) - math.fsum(x0)) < 1e-9 * x.size


def test_lin_wyart_initial_min_is_refused_above_zero():
    """``initial_min`` > 0, below −1000 or not a number, and ``initial_max`` above 1000, are refused in one line
    that names the field (far out of the unit scale the initial stress overflows: a 10⁷-yield first event or an
    infinite stress, found by trying −1e300 and 1e308)."""
    for field, bad in (("initial_min", "0.1"), ("initial_min", "nan"), ("initial_min", "-1.0e+300"),
                       ("initial_max", "1.0e+308")):
        with pytest.raises(SceneError, match=field) as e:
            load_scene("configs/lin_wyart.yaml", [f"rule.{field}={bad}"])
        assert "\n" not in str(e.value)
    load_scene("configs/lin_wyart.yaml", ["rule.initial_min=-1000", "rule.initial_max=1000"])


@pytest.mark.slow
def test_lin_wyart_forced_yields_end_arrested_and_open_the_gap_one_minus_two_sigma():
    """The forced-yield ensemble (``window: null``, extremal without shift: the weakest site is forced to
    yield when none is unstable) ends every event with no x ≤ 0 (the next event's x_min > 0) at a constant
    Σ. With vanishing kicks (A = 1e-9) it is solvable: each forced yield resets the weakest site to 1 and
    lowers the others by (1 − x_min)/(N − 1), so the stationary state is N equally spaced sites on
    [x_c, 1], with mean (1 + x_c)/2 = 1 − Σ: a gap x_c = 1 − 2Σ (the reason this protocol never shows a
    pseudogap below Σ = 1/2). N = 200, Σ ≈ 0.3: after 2000 transient events x_min = 1 − 2Σ to 1e-6."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        sc = load_scene("configs/lin_wyart.yaml", values={
            "lattice.shape": [200], "kernel.A": 1e-9, "rule.initial_max": 1.4, "rule.window": None,
            "driver.transient": 2000, "driver.avalanches": 400, "output.path": f"{tmp}/f.h5",
            "observables": [{"name": "xmin"}, {"name": "stress"}, {"name": "avalanches"}]})
        sim = Simulation(sc)
        sim.run(force=True)
        with h5py.File(sc.output.path) as f:
            xm = f["observables/xmin/x_min"][()]
            stress = f["observables/stress/stress"][()]
            size = f["observables/avalanches/size"][()]
    assert np.all(xm > 0) and np.all(size == 1)
    assert np.ptp(stress) < 1e-12
    assert np.allclose(xm, 1 - 2 * stress[-1], atol=1e-6), (xm.min(), xm.max(), 1 - 2 * stress[-1])


WALKER_CACHE_PROBE = """
import json, os, sys
os.environ['EPFRAMEWORK_DISABLE_PLUGIN_AUTOLOAD'] = '1'
from epframework.config import validate_scene
from epframework.simulation import Simulation
base = {'lattice': {'shape': [50]}, 'observables': [], 'output': {'path': sys.argv[1]}}
scenes = [
    {'kernel': {'name': 'gaussian_kicks'}, 'rule': {'name': 'reinject_uniform'},
     'driver': {'name': 'free_walk', 'avalanches': 5, 'transient': 0}},
    {'kernel': {'name': 'heavy_tailed_kicks'}, 'rule': {'name': 'reinject_uniform'},
     'driver': {'name': 'free_walk', 'avalanches': 5, 'transient': 0}},
    {'kernel': {'name': 'power_law_kicks'}, 'rule': {'name': 'reset'},
     'driver': {'name': 'extremal', 'avalanches': 5, 'transient': 0}},
    {'kernel': {'name': 'gaussian_kicks', 'm_n': 'xmin'}, 'rule': {'name': 'reset'},
     'driver': {'name': 'extremal', 'avalanches': 5, 'transient': 0}},
    {'kernel': {'name': 'power_law_kicks', 'mu': 1.0, 'm_n': 'n_sites'},
     'rule': {'name': 'reset_lin_wyart', 'window': 100}, 'driver': {'name': 'extremal', 'shift': False,
                                                                    'avalanches': 5, 'transient': 0}},
]
for s in scenes:
    Simulation(validate_scene({**base, **s})).run(force=True)
from ep_plugins.walkers import compiled
print(json.dumps({k: [sum(f.stats.cache_hits.values()), sum(f.stats.cache_misses.values())]
                  for k, f in compiled().items()}))
"""


@pytest.mark.slow
def test_a_second_process_loads_the_walker_loops_from_cache(tmp_path):
    """The walker loops live at module level (``ep_plugins/_walker_loops.py``): the first process may
    compile them (and writes numba's cache), a second fresh process compiles none of them."""
    import json
    import subprocess
    import sys

    for i in range(2):
        r = subprocess.run([sys.executable, "-c", WALKER_CACHE_PROBE, str(tmp_path / f"w{i}.h5")],
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
    stats = json.loads(r.stdout.strip().splitlines()[-1])
    assert len(stats) == 7
    for name, (hits, misses) in stats.items():
        assert misses == 0 and hits >= 1, (name, hits, misses)
