"""SIGKILL at random moments and during a checkpoint write; SIGTERM/SIGINT and errors through `ep run`.

Every killed run is resumed and every dataset compared with the uninterrupted run: identical.
The random kills fork the test process (numba code already compiled, so a cycle costs well under
a second); the checkpoint-write kill, the signals and the error messages go through the real `ep`
command in a subprocess.
"""
import json
import os
import random
import signal
import subprocess
import time

import h5py
import pytest
import yaml
from reliability_helpers import (
    assert_identical,
    checkpoint_avalanches,
    cli_env,
    datasets,
    ep_cmd,
    forked_run,
    scratch_files,
    small_scene,
)

from epframework.config import validate_scene
from epframework.errors import RunError
from epframework.simulation import Simulation, resume_run
from epframework.storage import PAUSE_ENV, read_run

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork and POSIX signals")

KILLS = 20


def _child_run(scene, path):
    return forked_run(scene, path)


@pytest.mark.slow
def test_sigkill_at_random_moments_then_resume(tmp_path):
    # 32×32, checkpoints every 20 avalanches and appends every 9: a run spends its time about evenly
    # between avalanches and checkpoint writes, so the kills land in both; fft_threshold = 4 makes
    # avalanches use both propagation paths (kernel columns and FFT)
    d = small_scene(tmp_path / "ref.h5", shape=(32, 32), avalanches=250, every=20, flush_every=9, fft_threshold=4)
    scene = validate_scene(d)
    Simulation(scene).run()  # compiles (or loads) the numba code once, before forking
    ref = datasets(tmp_path / "ref.h5")
    t0 = time.perf_counter()  # how long a forked run takes on this machine now
    _, status = os.waitpid(_child_run(scene, tmp_path / "timing.h5"), 0)
    duration = time.perf_counter() - t0
    assert os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0
    assert_identical(tmp_path / "timing.h5", ref)
    rng = random.Random(20240501)
    killed = before_first_checkpoint = finished = 0
    where = []
    for i in range(3 * KILLS):
        if killed >= KILLS:
            break
        out = tmp_path / f"k{i}.h5"
        pid = _child_run(scene, out)
        time.sleep(rng.uniform(0.0, duration))
        os.kill(pid, signal.SIGKILL)
        _, status = os.waitpid(pid, 0)
        if not os.WIFSIGNALED(status):
            assert os.WEXITSTATUS(status) == 0
            finished += 1
            assert_identical(out, ref)
            continue
        killed += 1
        if not out.exists():  # killed before the first checkpoint was published: start again
            before_first_checkpoint += 1
            Simulation(scene).run(output=str(out))
        else:
            with read_run(out) as f:  # never torn: a complete file with a complete checkpoint
                n = int(f["checkpoint"].attrs["avalanches"])
                assert f["observables/stress/stress"].shape[0] == n if n else True
                where.append(n)
            resume_run(out)
        assert_identical(out, ref)
        assert scratch_files(out) == []
        out.unlink()
    assert killed >= KILLS, f"only {killed} kills landed before the run ended ({finished} finished first)"
    assert len(set(where)) >= 5, where  # the kills were spread over the run


def _wait_for(path, timeout=60.0):
    t = time.monotonic()
    while not os.path.exists(path):
        assert time.monotonic() - t < timeout, f"{path} never appeared"
        time.sleep(0.01)


@pytest.fixture(scope="module")
def cli_scene(tmp_path_factory):
    """A scene file and its uninterrupted run (in process)."""
    d = tmp_path_factory.mktemp("cli")
    data = small_scene(d / "ref.h5", avalanches=4000, every=100)
    (d / "scene.yaml").write_text(yaml.safe_dump(data))
    Simulation(validate_scene(data)).run()
    return d / "scene.yaml", datasets(d / "ref.h5")


