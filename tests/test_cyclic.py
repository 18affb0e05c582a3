"""Two-sided yield (rule.picard.two_sided) and athermal quasistatic cyclic shear (driver cyclic).

A single site under cycles against the hand-computed sequence; the stress identity and the stability
on both sides over many reversals; resume after SIGKILL mid-cycle, bit-identical; hypothesis over the
amplitude and the thresholds; two-sided and one-sided runs identical when no site reaches its
negative threshold; absorbing states at a small amplitude and not at a large one; the period of an
absorbing state; refusals in one line.
"""
import copy
import os
import random
import signal
import time

import numpy as np
import pytest
from conftest import picard_scene
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reliability_helpers import assert_identical, datasets, forked_run

from epframework.config import validate_scene
from epframework.errors import SceneError
from epframework.report import summarize_run
from epframework.simulation import Simulation, resume_run
from epframework.state import State
from epframework.storage import read_run


def cyclic_scene(path, shape=(16, 16), amplitude=1.0, cycles=10, seed=1, dt=0.05, rule=None, driver=None, **numerics):
    d = picard_scene(shape=shape, path=path, seed=seed, dt=dt, observables=[{"name": "cyclic"}, {"name": "stress"}],
                     scheme="euler", **numerics)
    d["rule"] = {"name": "picard", "two_sided": True, **(rule or {})}
    d["driver"] = {"name": "cyclic", "amplitude": amplitude, "cycles": cycles, **(driver or {})}
    return d


def run(d):
    sim = Simulation(validate_scene(d))
    sim.run(force=True)
    return sim


def series(path, name, group="cyclic"):
    with read_run(path) as f:
        return np.asarray(f[f"observables/{group}/{name}"][()])


# --------------------------------------------------------------------------- a single site, by hand
def test_a_single_site_follows_the_hand_computed_cycles(tmp_path):
    """One site (G = −κ = −1), zero initial stress, Σth± = 1, dt = 1/16 and τon = τoff = 10⁻³ (switching
    probabilities 1: a triggered site relaxes exactly one step, Σ → Σ (1 − dt), and stops), γmax = 5/4;
    every number is a dyadic fraction, so the run is exact. Cycle 1: yields at γ = 1, 17/16, 18/16, 19/16
    (Σ from 1 to 15/16, ε += 1/16 each), then at γ = −3/4, −13/16, …, −19/16 (8 yields, ε from 1/4 to
    −1/4); at γ = 0 on the way up Σ = 1/4, ε = −1/4. Cycle 2: 8 yields up (γ = 3/4 … 19/16) bring ε back
    to 1/4 at +γmax, the same state as in cycle 1, so the stroboscopic state recurs: absorbing at cycle 1,
    period 1, found at cycle 2, although the site yields 16 times a cycle."""
    d = cyclic_scene(tmp_path / "one.h5", shape=(1, 1), amplitude=1.25, cycles=10, dt=0.0625,
                     rule={"tau_on": 1e-3, "tau_off": 1e-3})
    d["lattice"]["initial_stress"] = "zero"
    sim = run(d)
    p = tmp_path / "one.h5"
    assert series(p, "cycle").tolist() == [1, 2]
    assert series(p, "plastic_strain").tolist() == [-0.25, -0.25]
    assert series(p, "stress").tolist() == [0.25, 0.25]
    assert series(p, "distance").tolist() == [0.25, 0.0]
    assert series(p, "avalanches").tolist() == [12, 16]
    assert series(p, "yielded_sites").tolist() == [1, 1]
    assert series(p, "changed_sites").tolist() == [1, 0]
    assert series(p, "activity").tolist() == [12 / 16, 16 / 16]
    assert series(p, "period").tolist() == [0, 1]
    # the strain of every load: the triggers and the turning points (stress observable, every event)
    g = series(p, "strain", "stress")
    up1 = [1.0, 17 / 16, 18 / 16, 19 / 16, 1.25]
    down = [-0.75 - k / 16 for k in range(8)] + [-1.25]
    up2 = [0.0] + [0.75 + k / 16 for k in range(8)] + [1.25]
    assert g.tolist() == up1 + down + up2 + down + [0.0]
    c = sim.state.counters
    assert (c["absorbing"], c["absorbing_cycle"], c["absorbing_period"], c["strain"]) == (1, 1, 1, 0.0)
    s = summarize_run(str(p))["observables"]["cyclic"]
    assert (s["absorbing"], s["absorbing_cycle"], s["detected_cycle"], s["period"]) == (True, 1, 2, 1)


