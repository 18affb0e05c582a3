"""Every scene has one of two outcomes: refused in one line naming the field, or run, interrupted and
resumed to exactly what an uninterrupted run gives. Hypothesis draws scenes whose fields take edge values
(inf, NaN, −0.0, 1e30, booleans, huge integers, unicode, wrong types) and YAML texts with duplicate keys."""
import math
import os
import re
import signal

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reliability_helpers import assert_identical, scratch_files, small_scene
from test_scene_fuzz import names_a_field

from epframework.config import load_scene
from epframework.errors import EPError, Interrupted, SceneError
from epframework.simulation import Simulation, resume_run

pytestmark = pytest.mark.slow  # runs of drawn scenes


def interrupt_at(n):
    """SIGINT to this process after avalanche ``n``: the run checkpoints after the next one and stops."""
    sent = []

    def progress(sim):
        if sim.state.counters["avalanches"] == n and not sent:
            sent.append(1)
            os.kill(os.getpid(), signal.SIGINT)

    return progress


FIELDS = [
    ("lattice", "shape"), ("lattice", "initial_std"), ("lattice", "initial_stress"),
    ("kernel", "kappa"), ("rule", "tau_on"), ("rule", "tau_off"), ("rule", "sigma_th"),
    ("driver", "avalanches"), ("driver", "transient_strain"), ("driver", "transient_failures_per_site"),
    ("numerics", "dt"), ("numerics", "fft_threshold"), ("numerics", "recompute_every"), ("numerics", "max_steps"),
    ("numerics", "dtype"), ("output", "flush_every"), ("output", "checkpoint_every_s"),
    ("output", "checkpoint_every_avalanches"), ("seed",), ("description",),
    ("observables", 1, "every"), ("observables", 1, "log_min"), ("observables", 1, "lin_max"),
]
EDGE = [math.inf, -math.inf, math.nan, -0.0, 0.0, 1e30, -1, 1, 2, 3, 0.5, 0.01, True, False, 2**63 - 1, 2**63,
        2**64, 10**30, -(2**63), "", "ü", "1", "1:30", "\u2028x", None, [], [True, True], [4, 4], [3], 1e-300,
        "auto", "measured", "float32"]

# values a physicist might well write, so that many drawn scenes are valid and run (in odd corners)
PLAUSIBLE = {
    "shape": [[3, 5], [8, 4], [6, 6]], "initial_std": [0.0, 0.3], "initial_stress": ["zero", "iid"],
    "kappa": [0.5, 2.0], "tau_on": [0.3, 5.0], "tau_off": [0.2, 3.0], "sigma_th": [0.5, 2.0],
    "avalanches": [1, 7], "transient_strain": [0.0, 0.5], "transient_failures_per_site": [0.0],
    "dt": [0.1, 0.3, 1e-3], "fft_threshold": [0, 1, 4, 10**9, "measured"], "recompute_every": [0, 1, 3],
    "max_steps": [100_000], "dtype": ["float32"], "flush_every": [1, 3], "checkpoint_every_s": [0, 1e-9, 3600],
    "checkpoint_every_avalanches": [1, 2], "seed": [0, 2**63 - 1], "description": ["σ → ∞, ü", "\u2028"],
    "every": [2], "log_min": [1e-3], "lin_max": [1.0],
}

LOCATION = re.compile(r"^(lattice|kernel|rule|driver|numerics|output|observables\[\d\])[\w.\[\]']*: ")


@st.composite
def scene_texts(draw):
    d = small_scene("PATH", shape=(4, 4), avalanches=12, every=0, flush_every=2)
    d["driver"]["transient_strain"] = 0.2
    for _ in range(draw(st.integers(1, 2))):
        path = draw(st.sampled_from(FIELDS))
        obj = d
        for k in path[:-1]:
            obj = obj[k]
        obj[path[-1]] = draw(st.sampled_from(EDGE) | st.sampled_from(PLAUSIBLE[path[-1]]))
    text = yaml.safe_dump(d, allow_unicode=True)
    if draw(st.integers(0, 7)) == 0:  # a key given twice (the later value would win silently)
        text += draw(st.sampled_from(["seed: 5\n", "lattice: {shape: [4, 4]}\n", "numerics: {dt: 0.05}\n"]))
    return text


@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
@given(scene_texts())
def test_a_scene_is_refused_or_runs_and_resumes_identically(tmp_path_factory, text):
    d = tmp_path_factory.mktemp("o")
    scene_file = d / "s.yaml"
    scene_file.write_text(text.replace("PATH", str(d / "r.h5")), encoding="utf-8")
    try:
        scene = load_scene(scene_file)
    except SceneError as e:
        msg = str(e)
        assert "\n" not in msg
        assert msg.startswith(f"{scene_file}: malformed YAML") or names_a_field(msg, yaml.safe_load(text)), msg
        return
    a, b = d / "a.h5", d / "b.h5"
    try:
        Simulation(scene).run(output=str(a), progress=interrupt_at(5))
    except Interrupted:
        pass
    except EPError as e:  # refused when the run is built: before any file, one line naming the field
        msg = str(e)
        assert LOCATION.match(msg) and "\n" not in msg, msg
        assert not a.exists() and scratch_files(a) == []
        return
    try:
        Simulation(scene).run(output=str(b), progress=interrupt_at(2))
    except Interrupted:
        try:
            resume_run(b, progress=interrupt_at(5))
        except Interrupted:
            pass
    assert_identical(b, a)
