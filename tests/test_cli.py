"""The README's done-when command, end to end through the CLI."""
import json
import subprocess
import sys
from pathlib import Path

import h5py
import pytest

pytestmark = pytest.mark.slow  # runs of the CLI in subprocesses

ROOT = Path(__file__).parent.parent


def ep(*args, **kw):
    return subprocess.run([sys.executable, "-m", "epframework.cli", *args], capture_output=True, text=True, **kw)


def test_run_and_show_json(tmp_path):
    out = tmp_path / "r.h5"
    r = ep("run", str(ROOT / "configs" / "picard2d.yaml"), "--set", "lattice.shape=[32,32]", "--set",
           "driver.avalanches=3000", "--set", "numerics.dt=0.05", "--set", "seed=1", "--output", str(out))
    assert r.returncode == 0, r.stderr
    r = ep("show", str(out), "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["scene"]["lattice"]["shape"] == [32, 32]
    assert d["versions"]["epframework"] and "rule.picard" in d["versions"]["plugins"]
    o = d["observables"]
    assert o["xmin"]["count"] == 3000 and o["xmin"]["sem"] > 0 and 0 < o["xmin"]["mean"] < 0.05
    assert 0.6 < o["stress"]["mean"] < 0.9 and o["stress"]["sem"] > 0
    assert o["avalanches"]["count"] == 3000 and o["avalanches"]["size_mean"] > 0
    h = o["distance_histogram"]
    assert len(h["log_edges"]) == len(h["P"]) + 1 == len(h["P_err"]) + 1 and len(h["lin_edges"]) == len(h["lin_P"]) + 1
    assert d["timing"]["wall_s"] > 0 and d["timing"]["steps"] > 0
    # readable with plain h5py, as docs/output.md says
    with h5py.File(out) as f:
        assert json.loads(f.attrs["scene"])["seed"] == 1
        assert f["observables/xmin/x_min"].shape == (3000,)
        assert f["observables/xmin/x_min"].maxshape == (None,)
    # the human summary
    r = ep("show", str(out))
    assert "xmin" in r.stdout and "±" in r.stdout
    # no silent overwrite
    r = ep("run", str(ROOT / "configs" / "picard2d.yaml"), "--output", str(out))
    assert r.returncode == 2 and "--force" in r.stderr


def test_schema_and_plugins():
    r = ep("schema")
    s = json.loads(r.stdout)
    assert "kernel" in s["properties"] and "EshelbyConfig" in s["$defs"]
    r = ep("plugins")
    for name in ("eshelby", "picard", "quasistatic", "xmin", "distance_histogram", "avalanches", "stress"):
        assert name in r.stdout


def test_show_missing_file(tmp_path):
    r = ep("show", str(tmp_path / "nope.h5"))
    assert r.returncode == 2 and r.stderr.startswith("error:") and "Traceback" not in r.stderr


def test_extend_to_lengthens_a_complete_run_and_is_refused_in_one_line_otherwise(tmp_path):
    out = tmp_path / "r.h5"
    base = ["--set", "lattice.shape=[12,12]", "--set", "driver.transient_strain=0.5", "--set", "driver.prepare=null",
            "--set", "driver.transient_all_yielded=false", "--quiet"]
    r = ep("run", str(ROOT / "configs" / "picard2d.yaml"), *base, "--set", "driver.avalanches=100", "-o", str(out))
    assert r.returncode == 0, r.stderr
    for args, msg in [(["run", str(ROOT / "configs" / "picard2d.yaml"), "--extend-to", "200"], "--resume"),
                      (["run", "--resume", str(out), "--extend-to", "100"], "driver.avalanches = 100"),
                      (["run", "--resume", str(out), "--extend-to", "0"], "--extend-to 0: must be")]:
        r = ep(*args)
        assert r.returncode == 2 and msg in r.stderr and len(r.stderr.strip().splitlines()) == 1, (args, r.stderr)
    r = ep("run", "--resume", str(out), "--extend-to", "250", "--quiet")
    assert r.returncode == 0, r.stderr
    with h5py.File(out) as f:
        assert f["observables/xmin/x_min"].shape == (250,) and bool(f.attrs["complete"])
    r = ep("run", "--resume", str(out))
    assert r.returncode == 0 and "complete" in r.stderr