@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
@given(amp=st.integers(1, 160), plus=st.integers(16, 96), minus=st.integers(16, 96))
def test_a_single_site_is_elastic_exactly_when_the_amplitude_is_below_both_thresholds(tmp_path_factory, amp, plus,
                                                                                      minus):
    """γmax, Σth⁺ and Σth⁻ on a grid of 1/64 (exact sums): the first cycle of a site at zero stress is
    elastic (no avalanche, absorbing at cycle 0 with period 1) iff γmax ≤ min(Σth⁺, Σth⁻); otherwise it
    yields on the side(s) whose threshold γmax passes. The strain reaches ±γmax exactly and the stress
    stays within [−Σth⁻, Σth⁺] after every event."""
    a, tp, tm = amp / 64, plus / 64, minus / 64
    path = tmp_path_factory.mktemp("site") / "s.h5"
    d = cyclic_scene(path, shape=(1, 1), amplitude=a, cycles=3, dt=0.0625,
                     rule={"sigma_th": tp, "sigma_th_minus": tm})
    d["lattice"]["initial_stress"] = "zero"
    sim = run(d)
    av = series(path, "avalanches")
    if a <= min(tp, tm):
        assert av.tolist() == [0] and series(path, "period").tolist() == [1]
        assert sim.state.counters["absorbing_cycle"] == 0
    else:
        assert av[0] > 0
    g = series(path, "strain", "stress")
    assert g.max() == a and g.min() == -a  # the turning points, exactly
    s = series(path, "stress", "stress")
    assert np.all(s <= tp) and np.all(s >= -tm)
    assert sim.rule.resync(sim.state, sim.op, apply=False) < 1e-12


# --------------------------------------------------------------------------- lattices
def test_stress_identity_and_stability_on_both_sides_over_many_reversals(tmp_path):
    """16×16 at γmax = 1.2 for 12 cycles (24 reversals, thousands of avalanches both ways), no intermediate
    recomputation: Σ = Σ(0) + γ + G ∗ ε holds to round-off, the mean stress is ⟨Σ0⟩ + γ − κ⟨ε⟩, every site
    ends within [−Σth⁻, Σth⁺], sites yielded in both directions, the strain is back at 0 exactly."""
    d = cyclic_scene(tmp_path / "r.h5", amplitude=1.2, cycles=12, recompute_every=0)
    sim = run(d)
    st_, c = sim.state, sim.state.counters
    assert c["cycle"] == 12 and c["strain"] == 0.0 and c["absorbing"] == 0
    assert sim.rule.resync(st_, sim.op, apply=False) < 1e-10
    mean = float(np.mean(st_["sigma0"])) + c["strain"] - float(np.mean(st_["eps"]))
    assert abs(float(np.mean(st_["sigma"])) - mean) < 1e-10
    assert np.all(st_["sigma"] <= st_["threshold"]) and np.all(st_["sigma"] >= -st_["threshold_minus"])
    g = series(tmp_path / "r.h5", "strain", "stress")
    assert g.max() == 1.2 and g.min() == -1.2
    assert np.sum(g == 1.2) == 12 and np.sum(g == -1.2) == 12
    eps = st_["eps"]
    assert eps.min() < 0.0 < eps.max()
    assert int(c["avalanches"]) > 1000


