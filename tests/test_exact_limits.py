"""Limits of the exact scheme in its own units, and a stop inside a long avalanche.

- the compiled loop pauses every ``ExactAvalanche.PAUSE_WORK`` kernel evaluations and goes on at entry 2:
  a run that pauses every few thousand evaluations is bit for bit the one that pauses every few million;
- a stop request seen at a pause gives the avalanche up: the checkpoint holds the state before it and
  its load, and the resumed run is bit for bit the uninterrupted one (in process, and through `ep run`
  with a real SIGTERM in the middle of a segment that the progress output reports running);
- scenes that would run (almost) for ever are refused at once or stopped in one line naming the field:
  tau_on far below tau_off, a strain rate far below the stress scale per tau_on, an avalanche past
  numerics.max_work (κ → 0, an imposed stress above every threshold);
- the strain budget follows the stress scale: a scene in stress units of 2^-20 runs the same events.
"""
import json
import signal
import subprocess
import time

import h5py
import numpy as np
import pytest
import yaml
from reliability_helpers import assert_identical, checkpoint_avalanches, cli_env, ep_cmd, small_scene

from epframework.config import validate_scene
from epframework.engine.exact import ExactAvalanche
from epframework.errors import Interrupted, RunError, SceneError
from epframework.simulation import Simulation, resume_run

SMALL_PAUSE = 3000  # kernel evaluations: a 16×16 avalanche of a few events pauses already


def _scene(path, **kw):
    kw.setdefault("scheme", "exact")
    d = small_scene(path, shape=(16, 16), avalanches=150, every=40, **kw)
    d["observables"] = [{"name": "xmin"}, {"name": "avalanches"}, {"name": "stress"}]
    return d


def _counting_pauses(sim):
    """Wrap the simulation's watcher: count the pauses of each avalanche."""
    pauses = {}
    watch = sim.ctx.watch

    def counted(events, active):
        n = int(sim.state.counters["avalanches"])
        pauses[n] = pauses.get(n, 0) + 1
        return watch(events, active)
    sim.ctx.watch = counted
    return pauses


def test_pausing_often_leaves_the_run_bit_identical(tmp_path, monkeypatch):
    ref = tmp_path / "ref.h5"
    Simulation(validate_scene(_scene(ref))).run()
    monkeypatch.setattr(ExactAvalanche, "PAUSE_WORK", SMALL_PAUSE)
    out = tmp_path / "paused.h5"
    sim = Simulation(validate_scene(_scene(out)))
    pauses = _counting_pauses(sim)
    sim.run()
    assert sum(pauses.values()) > 100 and len(pauses) > 20  # pauses between events and within thinning
    assert_identical(out, ref)


def test_a_stop_inside_an_avalanche_checkpoints_before_it_and_resumes_bit_identically(tmp_path, monkeypatch):
    ref = tmp_path / "ref.h5"
    Simulation(validate_scene(_scene(ref))).run()
    monkeypatch.setattr(ExactAvalanche, "PAUSE_WORK", SMALL_PAUSE)
    out = tmp_path / "r.h5"
    sim = Simulation(validate_scene(_scene(out)))
    watch = sim.ctx.watch
    seen = []

    def stop_in_avalanche_90(events, active):  # a signal arriving while avalanche 90 runs
        n = int(sim.state.counters["avalanches"])
        if n >= 90 and not seen:
            seen.append((n, events, active))
            sim.request_stop(signal.SIGTERM)
        return watch(events, active)
    sim.ctx.watch = stop_in_avalanche_90
    with pytest.raises(Interrupted) as e:
        sim.run()
    (n, events, _), = seen
    assert e.value.signum == signal.SIGTERM and e.value.avalanches == n and events > 0
    with h5py.File(out) as f:
        g = f["checkpoint"]
        assert g.attrs["reason"] == b"signal" and int(g.attrs["avalanches"]) == n  # avalanche n not counted
        pending = json.loads(g.attrs["pending_load"])
        assert pending["type"] == "Load" and pending["fields"]["trigger"] >= 0
    resume_run(out)
    assert_identical(out, ref)
    with h5py.File(out) as f:  # the next checkpoints carry no pending load
        assert "pending_load" not in f["checkpoint"].attrs


