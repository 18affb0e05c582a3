"""Two-sided yield under the time-driven drivers of the Euler scheme (oscillatory, step_strain, strain_rate,
stress).

By hand: one site (G = −κ = −1) with switching rates so fast that every switch happens in the step it is
offered (τon = τoff = 10⁻³, dt = 1/16: probabilities 1 to round-off), against a transcription of the Euler
drive for that site, bit for bit, through reversals of an oscillation with asymmetric thresholds; a step
strain relaxed in dyadic steps. Lattices: the stress identity Σ = Σ(0) + γ + G ∗ ε at every sample over
many reversals (the mean stress ⟨Σ0⟩ + γ − κ⟨ε⟩) and at the end site by site; a two-sided rule whose
negative thresholds cannot be reached runs bit-identical to the one-sided rule (step strain, strain rate);
sites below −Σth⁻ at the start relax under a two-sided rule and stay there under a one-sided one; imposed
stress −Σ is the mirror image of +Σ bit for bit. Refusals: a reversing drive (oscillatory) or a negative
imposed stress with a one-sided rule.
"""
import copy
import json
import math

import numpy as np
import pytest
from engine_helpers import run_scene as run
from engine_helpers import stored_series as series
from reliability_helpers import datasets

from epframework.config import validate_scene
from epframework.errors import EPError, SceneError
from epframework.simulation import Simulation
from epframework.storage import read_run

FAST = {"tau_on": 1e-3, "tau_off": 1e-3}  # switching probability 1 − e^(−62.5) = 1.0 in a step of 1/16


def base(path, driver, shape=(1, 1), rule=None, kernel=None, initial="zero", std=0.0, seed=1, dt=0.0625,
         observables=None, **numerics):
    return {"lattice": {"shape": list(shape), "initial_stress": initial, "initial_std": std},
            "kernel": kernel or {"name": "eshelby", "kappa": 1.0},
            "rule": {"name": "picard", "two_sided": True, **(rule or {})}, "driver": driver,
            "observables": observables or [],
            "numerics": {"dt": dt, "scheme": "euler", "dtype": "float64", "recompute_every": 0, **numerics},
            "output": {"path": str(path)}, "seed": seed}


def osc(amplitude, omega, cycles, samples=16, transient=0):
    return {"name": "oscillatory", "amplitude": amplitude, "omega": omega, "cycles": cycles,
            "transient_cycles": transient, "samples_per_cycle": samples}


# --------------------------------------------------------------------------- one site, by hand
def one_site_drive(segments, dt, thr, lo, g):
    """The Euler drive (engine/schemes/euler_template.py, ``drive`` and one step of ``avalanche``) for one site of
    self-interaction ``g`` whose switches always happen: per step the drive adds γ̇ dt; an active site relaxes
    δε = Σ dt (Σ += g δε) and stops; an inactive site beyond either threshold starts. A step that starts with
    the site inactive and stable is skipped ahead (one addition of k γ̇ dt) to the step before it can pass the
    threshold the drive moves it toward (the positive one while γ̇ > 0, the negative one while γ̇ < 0). ``segments``: (γ̇, steps). Returns per segment the stress,
    the plastic strain and the loaded strain (the counter, summed per segment as the engine does)."""
    s = e = strain = 0.0
    active = False
    out = []

    def beyond(x):
        return x > thr or x < -lo

    for rate, nsteps in segments:
        inc = rate * dt
        acc, done = 0.0, 0
        while done < nsteps:
            if inc != 0.0 and not active and not beyond(s):
                k = min(int(((thr - s) if inc > 0.0 else (s + lo)) / abs(inc)), nsteps - done - 1)
                if k > 0:
                    s += k * inc
                    acc += k * inc
                    done += k
            s += inc
            acc += inc
            if active:
                a = s * dt
                e += a
                s += g * a
                active = False
            elif beyond(s):
                active = True
            done += 1
        strain += acc
        out.append((s, e, strain))
    return np.array(out)


