"""Hypothesis: random valid combinations of law pieces and schemes (rule ``lattice_law``) build and run
a few avalanches on random small 2D/3D boxes with finite stress and exact bookkeeping; invalid
combinations are refused at validation in one line."""
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ep_plugins.lattice_law import ONSETS, RELAXATIONS, RENEWALS, SCHEMES
from epframework.config import validate_scene
from epframework.errors import SceneError
from epframework.simulation import Simulation


def scene(path, shape, rule, kernel, avalanches=6, seed=0):
    return {"lattice": {"shape": list(shape)}, "kernel": kernel, "rule": {"name": "lattice_law", **rule},
            "driver": {"name": "quasistatic", "avalanches": avalanches, "transient_strain": 0.0},
            "observables": [], "numerics": {"dt": 0.1, "max_steps": 200_000}, "output": {"path": str(path)},
            "seed": seed}


def fits(scheme, table):
    return sorted(k for k, f in table.items() if SCHEMES[scheme] in f)


@st.composite
def valid_combo(draw):
    scheme = draw(st.sampled_from(sorted(SCHEMES)))
    rule = {"scheme": scheme, "onset": draw(st.sampled_from(fits(scheme, ONSETS))),
            "relaxation": draw(st.sampled_from(fits(scheme, RELAXATIONS))),
            "renewal": draw(st.sampled_from(fits(scheme, RENEWALS))),
            "threshold_std": draw(st.floats(0.0, 0.4)), "noise_std": draw(st.floats(0.0, 0.05))}
    dim = draw(st.sampled_from([2, 3]))
    shape = [draw(st.integers(3, 10 if dim == 2 else 5)) for _ in range(dim)]
    return rule, shape, draw(st.integers(0, 2**31 - 1))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(combo=valid_combo())
@pytest.mark.slow
def test_valid_combinations_run_with_exact_bookkeeping(tmp_path, combo):
    rule, shape, seed = combo
    kernel = {"name": "eshelby", "kappa": 1.0} if rule["scheme"] == "picard" else {"name": "eshelby_normalized"}
    sim = Simulation(validate_scene(scene(tmp_path / "c.h5", shape, rule, kernel, seed=seed)))
    sim.build()
    s, op = sim.state, sim.op
    n = s["sigma"].size
    for _ in range(6):
        load = sim.driver.load(s, sim.rule)
        ev = sim.rule.relax(s, sim.op, load)
        s.counters["avalanches"] += 1
        assert np.isfinite(ev.size)
    assert np.all(np.isfinite(s["sigma"])) and np.all(s["threshold"] > 0)
    # the q = 0 identity, exactly: mean(Σ) − mean(Σ(0)) = γ − κ Σ_i ε_i / N
    lhs = float(s["sigma"].mean()) - float(s["sigma0"].mean())
    assert abs(lhs - (s.counters["strain"] - op.kappa * float(s["eps"].sum()) / n)) < 1e-9
    assert sim.rule.resync(s, op, apply=False) < 1e-9  # Σ = Σ(0) + γ + G ∗ ε
    if rule["scheme"] == "picard":
        assert not s["active"].any()
    if rule["onset"] != "thermal":  # every site stable at the end (thermal onset also fires below threshold)
        x = sim.rule.distances(s) if rule["scheme"] == "picard" else s["threshold"] - np.abs(s["sigma"])
        assert np.all(x >= 0) if rule["scheme"] == "picard" else np.all(x > 0)


@st.composite
def invalid_combo(draw):
    scheme = draw(st.sampled_from(sorted(SCHEMES)))
    slot, table = draw(st.sampled_from([("onset", ONSETS), ("relaxation", RELAXATIONS)]))
    wrong = [k for k, f in table.items() if SCHEMES[scheme] not in f]
    rule = {"scheme": scheme, "onset": fits(scheme, ONSETS)[0], "relaxation": fits(scheme, RELAXATIONS)[0]}
    rule[slot] = draw(st.sampled_from(wrong))
    return rule, slot


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(combo=invalid_combo())
def test_invalid_combinations_are_refused_in_one_line(tmp_path, combo):
    rule, slot = combo
    with pytest.raises(SceneError) as e:
        validate_scene(scene(tmp_path / "x.h5", [4, 4], rule, {"name": "eshelby"}))
    msg = str(e.value)
    assert "\n" not in msg, msg
    assert msg.startswith(f"rule.lattice_law: {slot} = {rule[slot]} is not a piece of the "), msg
    assert f"scheme {rule['scheme']} runs" in msg


