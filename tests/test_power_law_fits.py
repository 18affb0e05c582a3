"""τ by maximum likelihood and θ over principled windows, against synthetic samples with known exponents."""
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from epframework.analysis import _ks_distance, fit_tau_mle, theta_windows


def truncated_power_law(rng, n, tau, a, b):
    """n values with density ∝ s^-τ on [a, b] (b = inf allowed for τ > 1), by inverting the CDF."""
    u = rng.uniform(size=n)
    e = 1.0 - tau
    if abs(e) < 1e-12:
        return a * (b / a) ** u
    if not np.isfinite(b):
        return a * (1.0 - u) ** (1.0 / e)
    return (a**e + u * (b**e - a**e)) ** (1.0 / e)


@pytest.mark.parametrize("tau", [0.8, 1.0, 1.3, 2.5])
def test_tau_mle_recovers_tau_within_its_error_on_three_seeds(tau):
    for seed in (1, 2, 3):
        s = truncated_power_law(np.random.default_rng(seed), 5000, tau, 1.0, 1e3)
        r = fit_tau_mle(s, s_min=1.0, s_max=1e3)
        assert abs(r["tau"] - tau) < 3 * r["tau_err"], (seed, r)
        assert 0.005 < r["tau_err"] < 0.05
        assert r["n"] == 5000


def test_tau_mle_error_bar_covers_about_68_percent():
    z = []
    for seed in range(100):
        s = truncated_power_law(np.random.default_rng(100 + seed), 1000, 1.3, 1.0, 300.0)
        r = fit_tau_mle(s, s_min=1.0, s_max=300.0)
        z.append((r["tau"] - 1.3) / r["tau_err"])
    z = np.array(z)
    assert 0.55 < np.mean(np.abs(z) < 1) < 0.81  # binomial(100, 0.68): ±3σ
    assert 0.75 < z.std() < 1.3
    assert abs(z.mean()) < 0.35


def test_tau_mle_heavy_tail_without_upper_cutoff_is_hill():
    rng = np.random.default_rng(7)
    s = truncated_power_law(rng, 20000, 1.2, 2.0, math.inf)  # <S> is infinite
    r = fit_tau_mle(s, s_min=2.0)
    assert abs(r["tau"] - 1.2) < 3 * r["tau_err"]
    hill = 1.0 + s.size / np.log(s / 2.0).sum()
    assert r["tau"] == pytest.approx(hill, rel=1e-12)
    assert r["tau_err"] == pytest.approx((r["tau"] - 1.0) / math.sqrt(s.size), rel=1e-9)


def test_tau_mle_chooses_s_min_by_ks_above_a_non_power_law_body():
    rng = np.random.default_rng(11)
    body = rng.uniform(0.1, 10.0, 5000)
    tail = truncated_power_law(rng, 20000, 1.5, 10.0, 1e4)
    r = fit_tau_mle(np.concatenate([body, tail]), s_max=1e4, bootstrap=10, seed=3)
    assert 8.0 < r["s_min"] < 30.0
    assert abs(r["tau"] - 1.5) < 3 * r["tau_err"]
    assert r["tau_err"] >= 0.5 * r["tau_err_fisher"]
    # with s_min forced into the body the straight power law is wrong, and its KS distance says so
    bad = fit_tau_mle(np.concatenate([body, tail]), s_min=0.1, s_max=1e4)
    assert bad["ks"] > 3 * r["ks"]
    assert abs(bad["tau"] - 1.5) > 10 * bad["tau_err"]


def test_tau_mle_small_sample_and_s_min_at_the_edge():
    rng = np.random.default_rng(5)
    s = truncated_power_law(rng, 60, 1.4, 1.0, 100.0)
    r = fit_tau_mle(s, s_min=float(s.min()), s_max=100.0)  # s_min exactly at the smallest value
    assert r["n"] == 60
    assert abs(r["tau"] - 1.4) < 3 * r["tau_err"]
    assert 0.05 < r["tau_err"] < 0.5  # small sample: a large but finite error
    with pytest.raises(ValueError, match="min_tail"):
        fit_tau_mle(s[:20], s_min=1.0, s_max=100.0)
    with pytest.raises(ValueError, match="s_min"):
        fit_tau_mle(s, s_min=200.0, s_max=100.0)
    with pytest.raises(ValueError, match="s_max"):
        fit_tau_mle(s, s_max=-1.0)