@pytest.mark.slow
def test_sigkill_during_a_checkpoint_write(tmp_path, cli_scene):
    scene, ref = cli_scene
    out = tmp_path / "r.h5"
    env = dict(cli_env(), **{PAUSE_ENV: "3:60"})  # the 3rd checkpoint (after avalanche 200) pauses halfway
    p = subprocess.Popen(ep_cmd("run", scene, "-o", out, "-q"), env=env, stderr=subprocess.PIPE, text=True)
    tmp = tmp_path / ".r.h5.tmp"
    _wait_for(f"{tmp}.paused")
    p.kill()
    p.wait()
    assert p.returncode == -signal.SIGKILL
    total = int(open(f"{tmp}.paused").read().split()[1])  # the size the hook's copy was going to have
    assert tmp.exists() and tmp.stat().st_size < total  # really torn
    with pytest.raises(OSError):
        h5py.File(tmp, "r")
    assert checkpoint_avalanches(out) == 100  # the previous checkpoint, complete
    os.unlink(f"{tmp}.paused")  # the test hook's marker
    r = subprocess.run(ep_cmd("run", "--resume", out, "-q"), env=cli_env(), capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert_identical(out, ref)
    assert scratch_files(out) == []  # the torn copy was cleared by the resume


@pytest.mark.parametrize("sig,code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)], ids=["SIGTERM", "SIGINT"])
@pytest.mark.slow
def test_signal_through_the_cli(tmp_path, cli_scene, sig, code):
    scene, ref = cli_scene
    out = tmp_path / "r.h5"
    p = subprocess.Popen(ep_cmd("run", scene, "-o", out, "-q", "--checkpoint-every", "0",
                                "--checkpoint-every-avalanches", "0"),
                         env=cli_env(), stderr=subprocess.PIPE, text=True)
    _wait_for(out)  # the first checkpoint, before avalanche 1
    time.sleep(0.1)
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == code, err
    assert f"continue with: ep run --resume {out}" in err and "Traceback" not in err
    with h5py.File(out) as f:
        assert f["checkpoint"].attrs["reason"] == b"signal" and not f.attrs["complete"]
        n = int(f["checkpoint"].attrs["avalanches"])
        assert json.loads(f.attrs["scene"])["output"]["checkpoint_every_s"] == 0  # the CLI option is stored
    assert 0 < n < 4000
    if sig == signal.SIGINT:  # resume in process (cheaper); SIGTERM's resumes through the CLI
        resume_run(out)
        assert_identical(out, ref)
        return
    r = subprocess.run(ep_cmd("run", "--resume", out, "-q"), env=cli_env(), capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert_identical(out, ref)
    r = subprocess.run(ep_cmd("run", "--resume", out), env=cli_env(), capture_output=True, text=True)
    assert r.returncode == 0 and "complete; nothing to resume" in r.stderr


@pytest.mark.slow
def test_cli_errors_are_one_line(tmp_path, cli_scene):
    scene, _ = cli_scene
    env = cli_env()
    existing = tmp_path / "x.h5"
    existing.write_text("keep me")
    cases = [
        (["run", scene, "-o", existing], "exists; pass --force to overwrite it"),
        (["run", scene, "-o", tmp_path / "k.h5", "--set", "kernel.kappa=0", "--set", "numerics.max_steps=2000",
          "--set", "lattice.shape=[8,8]"], "numerics.max_steps = 2000"),
        (["run", "--resume", tmp_path / "nope.h5"], "no such file"),
        (["run", "--resume", existing, scene], "give no SCENE.yaml"),
        (["run", scene, "--set", "lattice.shape=[0,8]", "-o", tmp_path / "y.h5"], "lattice.shape.0: Input should be greater than 0"),
        (["run", scene, "--checkpoint-every", "-1", "-o", tmp_path / "z.h5"], "--checkpoint-every"),
    ]
    for args, expect in cases:
        r = subprocess.run(ep_cmd(*args), env=env, capture_output=True, text=True)
        assert r.returncode == 2, (args, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and expect in lines[0], (args, r.stderr)
    assert existing.read_text() == "keep me"
    # max_steps stopped the run: the file holds the last checkpoint (before the endless avalanche), no NaN
    with read_run(tmp_path / "k.h5") as f:
        assert not f.attrs["complete"]


def test_resume_of_a_run_killed_before_its_first_checkpoint_is_refused(tmp_path):
    with pytest.raises(RunError, match="no such file"):
        resume_run(tmp_path / "never.h5")