def test_absorbing_at_a_small_amplitude_and_not_at_a_large_one(tmp_path):
    """16×16: at γmax = 0.7 the cycles become elastic and the run stops early on an absorbing state
    (found by bitwise comparison); at γmax = 1.5 no state recurs in 15 cycles."""
    small = run(cyclic_scene(tmp_path / "s.h5", amplitude=0.7, cycles=100))
    s = summarize_run(str(tmp_path / "s.h5"))["observables"]["cyclic"]
    assert s["absorbing"] is True and s["period"] == 1 and s["cycles"] < 100
    assert small.state.counters["cycle"] == s["detected_cycle"]
    assert series(tmp_path / "s.h5", "distance")[-1] == 0.0
    run(cyclic_scene(tmp_path / "l.h5", amplitude=1.5, cycles=15))
    s = summarize_run(str(tmp_path / "l.h5"))["observables"]["cyclic"]
    assert s["absorbing"] is False and s["cycles"] == 15 and s["absorbing_cycle"] is None
    assert np.all(series(tmp_path / "l.h5", "distance") > 0.0)


def test_two_sided_and_one_sided_runs_agree_when_no_site_reaches_its_negative_threshold(tmp_path):
    """Under the monotonic quasistatic load no site comes near −Σth⁻: the two-sided run is the one-sided one,
    bit for bit (every state array and counter), draw for draw."""
    out = {}
    for two in (False, True):
        d = picard_scene(shape=(16, 16), avalanches=150, path=tmp_path / f"q{two}.h5", scheme="euler")
        if two:
            d["rule"]["two_sided"] = True
        sim = run(d)
        out[two] = ({k: v.copy() for k, v in sim.state.arrays.items()}, dict(sim.state.counters),
                    sim.streams.compiled("rule").copy())
    (a1, c1, r1), (a2, c2, r2) = out[False], out[True]
    assert np.all(a2["sigma"] > -a2["threshold_minus"])
    assert set(a2) - set(a1) == {"threshold_minus"}
    for k in a1:
        assert np.array_equal(a1[k], a2[k]), k
    assert c1 == c2 and np.array_equal(r1, r2)


# --------------------------------------------------------------------------- resume
def _child_run(scene, path):
    return forked_run(scene, path)


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork and POSIX signals")
def test_resume_after_sigkill_mid_cycle_is_bit_identical(tmp_path):
    """Checkpoints every 15 events (a cycle has hundreds): SIGKILL at random moments, resume, and every
    dataset of the run file (observables, checkpointed state and counters) equals the uninterrupted run's."""
    d = cyclic_scene(tmp_path / "ref.h5", amplitude=1.0, cycles=4, fft_threshold=4)
    d["output"].update(checkpoint_every_avalanches=15, flush_every=7)
    scene = validate_scene(d)
    Simulation(scene).run()
    ref = datasets(tmp_path / "ref.h5")
    t0 = time.perf_counter()
    _, status = os.waitpid(_child_run(scene, tmp_path / "timing.h5"), 0)
    duration = time.perf_counter() - t0
    assert os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0
    assert_identical(tmp_path / "timing.h5", ref)
    rng = random.Random(7)
    killed, phases = 0, set()
    for i in range(12):
        if killed >= 5:
            break
        out = tmp_path / f"k{i}.h5"
        pid = _child_run(scene, out)
        time.sleep(rng.uniform(0.1 * duration, 0.9 * duration))
        os.kill(pid, signal.SIGKILL)
        _, status = os.waitpid(pid, 0)
        if not os.WIFSIGNALED(status):
            assert_identical(out, ref)
            continue
        killed += 1
        if not out.exists():
            Simulation(scene).run(output=str(out))
        else:
            import json

            with read_run(out) as f:
                c = json.loads(f["checkpoint"].attrs["counters"])
                phases.add((int(c["cycle"]), int(c["phase"])))
            resume_run(out)
        assert_identical(out, ref)
        out.unlink()
    assert killed >= 3
    assert any(ph != 0 for _, ph in phases) or len(phases) >= 2, phases  # mid-cycle checkpoints were resumed


# --------------------------------------------------------------------------- the period of an absorbing state
class _Rule:
    @staticmethod
    def mean_stress(state):
        return float(np.mean(state["sigma"]))


def _strobes(states, max_period=4, tolerance=0.0):
    from ep_plugins.cyclic import Cyclic, CyclicConfig

    drv = Cyclic(CyclicConfig(max_period=max_period, tolerance=tolerance))
    s = State()
    n = len(states[0])
    s.add("eps", np.zeros(n))
    s.add("sigma", np.zeros(n))
    hist = s.add("strobe_eps", np.zeros((max_period, n)))
    hist[0] = 0.0
    for k in ("cycle", "absorbing", "cycle_avalanches"):
        s.counters[k] = 0
    s.counters["absorbing_cycle"] = -1
    drv.rule = _Rule()
    out = []
    for e in states:
        s["eps"][:] = e
        drv.strobe(s)
        out.append((int(s.counters["strobe_period"]), float(s.counters["strobe_distance"])))
    return out, s.counters