def synthetic_p(theta, p0, a, x_hi_bend, samples, rng):
    """Poisson-sampled log-binned P(x) = (p0^4 + (a x^θ)^4)^(1/4) e^{-(x/x_hi_bend)^2}: plateau, power law, saturation."""
    edges = np.logspace(-8, 0, 81)
    xc = np.sqrt(edges[:-1] * edges[1:])
    w = np.diff(edges)
    # integrate the density over each bin with a fine geometric grid
    mean = np.empty(xc.size)
    for i in range(xc.size):
        g = np.logspace(np.log10(edges[i]), np.log10(edges[i + 1]), 33)
        f = (p0**4 + (a * g**theta) ** 4) ** 0.25 * np.exp(-(g / x_hi_bend) ** 2)
        mean[i] = np.trapezoid(f, g) * samples
    counts = rng.poisson(mean)
    return xc, counts / (samples * w), np.sqrt(np.maximum(counts, 1)) / (samples * w)


@pytest.mark.parametrize("theta", [0.6, 0.75, 1.0])
def test_theta_windows_recover_theta_above_the_plateau(theta):
    for seed in (1, 2, 3):
        rng = np.random.default_rng(seed)
        p0, a = 1e-3, 1.0
        x, p, e = synthetic_p(theta, p0, a, 1.0, 3e9, rng)  # 512² sites × 10⁴ avalanches
        r = theta_windows(x, p, e, p0, x_max=0.1)
        x_two = (15 ** 0.25 * p0 / a) ** (1.0 / theta)  # where P = 2 p0
        assert x_two / 2 < r["x_c"] < 2 * x_two
        assert abs(r["theta"] - theta) < 3 * r["theta_err"] + 0.01, (seed, r["window"], r["theta"])
        assert r["window"][1] / r["window"][0] >= 10 ** 0.5
        assert len(r["windows"]) > 10
        # windows reaching into the saturation are biased low and rejected: the table shows the dependence
        high = [w for w in r["windows"] if w["x_hi"] > 0.09 and w["x_hi"] / w["x_lo"] < 10]
        assert all(w["theta"] < r["theta"] for w in high)


def test_theta_windows_without_a_plateau_crossover_return_nan():
    x = np.logspace(-3, -1, 10)
    p = np.ones_like(x)
    r = theta_windows(x, p, 0.01 * p, p0=1.0)
    assert math.isnan(r["theta"]) and math.isnan(r["x_c"])


def test_density_below_is_the_density_of_a_uniform_sample():
    """Uniform x on [0, 1]: the density over [0, w] is 1 for any w the log bins reach, within its Poisson
    error; the window ends at the largest upper edge ≤ the bound; no bin below the bound gives nan."""
    from epframework.analysis import density_below

    rng = np.random.default_rng(3)
    x = rng.uniform(0.0, 1.0, 400_000)
    edges = np.logspace(-6, 1, 141)
    counts, _ = np.histogram(x, edges)
    for below in (0.003, 0.1, 0.5):
        d, e = density_below(edges, counts, x.size, below)
        assert 0 < e < 0.05 and abs(d - 1.0) < 4 * e
    w = edges[1:][edges[1:] <= 0.1 * (1 + 1e-9)].max()
    assert w <= 0.1 and density_below(edges, counts, x.size, 0.1)[0] == counts[edges[1:] <= w].sum() / (x.size * w)
    assert all(np.isnan(density_below(edges, counts, x.size, 1e-7)))


def test_sizes_below_one_and_degenerate_resamples_do_not_overflow():
    """Avalanche sizes measured as plastic strain are below 1 at small L, and many equal the smallest
    value: the KS distance of a steep candidate was ``s_min**(1 - τ)`` in Python floats (OverflowError
    in ``ep fss``), and a window whose values all equal s_min had no exponent (ZeroDivisionError)."""
    rng = np.random.default_rng(3)
    s = 0.01 * (1 - rng.random(4000)) ** (-1 / 0.3)
    s[:3000] = 0.01
    for s_max in (math.inf, 50.0):
        r = fit_tau_mle(s, s_max=s_max, bootstrap=30, seed=1)
        assert math.isfinite(r["tau"]) and abs(r["tau"] - 1.3) < 0.1 and math.isfinite(r["tau_err"])
    with pytest.raises(ValueError, match="distinct sizes|equals s_min"):
        fit_tau_mle(np.full(200, 0.02))


@given(st.floats(0.05, 3.0), st.floats(1e-4, 1e4), st.floats(1.5, 1e6))
def test_ks_distance_is_a_distance_for_every_exponent(tau, s_min, ratio):
    s = np.sort(s_min * np.geomspace(1.0, ratio, 50))
    for s_max in (math.inf, s_min * ratio):
        d = _ks_distance(s, tau, s_min, s_max)
        assert 0.0 <= d <= 1.0