def test_an_edited_pending_load_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(ExactAvalanche, "PAUSE_WORK", SMALL_PAUSE)
    out = tmp_path / "r.h5"
    sim = Simulation(validate_scene(_scene(out)))
    watch = sim.ctx.watch

    def stop(events, active):
        if sim.state.counters["avalanches"] >= 30:
            sim.request_stop(signal.SIGINT)
        return watch(events, active)
    sim.ctx.watch = stop
    with pytest.raises(Interrupted):
        sim.run()
    with h5py.File(out, "r+") as f:
        a = f["checkpoint"].attrs
        d = json.loads(a["pending_load"])
        d["fields"]["trigger"] += 1
        a["pending_load"] = np.bytes_(json.dumps(d))
    with pytest.raises(RunError, match="does not match its checksum"):
        resume_run(out)


def _creep(path, sample_time):
    return {"lattice": {"shape": [16, 16], "initial_stress": "compatible", "initial_std": 0.3},
            "kernel": {"name": "eshelby", "kappa": 0.0}, "rule": {"name": "picard"},
            "driver": {"name": "stress", "stress": 1.0, "duration": 2 * sample_time, "sample_time": sample_time,
                       "transient_time": 0.0},
            "observables": [{"name": "flow"}], "numerics": {"scheme": "exact"},
            "output": {"path": str(path), "progress_every_s": 0.5, "checkpoint_every_s": 0}, "seed": 1}