def test_a_single_site_under_oscillation_follows_the_hand_computed_steps(tmp_path):
    """γ0 = 1.5 sin ωt, period 4 τ in 16 segments of 4 steps, Σth⁺ = 1, Σth⁻ = 0.75, 3 cycles (6 reversals): the
    run's stress, plastic strain and loaded strain at every sample equal the transcription bit for bit; the site
    yields on both sides each cycle (ε goes up and down) and the loaded strain is γ0 sin(2πj/16) to round-off."""
    n, h, dt = 16, 0.25, 0.0625
    amp, thr, lo = 1.5, 1.0, 0.75
    path = tmp_path / "site.h5"
    sim = run(base(path, osc(amp, 2 * math.pi / (n * h), 3, n), rule={**FAST, "sigma_th_minus": lo},
                   observables=[{"name": "oscillatory"}]))
    g = float(sim.op.greal3.ravel()[0])
    assert g == -1.0
    segments, strain = [], 0.0
    for k in range(3 * n):  # the driver's chord rates (Oscillatory.load) and the engine's loaded strain
        j = (k + 1) % n
        target = amp * math.sin(2 * math.pi * j / n) if j % (n // 2) else 0.0
        rate = (target - strain) / h
        segments.append((rate, 4))
        strain = float(one_site_drive(segments, dt, thr, lo, g)[-1, 2])
    ref = one_site_drive(segments, dt, thr, lo, g)
    s, e, gam = (series(path, "oscillatory", k) for k in ("stress", "plastic_strain", "strain"))
    assert s.tolist() == ref[:, 0].tolist()
    assert e.tolist() == ref[:, 1].tolist()
    assert gam.tolist() == ref[:, 2].tolist()
    j = np.arange(1, 3 * n + 1) % n
    assert np.max(np.abs(gam - amp * np.sin(2 * np.pi * j / n))) < 1e-15
    de = np.diff(np.concatenate([[0.0], e]))
    for c in range(3):  # yields up and down in every cycle
        assert de[c * n:(c + 1) * n].max() > 0.0 > de[c * n:(c + 1) * n].min()
    assert s.max() > thr and s.min() < -lo  # the drive (γ̇ up to γ0 ω ≈ 2.4/τ) outruns the relaxation Σ/τ
    assert sim.state["sigma"][0] == ref[-1, 0] and sim.state["eps"][0] == ref[-1, 1]
    assert sim.state["threshold_minus"][0] == lo and sim.state["threshold"][0] == thr


def test_a_single_site_relaxes_after_a_step_strain_in_dyadic_steps(tmp_path):
    """γ0 = 3/2 on a site at zero stress (two-sided, Σth± = 1): it yields 7 times, Σ = (3/2)(15/16)^m, until
    (3/2)(15/16)^7 < 1 (every number exact), and arrests at t = 14 dt (a start and a relaxation per yield);
    ε = 3/2 − Σ, and the one-sided rule gives the same bits."""
    out = {}
    for two in (True, False):
        path = tmp_path / f"step{two}.h5"
        rule = {**FAST} if two else {"name": "picard", **FAST}
        d = base(path, {"name": "step_strain", "strain": 1.5, "duration": 10.0, "first_time": 0.0625, "samples": 12},
                 rule=rule, observables=[{"name": "relaxation"}])
        d["rule"]["two_sided"] = two
        sim = run(d)
        st, c = sim.state, sim.state.counters
        final = 1.5 * (15 / 16) ** 7
        assert st["sigma"][0] == final and st["eps"][0] == 1.5 - final
        assert c["arrested"] == 1 and c["time"] == 14 * 0.0625
        out[two] = {k: v for k, v in datasets(path).items() if "threshold_minus" not in k and "scene" not in k}
    assert out[True].keys() == out[False].keys()
    assert [k for k, v in out[True].items() if v != out[False][k]] == []


# --------------------------------------------------------------------------- lattices
@pytest.mark.parametrize("fft_threshold", [0, 10**9])
def test_stress_identity_over_many_reversals_of_an_oscillation(tmp_path, fft_threshold):
    """12×12, γ0 = 1.4, Σth⁺ = 1, Σth⁻ = 0.8, 6 cycles (12 reversals), no intermediate recomputation, every step
    propagated by FFT or every step by real-space columns: at every sample the mean stress is ⟨Σ0⟩ + γ − κ⟨ε⟩ to
    round-off, at the end Σ = Σ(0) + γ + G ∗ ε site by site, and sites yielded in both directions."""
    path = tmp_path / "o.h5"
    d = base(path, osc(1.4, 2 * math.pi / 16, 6, 32, transient=1), shape=(12, 12), rule={"sigma_th_minus": 0.8},
             initial="compatible", std=0.1, dt=0.05, observables=[{"name": "oscillatory"}], fft_threshold=fft_threshold)
    sim = run(d)
    st = sim.state
    s0 = float(np.mean(st["sigma0"], dtype=np.float64))
    s, g, e = (series(path, "oscillatory", k) for k in ("stress", "strain", "plastic_strain"))
    assert s.size == 6 * 32
    assert np.max(np.abs(s - (s0 + g - e))) < 1e-12
    assert sim.rule.resync(st, sim.op, apply=False) < 1e-11
    assert st["eps"].min() < -0.1 and st["eps"].max() > 0.1
    assert g.min() == -1.4 and g.max() == 1.4
    if fft_threshold == 0:
        assert sim.rule.fft_steps > 0
    else:
        assert sim.rule.fft_steps == 0


def test_a_slow_elastic_oscillation_is_skipped_ahead_on_both_legs(tmp_path):
    """γ0 = 10⁻⁶, ω = 10⁻⁹ (a period of 1.3·10¹¹ steps of 0.05), 16×16, every site far from both thresholds: each
    segment is one addition of k γ̇ dt and one step, on the rising and on the falling legs (before the falling
    skip, the falling half alone was 6·10¹⁰ steps of the lattice: hours; the run is in a subprocess so that a
    regression fails on the timeout instead of hanging). Nothing yields, the loaded strain ends each segment at
    γ0 sin(2πj/16), and Σ = Σ(0) + γ site by site to round-off."""
    import subprocess
    import sys

    import yaml

    path = tmp_path / "slow.h5"
    d = base(path, osc(1e-6, 1e-9, 1, 16), shape=(16, 16), initial="compatible", std=0.1, dt=0.05,
             observables=[{"name": "oscillatory"}])
    (tmp_path / "slow.yaml").write_text(yaml.safe_dump(d))
    r = subprocess.run([sys.executable, "-m", "epframework.cli", "run", str(tmp_path / "slow.yaml")],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    with read_run(path) as f:
        counters = json.loads(f["checkpoint"].attrs["counters"])
        st = {k: f["checkpoint/state"][k][...] for k in ("sigma", "sigma0", "eps")}
    assert counters["steps"] == 16 * round(2 * math.pi / 1e-9 / 16 / 0.05) > 10**11
    g, e = series(path, "oscillatory", "strain"), series(path, "oscillatory", "plastic_strain")
    j = np.arange(1, 17) % 16
    assert np.max(np.abs(g - 1e-6 * np.sin(2 * np.pi * j / 16))) < 1e-18
    assert np.all(e == 0.0) and np.all(st["eps"] == 0.0)
    assert abs(counters["strain"]) < 1e-18  # a whole cycle: back to γ = 0
    assert np.max(np.abs(st["sigma"] - st["sigma0"] - counters["strain"])) < 1e-15


def _drop(d):
    return {k: v for k, v in d.items() if "threshold_minus" not in k and k not in ("/.scene", "scene")}


@pytest.mark.parametrize("driver", ["step_strain", "strain_rate"])
def test_two_sided_with_unreachable_negative_thresholds_is_the_one_sided_run(tmp_path, driver):
    """Σth⁻ = 10⁶ cannot be reached: the two-sided run's datasets (state, series, streams) are the one-sided run's,
    bit for bit (the negative-threshold bookkeeping changes nothing else)."""
    drv = {"step_strain": {"name": "step_strain", "strain": 1.3, "duration": 20.0, "samples": 15},
           "strain_rate": {"name": "strain_rate", "rate": 0.05, "strain": 0.6, "transient_strain": 0.4,
                           "sample_strain": 0.05}}[driver]
    obs = [{"name": "relaxation"}] if driver == "step_strain" else [{"name": "flow"}]
    out = []
    for two in (False, True):
        path = tmp_path / f"{driver}{two}.h5"
        d = base(path, drv, shape=(16, 16), initial="compatible", std=0.1, dt=0.05, observables=obs)
        d["rule"] = {"name": "picard", "two_sided": True, "sigma_th_minus": 1e6} if two else {"name": "picard"}
        sim = run(d)
        assert np.any(sim.state["eps"] != 0.0)  # it did yield
        out.append(_drop(datasets(path)))
        with read_run(path) as f:
            assert ("threshold_minus" in f["checkpoint/state"]) == two
    assert out[0].keys() == out[1].keys()
    assert [k for k, v in out[0].items() if v != out[1][k]] == []


def test_sites_below_the_negative_threshold_relax_under_a_two_sided_step(tmp_path):
    """A rough start (iid stresses of std 1) with a small step γ0 = 0.2: sites far below −Σth⁻ remain after the step.
    Two-sided, they yield upward and the system arrests with every site within [−Σth⁻, Σth⁺]; one-sided, they stay
    below and only the sites above Σth⁺ relax. Both keep the stress identity."""
    res = {}
    for two in (True, False):
        path = tmp_path / f"rough{two}.h5"
        d = base(path, {"name": "step_strain", "strain": 0.2, "duration": 200.0, "samples": 20}, shape=(16, 16),
                 initial="iid", std=1.0, dt=0.05, observables=[{"name": "relaxation"}])
        d["rule"] = {"name": "picard", "two_sided": two}
        sim = run(d)
        st = sim.state
        assert st.counters["arrested"] == 1
        assert sim.rule.resync(st, sim.op, apply=False) < 1e-11
        assert np.all(st["sigma"] <= st["threshold"])
        res[two] = st
    low0 = res[True]["sigma0"] + 0.2 < -1.0
    assert low0.sum() >= 5  # the start has sites below −Σth⁻ after the step
    assert np.all(res[True]["sigma"] >= -res[True]["threshold_minus"])
    assert np.any(res[False]["sigma"] < -1.0)
    assert np.all(res[True]["eps"][low0] < 0.0)  # they yielded upward (ε̇ = Σ < 0)


def test_imposed_negative_stress_is_the_mirror_of_the_positive_one(tmp_path):
    """κ = 0 (stress imposed exactly), zero initial stress, symmetric thresholds Σth± = 1: the run at −1.2 is the run
    at +1.2 with every stress and plastic strain negated, bit for bit, and arrests at the same time (the random
    draws do not depend on the sign; the arithmetic is symmetric)."""
    st = {}
    for sign in (1.0, -1.0):
        path = tmp_path / f"imp{sign}.h5"
        d = base(path, {"name": "stress", "stress": 1.2 * sign, "duration": 30.0, "sample_time": 1.0},
                 shape=(12, 12), kernel={"name": "eshelby", "kappa": 0.0}, dt=0.05, observables=[{"name": "flow"}])
        sim = run(d)
        st[sign] = (sim.state["sigma"].copy(), sim.state["eps"].copy(), dict(sim.state.counters),
                    series(path, "flow", "plastic_strain"))
    (sp, ep_, cp, fp), (sm, em, cm, fm) = st[1.0], st[-1.0]
    assert np.any(ep_ != 0.0)
    assert np.array_equal(sm, -sp) and np.array_equal(em, -ep_) and np.array_equal(fm, -fp)
    assert cm["time"] == cp["time"] and cm["strain"] == -cp["strain"] and cm["arrested"] == cp["arrested"]


# --------------------------------------------------------------------------- refusals
def test_one_sided_rules_are_refused_where_the_load_goes_negative(tmp_path):
    """An oscillation reverses: a one-sided rule is refused at validation, in one line naming the driver and the
    field to set; a negative imposed stress with a one-sided time-stepped rule (which would never yield) is refused
    at the build, in one line; a two-sided rule runs both."""
    d = base(tmp_path / "a.h5", osc(1.0, 2 * math.pi / 16, 1, 32), shape=(8, 8), dt=0.05)
    d["rule"] = {"name": "picard"}
    with pytest.raises(SceneError) as e:
        validate_scene(d)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("driver.oscillatory") and "rule.picard.two_sided: true" in msg
    neg = base(tmp_path / "b.h5", {"name": "stress", "stress": -0.5, "duration": 2.0, "sample_time": 1.0},
               shape=(8, 8), kernel={"name": "eshelby", "kappa": 0.0}, dt=0.05)
    one = copy.deepcopy(neg)
    one["rule"] = {"name": "picard"}
    with pytest.raises(EPError) as e:
        Simulation(validate_scene(one)).build()
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("driver.stress") and "two_sided" in msg
    pos = copy.deepcopy(one)
    pos["driver"]["stress"] = 0.5
    Simulation(validate_scene(pos)).build()  # a positive stress: one-sided is fine
    run(neg)