def test_the_period_of_an_absorbing_state_is_the_first_recurrence():
    A, B, C = [1.0, 0.0], [0.5, 0.25], [0.0, 2.0]
    out, c = _strobes([A, B, A])
    assert [p for p, _ in out] == [0, 0, 2] and out[-1][1] == 0.5
    assert (c["absorbing"], c["absorbing_cycle"], c["absorbing_period"]) == (1, 1, 2)
    out, c = _strobes([A, B, C, A])  # period 3 within max_period 4
    assert [p for p, _ in out] == [0, 0, 0, 3] and c["absorbing_cycle"] == 1
    out, c = _strobes([A, B, C, A], max_period=2)  # longer than max_period: not seen
    assert [p for p, _ in out] == [0, 0, 0, 0] and c["absorbing"] == 0
    out, c = _strobes([A, [1.0 + 1e-9, 0.0]])  # bitwise by default
    assert out[-1][0] == 0
    out, c = _strobes([A, [1.0 + 1e-9, 0.0]], tolerance=1e-8)
    assert out[-1][0] == 1


# --------------------------------------------------------------------------- refusals
def _refused(d):
    with pytest.raises(SceneError) as e:
        validate_scene(d)
    msg = str(e.value)
    assert "\n" not in msg
    return msg


def test_refusals_in_one_line(tmp_path):
    base = cyclic_scene(tmp_path / "x.h5")
    for scheme in ("exact", "local"):
        d = copy.deepcopy(base)
        d["numerics"]["scheme"] = scheme
        msg = _refused(d)
        assert msg.startswith("numerics.scheme") and "two-sided" in msg, msg
    d = copy.deepcopy(base)
    d["numerics"]["scheme"] = "auto"
    sim = Simulation(validate_scene(d))
    sim.build()
    assert sim.ctx.numerics.scheme == "euler"
    d = copy.deepcopy(base)
    d["rule"]["two_sided"] = False
    assert _refused(d).startswith("driver.cyclic")
    d = copy.deepcopy(base)
    d["rule"] = {"name": "picard", "sigma_th_minus": 0.5}
    assert _refused(d).startswith("rule.picard"), _refused(d)
    for key, bad in [("amplitude", float("inf")), ("amplitude", float("nan")), ("amplitude", -1.0), ("amplitude", 0.0),
                     ("amplitude", True), ("amplitude", "1"), ("cycles", True), ("cycles", 0), ("cycles", -3),
                     ("cycles", 2.5), ("cycles", float("inf")), ("max_period", 0), ("tolerance", -1e-3),
                     ("tolerance", float("nan")), ("max_period", False)]:
        d = copy.deepcopy(base)
        d["driver"][key] = bad
        assert _refused(d).startswith(f"driver.cyclic.{key}"), (key, bad)
    d = copy.deepcopy(base)
    d["rule"]["sigma_th_minus"] = float("inf")
    assert _refused(d).startswith("rule.picard.sigma_th_minus")


def test_the_progress_bar_counts_cycles(tmp_path, capsys):
    """ep run's bar for a cyclic run goes up to driver.cycles with the counter ``cycle``, not with the avalanches."""
    from types import SimpleNamespace

    from epframework.cli import _progress_for

    scene = validate_scene(cyclic_scene(tmp_path / "p.h5", cycles=7))
    prog = _progress_for(scene, bar=True)
    assert prog.total == 7 and prog.counter == "cycle"
    for cycle, avalanches in ((0, 50), (2, 400), (7, 900)):
        prog(SimpleNamespace(state=SimpleNamespace(counters={"cycle": cycle, "avalanches": avalanches,
                                                              "measured": avalanches, "strain": 0.0})))
        assert prog.bar.n == cycle
    prog.close()
    assert "cycle" in capsys.readouterr().err