def _sigterm_inside_a_segment(tmp_path, data, unit):
    """Run ``data`` uninterrupted, then through `ep run` with SIGTERM sent once the heartbeat reports a segment
    running (``unit`` so far: events or steps): exit 143 with the resume command, that segment not counted (given
    up, its load kept as ``pending_load``), and the resume through `ep run` identical to the uninterrupted run."""
    ref = tmp_path / "ref.h5"
    data["output"]["path"] = str(ref)
    Simulation(validate_scene(data)).run()
    scene = tmp_path / "scene.yaml"
    scene.write_text(yaml.safe_dump(data))
    out = tmp_path / "r.h5"
    p = subprocess.Popen(ep_cmd("run", scene, "-o", out), env=cli_env(), stderr=subprocess.PIPE, text=True)
    running = None
    lines = []
    assert p.stderr is not None
    for line in p.stderr:
        lines.append(line)
        if "still running" in line and f"{unit} so far" in line:
            running = int(line.split("segment ")[1].split()[0])  # the segment reported running (by that name)
            break
    assert running is not None, "".join(lines)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 143, err
    assert "continue with: ep run --resume" in err and "Traceback" not in err
    assert checkpoint_avalanches(out) == running  # given up: the reported segment is not counted
    with h5py.File(out) as f:
        assert json.loads(f["checkpoint"].attrs["pending_load"])["type"] == "TimedLoad"
    r = subprocess.run(ep_cmd("run", "--resume", out, "-q"), env=cli_env(), capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert_identical(out, ref)


@pytest.mark.slow
def test_sigterm_inside_a_long_segment_through_the_cli(tmp_path):
    """A segment of imposed stress lasting seconds: the progress output reports it running (events,
    active sites), SIGTERM then stops the run before the segment ends (the checkpoint counts no
    segment finished after the one reported), exit 143, and the resume through `ep run` is identical."""
    _sigterm_inside_a_segment(tmp_path, _creep(tmp_path / "ref.h5", 12.0), "events")


def _rate_euler(path, sample_strain):
    """Euler, strain rate 0.01 at L = 32 with dt = 0.05: a segment of 2000 steps per unit of sample strain, nearly
    every one of them run (the flow keeps sites active)."""
    return {"lattice": {"shape": [32, 32], "initial_stress": "compatible", "initial_std": 0.3},
            "kernel": {"name": "eshelby", "kappa": 1.0}, "rule": {"name": "picard"},
            "driver": {"name": "strain_rate", "rate": 0.01, "transient_strain": 0.0, "strain": 2 * sample_strain,
                       "sample_strain": sample_strain},
            "observables": [{"name": "flow"}], "numerics": {"scheme": "euler", "dt": 0.05},
            "output": {"path": str(path), "progress_every_s": 0.5, "checkpoint_every_s": 0}, "seed": 1}


def test_a_long_euler_segment_pauses_without_changing_its_trajectory(tmp_path, monkeypatch):
    """Segments of 2·10⁴ steps paused every 700 steps run (quota lowered for the test; FFT hand-offs between the
    pauses: the quota counts down across them): the run is bit for bit the run whose segments never pause, and
    the watcher was asked at every pause, with the steps done so far."""
    from epframework.engine import timed

    asked = []
    watch = Simulation._watch_avalanche

    def counting(self, events, active, what="events"):
        asked.append((events, what))
        return watch(self, events, active, what)

    monkeypatch.setattr(Simulation, "_watch_avalanche", counting)
    monkeypatch.setattr(timed, "pause_quota", lambda n: 700)
    paused = tmp_path / "paused.h5"
    Simulation(validate_scene(_rate_euler(paused, 10.0))).run()
    assert len(asked) >= 2 * (20000 // 700 - 1) and {w for _, w in asked} == {"steps"}
    assert all(0 < e < 20000 for e, _ in asked)
    monkeypatch.setattr(timed, "pause_quota", lambda n: 10**12)
    whole = tmp_path / "whole.h5"
    n = len(asked)
    Simulation(validate_scene(_rate_euler(whole, 10.0))).run()
    assert len(asked) == n  # no pause
    assert_identical(paused, whole)


@pytest.mark.slow
def test_sigterm_inside_a_long_euler_segment_through_the_cli(tmp_path):
    """Under Euler, a strain-rate segment of 5·10⁵ steps (seconds): the progress output reports it running
    (steps so far, active sites), SIGTERM then stops the run within the segment (exit 143, the segment given up
    and its load kept in the checkpoint), and the resume through `ep run` is identical to the run never stopped."""
    _sigterm_inside_a_segment(tmp_path, _rate_euler(tmp_path / "ref.h5", 250.0), "steps")


# --------------------------------------------------------------------------- limits
def _one_line(exc):
    msg = str(exc.value)
    assert "\n" not in msg
    return msg


def test_tau_on_far_below_tau_off_is_refused_at_once_under_exact_and_runs_euler_under_auto(tmp_path):
    d = _scene(tmp_path / "a.h5")
    d["rule"].update(tau_on=1e-7)
    t0 = time.perf_counter()
    with pytest.raises(SceneError) as e:
        Simulation(validate_scene(d))
    msg = _one_line(e)
    assert msg.startswith("rule.picard: tau_on = 1e-07") and "numerics.scheme: euler" in msg
    assert time.perf_counter() - t0 < 60  # refused when built, not after running
    d["numerics"]["scheme"] = "auto"
    d["driver"]["avalanches"] = 20
    path = Simulation(validate_scene(d)).run()
    with h5py.File(path) as f:
        assert f["numerics"].attrs["scheme"] == "euler"
    d["rule"].update(tau_on=1e-3)  # tau_off/tau_on = 1000: still the exact scheme's
    d["numerics"]["scheme"] = "auto"
    d["output"]["path"] = str(tmp_path / "b.h5")
    path = Simulation(validate_scene(d)).run()
    with h5py.File(path) as f:
        assert f["numerics"].attrs["scheme"] == "exact"


def test_a_strain_rate_far_below_the_stress_scale_per_tau_on_is_refused(tmp_path):
    d = {"lattice": {"shape": [16, 16], "initial_stress": "compatible", "initial_std": 0.1},
         "kernel": {"name": "eshelby", "kappa": 1.0}, "rule": {"name": "picard"},
         "driver": {"name": "strain_rate", "rate": 1e-12, "transient_strain": 0.1, "strain": 0.1,
                    "sample_strain": 0.01},
         "observables": [{"name": "flow"}], "numerics": {"scheme": "exact"},
         "output": {"path": str(tmp_path / "r.h5")}, "seed": 1}
    with pytest.raises(SceneError) as e:
        Simulation(validate_scene(d)).run()
    msg = _one_line(e)
    assert msg.startswith("driver.strain_rate.rate = 1e-12") and "driver quasistatic" in msg


def test_an_avalanche_past_max_work_stops_in_one_line(tmp_path):
    d = _scene(tmp_path / "k.h5", kernel={"name": "eshelby", "kappa": 1e-6}, max_work=2e7)
    with pytest.raises(RunError) as e:
        Simulation(validate_scene(d)).run()
    msg = _one_line(e)
    assert "did more than numerics.max_work = 2e+07 kernel evaluations" in msg and "κ = 1e-06" in msg
    assert "raise numerics.max_work" in msg


def test_an_imposed_stress_above_every_threshold_stops_at_max_work_naming_the_active_block(tmp_path):
    d = _creep(tmp_path / "s.h5", 1.0)
    d["driver"]["stress"] = 1e6
    d["lattice"]["shape"] = [24, 24]
    d["numerics"]["max_work"] = 1e9
    t0 = time.perf_counter()
    with pytest.raises(RunError) as e:
        Simulation(validate_scene(d)).run()
    msg = _one_line(e)
    assert "numerics.max_work = 1e+09" in msg and "diagonalizes the active block" in msg
    assert "numerics.scheme: euler" in msg
    assert time.perf_counter() - t0 < 120


def test_the_strain_budget_follows_the_stress_scale(tmp_path):
    """Stresses, thresholds and strains all in units of 2^-20 (exact in floating point): the budget scales
    with them, so the scene runs the same events and its sizes are those of the unit scene × 2^-20."""
    u = 2.0 ** -20
    runs = {}
    for name, unit in (("one", 1.0), ("small", u)):
        d = _scene(tmp_path / f"{name}.h5")
        d["driver"]["transient_strain"] = 0.5 * unit
        d["rule"].update(sigma_th=unit)
        d["lattice"].update(initial_std=0.1 * unit)
        d["driver"]["avalanches"] = 60
        sim = Simulation(validate_scene(d))
        sim.run()
        with h5py.File(tmp_path / f"{name}.h5") as f:
            runs[name] = (sim.engine_stats(), f["observables/avalanches/size"][()])
    (st1, s1), (stu, su) = runs["one"], runs["small"]
    assert s1.size == su.size and np.array_equal(s1 * u, su)
    for k in ("events", "proposals", "syncs", "budget_syncs"):
        assert st1[k] == stu[k], k


def test_pausing_never_goes_through_the_compile_path(tmp_path, monkeypatch):
    """The loop re-entered at every pause (entry 2) takes numba's fast dispatch, as entries 0 and 1 do:
    after warm-up, 40 avalanches that pause often call ``Dispatcher._compile_for_args`` at most twice."""
    from numba.core.dispatcher import Dispatcher

    monkeypatch.setattr(ExactAvalanche, "PAUSE_WORK", SMALL_PAUSE)
    sim = Simulation(validate_scene(_scene(tmp_path / "r.h5")))
    pauses = _counting_pauses(sim)
    sim.build()
    st, rule, c = sim.state, sim.rule, sim.state.counters

    def step():
        load = sim.driver.load(st, rule)
        rule.relax(st, sim.op, load)
        c["avalanches"] += 1
    for _ in range(30):
        step()
    calls = []
    orig = Dispatcher._compile_for_args

    def counting(self, *a, **kw):
        calls.append(self.py_func.__name__)
        return orig(self, *a, **kw)
    monkeypatch.setattr(Dispatcher, "_compile_for_args", counting)
    before = sum(pauses.values())
    for _ in range(40):
        step()
    assert sum(pauses.values()) - before > 20
    assert len(calls) <= 2, calls[:5]