def test_lattice_law_with_the_picard_pieces_is_bit_identical_to_picard(tmp_path):
    runs = []
    for rule in ({"name": "picard"}, {"name": "lattice_law"}):
        d = scene(tmp_path / f"{rule['name']}.h5", [12, 12], {}, {"name": "eshelby", "kappa": 1.0}, avalanches=100)
        d["rule"] = rule
        sim = Simulation(validate_scene(d))
        sim.run()
        runs.append(sim.state)
    for k in ("sigma", "eps", "active", "threshold"):
        assert np.array_equal(runs[0][k], runs[1][k])


# --------------------------------------------------------------------------- schemes and drivers
DRIVERS = {
    "quasistatic": {"name": "quasistatic", "avalanches": 3, "transient_strain": 0.0},
    "strain_rate": {"name": "strain_rate", "rate": 0.01, "sample_strain": 0.01, "strain": 0.02,
                    "transient_strain": 0.0},
    "stress": {"name": "stress", "stress": 0.3, "duration": 1.0, "sample_time": 0.5},
}


def runnable(rule, numerics_scheme, driver):
    """Which field refuses a combination (None: it runs), stated from the physics of the schemes: the
    exact scheme integrates time-stepped laws with the delayed onset only; a finite strain rate needs
    a time-stepped law (the kinetic Monte Carlo of event-driven laws runs under imposed stress only)."""
    ts = SCHEMES[rule["scheme"]] == "time_stepped"
    if numerics_scheme == "exact" and (not ts or rule["onset"] != "delayed"):
        return "numerics.scheme"
    if driver == "strain_rate" and not ts:
        return "driver.strain_rate"
    return None


@st.composite
def scheme_combo(draw):
    scheme = draw(st.sampled_from(sorted(SCHEMES)))
    rule = {"scheme": scheme, "onset": draw(st.sampled_from(fits(scheme, ONSETS))),
            "relaxation": draw(st.sampled_from(fits(scheme, RELAXATIONS))),
            "renewal": draw(st.sampled_from(fits(scheme, RENEWALS))), "threshold_std": draw(st.floats(0.0, 0.3))}
    shape = [draw(st.integers(3, 8)) for _ in range(2)]
    return rule, draw(st.sampled_from(["auto", "euler", "exact"])), draw(st.sampled_from(sorted(DRIVERS))), shape


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(combo=scheme_combo())
def test_schemes_and_drivers_run_or_are_refused_at_validation(tmp_path, combo):
    """Every numerics.scheme × time-driven or quasistatic driver × law of lattice_law either runs (a few
    avalanches or segments, Σ = Σ(0) + γ + G ∗ ε) or is refused at validation in one line naming the field."""
    rule, numerics_scheme, driver, shape = combo
    ts = SCHEMES[rule["scheme"]] == "time_stepped"
    if driver == "stress":  # imposed stress needs a stress-conserving kernel
        kernel = {"name": "eshelby", "kappa": 0.0} if ts else {"name": "eshelby_normalized", "mode": "stress"}
    else:
        kernel = {"name": "eshelby", "kappa": 1.0} if ts else {"name": "eshelby_normalized"}
    d = scene(tmp_path / "s.h5", shape, rule, kernel)
    d["driver"] = DRIVERS[driver]
    d["numerics"]["scheme"] = numerics_scheme
    d["numerics"]["max_steps"] = 100_000
    if driver != "quasistatic":
        d["observables"] = [{"name": "flow"}]
    field = runnable(rule, numerics_scheme, driver)
    if field is not None:
        with pytest.raises(SceneError) as e:
            validate_scene(d)
        msg = str(e.value)
        assert "\n" not in msg and msg.startswith(f"{field}:"), msg
        return
    sim = Simulation(validate_scene(d))
    sim.build()
    s = sim.state
    for _ in range(3):
        ev = sim.rule.relax(s, sim.op, sim.driver.load(s, sim.rule))
        s.counters["avalanches"] += 1
        assert np.isfinite(ev.size)
    assert np.all(np.isfinite(s["sigma"]))
    assert sim.rule.resync(s, sim.op, apply=False) < 1e-9