# --------------------------------------------------------------------------- distances under a two-sided rule
def test_distance_histogram_takes_the_distance_in_the_direction_of_loading(tmp_path):
    """Under cycles the histogram of x_i is of Σth⁺ − Σ_i while the strain rises and of Σth⁻ + Σ_i while it falls
    (side: loading), or of the smaller of the two (side: nearest): both equal histograms of the distances taken
    by hand from the state after every measured avalanche (a test observable), and they differ from each other.
    xmin records the driver's step, the loading-direction distance of the weakest site."""
    from typing import Literal

    from epframework.api import Observable, PluginConfig
    from epframework.registry import get_registry

    class ByHandConfig(PluginConfig):
        name: Literal["by_hand_distances_test"] = "by_hand_distances_test"

    class ByHand(Observable):
        """Every site's distance in the loading direction and to the nearer threshold, after each avalanche."""

        Config = ByHandConfig

        def start(self, ctx, rec):
            super().start(ctx, rec)
            self.rows = []

        def after_avalanche(self, state, load, event):
            up = state["threshold"] - state["sigma"]
            down = state["threshold_minus"] + state["sigma"]
            self.rows.append((down if int(state.counters["phase"]) == 1 else up, np.minimum(up, down)))

    get_registry().add(ByHand, source="tests/test_cyclic.py")
    p = tmp_path / "d.h5"
    d = cyclic_scene(p, shape=(8, 8), amplitude=1.1, cycles=3, driver={"stop_when_absorbing": False},
                     rule={"sigma_th_minus": 0.4})  # asymmetric: the nearer threshold is often not the loaded one
    d["observables"] = [{"name": "distance_histogram", "lin_max": 3.0, "lin_bins": 300},
                        {"name": "distance_histogram", "label": "near", "side": "nearest", "lin_max": 3.0,
                         "lin_bins": 300},
                        {"name": "by_hand_distances_test"}, {"name": "xmin"}]
    sim = Simulation(validate_scene(d))
    sim.run(force=True)
    by_hand = next(o for o in sim.observables if isinstance(o, ByHand))
    assert len(by_hand.rows) > 50
    edges = np.linspace(0.0, 3.0, 301)
    loading = sum(np.histogram(r[0], edges)[0] for r in by_hand.rows)
    nearest = sum(np.histogram(r[1], edges)[0] for r in by_hand.rows)
    with read_run(p) as f:
        got_loading = np.asarray(f["observables/distance_histogram/lin_counts"][()])
        got_nearest = np.asarray(f["observables/near/lin_counts"][()])
        xmin = np.asarray(f["observables/xmin/x_min"][()])
    assert np.array_equal(got_loading, loading) and np.array_equal(got_nearest, nearest)
    assert not np.array_equal(loading, nearest)
    assert xmin.min() >= 0.0 and xmin.size > 50


def test_the_driver_says_which_cycle_and_leg_it_is_in(tmp_path):
    """Driver.phase for the progress lines: the cycle under way, its leg, the sites the last cycle changed
    (the counter the stroboscopic comparison writes), and the absorbing state once found."""
    seen = []

    def note(sim):
        c = sim.state.counters
        seen.append((sim.driver.phase(sim.state), int(c["cycle"]), int(c["phase"]), int(c["strobe_changed"])))

    sim = Simulation(validate_scene(cyclic_scene(tmp_path / "p.h5", amplitude=0.7, cycles=100)))
    sim.run(progress=note, force=True)
    legs = ("0 → +γmax", "+γmax → −γmax", "−γmax → 0")
    absorbed = [t for t in seen if t[0].startswith("absorbing since cycle ")]
    assert absorbed and seen[-1][0] == absorbed[0][0]
    for text, cycle, leg, changed in seen:
        if text.startswith("absorbing"):
            assert text == f"absorbing since cycle {sim.state.counters['absorbing_cycle']} (period 1)"
            continue
        assert text.startswith(f"cycle {cycle + 1} of 100, {legs[leg]}")
        assert (f"; the last cycle changed {changed} sites" in text) == (cycle > 0)
    assert {leg for _, _, leg, _ in seen} == {0, 1, 2}
