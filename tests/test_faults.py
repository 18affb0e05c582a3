"""Real faults and hostile files (docs/reliability.md): full and read-only disks, corrupted and crafted
run files, planted symlinks, concurrent writers, --force, and the records a resume must keep."""
import errno
import json
import os
import shutil
import subprocess
import time
import uuid

import h5py
import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from reliability_helpers import (
    assert_identical,
    checkpoint_avalanches,
    cli_env,
    datasets,
    ep_cmd,
    scratch_files,
    small_scene,
)

from epframework import storage
from epframework.cli import main
from epframework.config import load_scene, scene_model, validate_scene
from epframework.errors import RunError, SceneError
from epframework.simulation import Simulation, resume_run
from epframework.storage import PAUSE_ENV, RunWriter, WriteError


class Stop(BaseException):
    """Stands for a crash at a chosen avalanche."""


def stop_at(n):
    def progress(sim):
        if sim.state.counters["avalanches"] == n:
            raise Stop

    return progress


def one_line_error(r):
    """A CliRunner or subprocess result: exit 2 and exactly one line ``error: ...`` on stderr."""
    err = r.stderr if hasattr(r, "stderr") and r.stderr is not None else r.output
    lines = err.strip().splitlines()
    assert (r.exit_code if hasattr(r, "exit_code") else r.returncode) == 2, err
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


# --------------------------------------------------------------------------- validation that means it
SCENE_CASES = [
    (("kernel", "kappa"), -0.0, "kernel.eshelby.kappa: negative zero"),
    (("kernel", "kappa"), float("inf"), "kernel.eshelby.kappa: must be a finite number"),
    (("kernel", "kappa"), float("nan"), "kernel.eshelby.kappa:"),
    (("lattice", "shape"), [True, True], "lattice.shape.0: Input should be a valid integer"),
    (("numerics", "dt"), True, "numerics.dt: Input should be a valid number"),
    (("numerics", "max_steps"), 1e30, "numerics.max_steps: Input should be a valid integer"),
    (("numerics", "max_steps"), 10**30, "numerics.max_steps: 1000000000000000000000000000000 is beyond"),
    (("numerics", "fft_threshold"), 1e30, "numerics.fft_threshold"),
    (("numerics", "fft_threshold"), 2**64, "numerics.fft_threshold: 18446744073709551616 is beyond"),
    (("output", "checkpoint_every_s"), float("inf"), "output.checkpoint_every_s: must be a finite number"),
    (("seed",), 2**64, "seed: 18446744073709551616 is beyond"),
    (("description",), "bad \ud800 text", "description: is not valid UTF-8"),
    (("lattice", "shape"), [2**20, 2**20], "lattice.shape: [1048576, 1048576] has 1099511627776 sites"),
    (("numerics", "dt"), 1e-300, "numerics.dt: 1e-300 is below 0.0001"),
    (("lattice", "initial_std"), 1e30, "lattice.initial_std: Input should be less than or equal to 1000"),
    (("driver", "transient_failures_per_site"), 1.5,
     "driver.quasistatic.transient_failures_per_site: needs the rule to count 'failures', and rule 'picard'"),
]


@pytest.mark.parametrize("path,value,expect", SCENE_CASES, ids=[f"{'.'.join(c[0])}={c[1]!r}"[:40] for c in SCENE_CASES])
def test_odd_values_are_refused_naming_the_field(tmp_path, path, value, expect):
    d = small_scene(tmp_path / "r.h5")
    obj = d
    for k in path[:-1]:
        obj = obj[k]
    obj[path[-1]] = value
    with pytest.raises(SceneError) as e:
        validate_scene(d)
    assert str(e.value).startswith(expect) and "\n" not in str(e.value), str(e.value)


@pytest.mark.parametrize("text,expect", [
    ("seed: 1\nseed: 2\n", "duplicate key 'seed'"),
    ("lattice: {shape: [8, 8], shape: [4, 4]}\n", "duplicate key 'shape'"),
    ("seed: 1:30\n", "'1:30' is a YAML 1.1 base-60 number"),
    ("numerics: {dt: 1:30.5}\n", "'1:30.5' is a YAML 1.1 base-60 number"),
    ("seed: 010\n", "'010' is a YAML 1.1 octal number"),
])
def test_strict_yaml(tmp_path, text, expect):
    p = tmp_path / "s.yaml"
    p.write_text(text)
    with pytest.raises(SceneError) as e:
        load_scene(p)
    msg = str(e.value)
    assert msg.startswith(f"{p}: malformed YAML (line ") and expect in msg and "\n" not in msg, msg


def test_unstable_euler_step_is_refused_before_any_file(tmp_path):
    """dt·max|G_q| ≥ 2 makes the all-active Euler step Σ_q ← (1 + dt G_q) Σ_q grow: refused at build."""
    p = tmp_path / "r.h5"
    d = small_scene(p, kernel={"name": "eshelby", "kappa": 3.0}, dt=0.7, scheme="euler")  # max|G_q| = 3: 2.1 ≥ 2
    with pytest.raises(RunError) as e:
        Simulation(validate_scene(d)).run()
    assert str(e.value).startswith("numerics.dt: 0.7 is beyond the forward-Euler stable range of kernel.eshelby: "
                                   "dt·max|G_q| = 2.1 ≥ 2"), str(e.value)
    assert not p.exists() and scratch_files(p) == []
    Simulation(validate_scene(small_scene(p, kernel={"name": "eshelby", "kappa": 3.0}, dt=0.6, avalanches=20, scheme="euler"))).run()


@pytest.mark.parametrize("change,expect", [
    (lambda d: d["observables"][1].update(bins_per_decade=2**62),
     "observables[1].distance_histogram: cannot be built with this configuration"),
], ids=["histogram-too-large"])
def test_a_plugin_that_cannot_take_its_config_is_refused_before_any_file(tmp_path, change, expect):
    p = tmp_path / "r.h5"
    d = small_scene(p)
    change(d)
    with pytest.raises(RunError) as e:
        Simulation(validate_scene(d)).run()
    assert str(e.value).startswith(expect) and "\n" not in str(e.value), str(e.value)
    assert not p.exists() and scratch_files(p) == []


def test_an_overflow_in_a_plugin_is_one_line(tmp_path):
    """μ = 1e-300 overflows the power-law kicks' cutoff: refused naming the field, or one RunError line."""
    p = tmp_path / "r.h5"
    d = small_scene(p, shape=(200,), kernel={"name": "power_law_kicks", "mu": 1e-300})
    d.update(rule={"name": "reset"}, driver={"name": "extremal", "transient": 5, "avalanches": 10})
    try:
        scene = validate_scene(d)
    except SceneError as e:
        assert str(e).startswith("kernel.power_law_kicks.mu: "), str(e)
        return
    with pytest.raises(RunError) as e:
        Simulation(scene).run()
    assert str(e.value).startswith("avalanche 0: arithmetic error in the plugins (OverflowError") and "\n" not in str(e.value)
    assert scratch_files(p) == []


def test_stress_conserving_kernel_needs_an_explicit_step_budget(tmp_path):
    p = tmp_path / "r.h5"
    d = small_scene(p, shape=(8, 8), kernel={"name": "eshelby", "kappa": 0.0})
    with pytest.raises(RunError, match=r"^kernel.eshelby: G_\(q=0\) = 0 conserves the stress .* set numerics.max_steps"):
        Simulation(validate_scene(d)).run()
    assert not p.exists() and scratch_files(p) == []


@pytest.mark.slow
def test_checkpoint_every_inf_is_refused_and_small_values_round_trip(tmp_path):
    scene = tmp_path / "s.yaml"
    scene.write_text(yaml.safe_dump(small_scene(tmp_path / "r.h5", avalanches=20)))
    r = CliRunner().invoke(main, ["run", str(scene), "--checkpoint-every", "inf", "-q"])
    assert "--checkpoint-every: must be a finite number of seconds" in one_line_error(r)
    r = CliRunner().invoke(main, ["run", str(scene), "--checkpoint-every", "1e-5", "-q"])
    assert r.exit_code == 0, r.output
    with h5py.File(tmp_path / "r.h5") as f:
        assert json.loads(f.attrs["scene"])["output"]["checkpoint_every_s"] == 1e-5


# --------------------------------------------------------------------------- trust
@pytest.fixture(scope="module")
def interrupted(tmp_path_factory):
    """A run stopped after its checkpoint at avalanche 100 (its bytes), and the uninterrupted run."""
    d = tmp_path_factory.mktemp("int")
    Simulation(validate_scene(small_scene(d / "ref.h5"))).run()
    with pytest.raises(Stop):
        Simulation(validate_scene(small_scene(d / "r.h5"))).run(progress=stop_at(100))
    return (d / "r.h5").read_bytes(), datasets(d / "ref.h5")


def _flip_state_byte(path):
    with h5py.File(path, "r") as f:
        off = f["checkpoint/state/sigma"].id.get_offset()
    with open(path, "r+b") as f:
        f.seek(off + 13)
        b = f.read(1)
        f.seek(off + 13)
        f.write(bytes([b[0] ^ 0x10]))


def _edit_counter(path):
    with h5py.File(path, "r+") as f:
        c = json.loads(f["checkpoint"].attrs["counters"])
        c["strain"] += 1e-9
        f["checkpoint"].attrs["counters"] = np.bytes_(json.dumps(c))


def _edit_scene(path):
    with h5py.File(path, "r+") as f:
        s = json.loads(f.attrs["scene"])
        s["kernel"]["kappa"] = 1.5
        f.attrs["scene"] = json.dumps(s)


def _drop_checksum(path):
    with h5py.File(path, "r+") as f:
        del f["checkpoint"].attrs["sha256"]


@pytest.mark.parametrize("damage,expect", [
    (_flip_state_byte, "does not match its checksum"),
    (_edit_counter, "does not match its checksum"),
    (_edit_scene, "does not match its checksum"),
    (_drop_checksum, "has no checksum"),
], ids=["byte-flipped-state", "edited-counter", "edited-scene", "no-checksum"])
@pytest.mark.slow
def test_a_changed_checkpoint_is_refused(tmp_path, interrupted, damage, expect):
    raw, ref = interrupted
    p = tmp_path / "r.h5"
    p.write_bytes(raw)
    damage(p)
    before = p.read_bytes()
    r = CliRunner().invoke(main, ["run", "--resume", str(p), "-q"])
    line = one_line_error(r)
    assert line.startswith(f"error: {p}: checkpoint ") and expect in line and "refusing to resume" in line, line
    assert p.read_bytes() == before and scratch_files(p) == []  # never resumed, nothing written


@pytest.mark.slow
def test_an_intact_checkpoint_resumes(tmp_path, interrupted):
    raw, ref = interrupted
    p = tmp_path / "r.h5"
    p.write_bytes(raw)
    resume_run(p)
    assert_identical(p, ref)


def _crafted_files(d, good):
    """Files that are not run files, or run files damaged in many ways."""
    out = {}
    out["empty"] = d / "empty.h5"
    out["empty"].write_bytes(b"")
    out["junk"] = d / "junk.h5"
    out["junk"].write_bytes(os.urandom(3000))
    out["torn"] = d / "torn.h5"
    out["torn"].write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    out["dir"] = d / "dir.h5"
    out["dir"].mkdir()
    out["fifo"] = d / "fifo.h5"
    os.mkfifo(out["fifo"])

    def variant(name, edit):
        p = d / f"{name}.h5"
        shutil.copy(good, p)
        with h5py.File(p, "r+") as f:
            edit(f)
        out[name] = p

    variant("no-scene", lambda f: f.attrs.__delitem__("scene"))
    variant("scene-not-json", lambda f: f.attrs.__setitem__("scene", "{oops"))
    variant("scene-a-number", lambda f: f.attrs.__setitem__("scene", "3"))
    variant("scene-invalid", lambda f: f.attrs.__setitem__("scene", json.dumps({"lattice": {"shape": [0]}})))
    variant("no-observables", lambda f: f.__delitem__("observables"))
    variant("xmin-replaced", lambda f: (f.__delitem__("observables/xmin/x_min"),
                                        f.create_dataset("observables/xmin/x_min", data=np.array(["a", "b"], dtype="S1"))))
    variant("histogram-gone", lambda f: f.__delitem__("observables/distance_histogram"))
    variant("versions-not-json", lambda f: f.attrs.__setitem__("versions", "[["))
    variant("no-checkpoint-state", lambda f: f.__delitem__("checkpoint/state"))
    variant("timing-odd", lambda f: f["timing"].attrs.__setitem__("wall_s", "x"))
    return out


@pytest.mark.slow
def test_malformed_files_give_one_line_in_show_fss_and_resume(tmp_path, interrupted):
    raw, ref = interrupted
    good = tmp_path / "good.h5"
    good.write_bytes(raw)
    (tmp_path / "bad").mkdir()
    files = _crafted_files(tmp_path / "bad", good)
    runner = CliRunner()
    for name, p in files.items():
        sweep = tmp_path / f"fss-{name}"
        sweep.mkdir()
        if p.is_file():
            shutil.copy(p, sweep / "x.h5")
        # the resume (last) may change the file; a damage that does not matter to a command (an empty group
        # removed, a dataset fss does not read) lets it succeed: a resumed run must then be right
        for args in (["fss", str(sweep)], ["show", str(p)], ["show", "--json", str(p)], ["run", "--resume", str(p), "-q"]):
            r = runner.invoke(main, args)
            assert r.exception is None or isinstance(r.exception, SystemExit), (name, args, r.exception)
            if r.exit_code == 0:
                if args[0] == "run":
                    assert_identical(p, ref)
                continue
            one_line_error(r)


# --------------------------------------------------------------------------- symlinks
def test_planted_symlinks_are_not_followed(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    p = tmp_path / "r.h5"
    for name in (".r.h5.tmp", ".r.h5.lock", ".r.h5.work"):
        os.symlink(victim, tmp_path / name)
    Simulation(validate_scene(small_scene(p, avalanches=30, every=10))).run()
    assert victim.read_text() == "precious"
    assert checkpoint_avalanches(p) > 0 and scratch_files(p) == []
    assert not any(os.path.islink(tmp_path / n) for n in (".r.h5.tmp", ".r.h5.lock", ".r.h5.work"))


def test_create_exclusive_never_follows(tmp_path):
    victim = tmp_path / "v"
    victim.write_text("x")
    link = tmp_path / "l"
    os.symlink(victim, link)
    fd = storage.create_exclusive(link)
    os.write(fd, b"new")
    os.close(fd)
    assert victim.read_text() == "x" and not link.is_symlink() and link.read_text() == "new"


# --------------------------------------------------------------------------- locking
def test_a_second_writer_is_refused_in_process(tmp_path):
    p = tmp_path / "r.h5"
    holder = RunWriter(p)
    holder.check_new()
    try:
        for run in (lambda: Simulation(validate_scene(small_scene(p, avalanches=5))).run(),
                    lambda: Simulation(validate_scene(small_scene(p, avalanches=5))).run(force=True)):
            with pytest.raises(RunError, match=rf"another process \(pid {os.getpid()}\) is writing this run"):
                run()
        assert not p.exists()
    finally:
        holder.abort()
    Simulation(validate_scene(small_scene(p, avalanches=5))).run()  # the lock was released
    assert scratch_files(p) == []


@pytest.mark.slow
def test_a_second_writer_is_refused_at_once_while_a_run_goes_on(tmp_path):
    """`ep run` paused in its 3rd checkpoint: a resume and a forced new run are refused, naming its pid."""
    d = small_scene(tmp_path / "r.h5", avalanches=400, every=20)
    scene = tmp_path / "s.yaml"
    scene.write_text(yaml.safe_dump(d))
    out = tmp_path / "r.h5"
    env = dict(cli_env(), **{PAUSE_ENV: "3:60"})
    p = subprocess.Popen(ep_cmd("run", scene, "-q"), env=env, stderr=subprocess.PIPE, text=True)
    try:
        t = time.monotonic()
        while not os.path.exists(tmp_path / ".r.h5.tmp.paused"):
            assert time.monotonic() - t < 60 and p.poll() is None
            time.sleep(0.02)
        for args in (["run", "--resume", out, "-q"], ["run", scene, "--force", "-q"]):
            r = subprocess.run(ep_cmd(*args), env=cli_env(), capture_output=True, text=True, timeout=60)
            line = one_line_error(r)
            assert f"another process (pid {p.pid}) is writing this run" in line, line
    finally:
        p.kill()
        p.wait()
    os.unlink(tmp_path / ".r.h5.tmp.paused")
    resume_run(out)  # the holder died: its lock went with it
    assert checkpoint_avalanches(out) > 0 and scratch_files(out) == []


# --------------------------------------------------------------------------- --force
@pytest.mark.slow
def test_force_keeps_the_old_file_when_the_new_run_fails_at_once(tmp_path):
    p = tmp_path / "r.h5"
    Simulation(validate_scene(small_scene(p, avalanches=20))).run()
    old = p.read_bytes()
    bad = small_scene(p, shape=(8, 8), kernel={"name": "eshelby", "kappa": 0.0}, max_steps=1, scheme="euler")
    with pytest.raises(RunError, match=r"avalanche 0 did not stop .*; r.h5 still holds|avalanche 0 did not stop") as e:
        Simulation(validate_scene(bad)).run(force=True)
    assert "\n" not in str(e.value)
    assert p.read_bytes() == old and scratch_files(p) == []
    Simulation(validate_scene(small_scene(p, avalanches=30, seed=2))).run(force=True)  # replaces it
    with h5py.File(p) as f:
        assert f.attrs["complete"] and f["observables/xmin/x_min"].shape == (30,)


def test_force_write_failure_names_the_old_file(tmp_path, monkeypatch):
    p = tmp_path / "r.h5"
    Simulation(validate_scene(small_scene(p, avalanches=20))).run()
    old = p.read_bytes()

    def fail(dst, data, chunk=1 << 22):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(storage, "write_file", fail)
    with pytest.raises(WriteError, match="still holds the previous run, untouched"):
        Simulation(validate_scene(small_scene(p, avalanches=20, seed=3))).run(force=True)
    assert p.read_bytes() == old and scratch_files(p) == []


# --------------------------------------------------------------------------- records
@pytest.mark.slow
def test_measured_fft_threshold_is_measured_once_and_kept_on_resume(tmp_path, monkeypatch):
    """Each measurement gives another value; the resumed run keeps the one of the first session, so it
    equals an uninterrupted run made with that value set explicitly."""
    from epframework.engine.propagator import Propagator

    values = iter([3, 50, 70, 90])
    monkeypatch.setattr(Propagator, "measured_fft_threshold", lambda self: next(values))
    p = tmp_path / "r.h5"
    with pytest.raises(Stop):
        Simulation(validate_scene(small_scene(p, fft_threshold="measured"))).run(progress=stop_at(120))
    sim = resume_run(p)
    assert sim.rule.fft_threshold == 3 and next(values) == 50  # not measured again
    with h5py.File(p) as f:
        assert f["numerics"].attrs["fft_threshold"] == 3
    ref = tmp_path / "ref.h5"
    Simulation(validate_scene(small_scene(ref, fft_threshold=3))).run()
    assert_identical(p, ref)


@pytest.mark.slow
def test_engine_counters_add_up_over_resumed_sessions(tmp_path):
    ref, p = tmp_path / "ref.h5", tmp_path / "r.h5"
    Simulation(validate_scene(small_scene(ref, fft_threshold=3, scheme="euler"))).run()
    with pytest.raises(Stop):
        Simulation(validate_scene(small_scene(p, fft_threshold=3, scheme="euler"))).run(progress=stop_at(90))
    with pytest.raises(Stop):
        resume_run(p, progress=stop_at(200))
    resume_run(p)
    with h5py.File(p) as f, h5py.File(ref) as g:
        for k in ("columns", "fft_steps", "fft_calls"):
            assert f["numerics"].attrs[k] == g["numerics"].attrs[k] > 0, k


# --------------------------------------------------------------------------- real full and read-only disks
@pytest.fixture
def small_fs(tmp_path):
    """A 192 KiB tmpfs mounted at tmp_path/fs (needs root and mount; skipped otherwise)."""
    mnt = tmp_path / "fs"
    mnt.mkdir()
    if shutil.which("mount") is None:
        pytest.skip("no mount command")
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=192k", "tmpfs", str(mnt)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.strip() or r.returncode}); fault injection covers it")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def _remount(mnt, opts):
    subprocess.run(["mount", "-o", f"remount,{opts}", str(mnt)], check=True, capture_output=True)


@pytest.mark.slow
def test_real_full_disk_then_read_only_disk(tmp_path, small_fs):
    d = small_scene(small_fs / "r.h5", avalanches=4000, every=250, flush_every=50, observables=[
        {"name": "xmin"}, {"name": "avalanches"}, {"name": "stress"}])
    scene = tmp_path / "s.yaml"
    scene.write_text(yaml.safe_dump(d))
    r = subprocess.run(ep_cmd("run", scene, "-q"), env=cli_env(), capture_output=True, text=True, timeout=300)
    line = one_line_error(r)
    assert "no space left on device (ENOSPC)" in line and "still holds the checkpoint at avalanche" in line, line
    assert "Exception ignored" not in r.stderr and "Traceback" not in r.stderr
    kept = checkpoint_avalanches(small_fs / "r.h5")
    assert 0 < kept < 4000 and scratch_files(small_fs / "r.h5") == []
    assert f"checkpoint at avalanche {kept}" in line
    # read-only: refused in one line naming it, the file untouched
    before = (small_fs / "r.h5").read_bytes()
    _remount(small_fs, "ro")
    r = subprocess.run(ep_cmd("run", "--resume", small_fs / "r.h5", "-q"), env=cli_env(), capture_output=True,
                       text=True, timeout=300)
    assert "read-only file system" in one_line_error(r)
    r = subprocess.run(ep_cmd("run", scene, "-q", "-o", small_fs / "new.h5"), env=cli_env(), capture_output=True,
                       text=True, timeout=300)
    assert "read-only file system" in one_line_error(r)
    assert (small_fs / "r.h5").read_bytes() == before
    # room again: the run resumes to the uninterrupted result
    _remount(small_fs, "rw,size=8m")
    r = subprocess.run(ep_cmd("run", "--resume", small_fs / "r.h5", "-q"), env=cli_env(), capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    d["output"]["path"] = str(tmp_path / "ref.h5")
    Simulation(validate_scene(d)).run()
    assert_identical(small_fs / "r.h5", tmp_path / "ref.h5")


@pytest.mark.parametrize("code", [errno.EIO, errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EDQUOT])
@pytest.mark.slow
def test_any_write_error_is_one_line_naming_the_kept_checkpoint(tmp_path, monkeypatch, code):
    p = tmp_path / "r.h5"
    real = storage.write_file
    n = []

    def write(dst, data, chunk=1 << 22):
        n.append(1)
        if len(n) == 3:  # start, 25, then 50 fails
            raise OSError(code, os.strerror(code))
        return real(dst, data, chunk)

    monkeypatch.setattr(storage, "write_file", write)
    with pytest.raises(WriteError) as e:
        Simulation(validate_scene(small_scene(p))).run()
    msg = str(e.value)
    assert msg.startswith(f"{p}: writing the checkpoint failed: ") and "\n" not in msg
    assert msg.endswith(f"{p} still holds the checkpoint at avalanche 25: resume with `ep run --resume {p}` once "
                        "this is fixed"), msg
    assert storage.describe_oserror(OSError(code, "")) in msg


# --------------------------------------------------------------------------- a plugin registered in process
def test_a_plugin_registered_in_process_works_through_run_and_show(tmp_path):
    from typing import Literal

    from epframework.api import Observable, PluginConfig, hookimpl
    from epframework.registry import get_registry

    tag = "inproc_" + uuid.uuid4().hex[:6]

    class InConfig(PluginConfig):
        name: Literal[tag] = tag  # type: ignore[valid-type]

    class InProcess(Observable):
        """Counts the measured avalanches (a plugin registered in this process)."""

        Config = InConfig

        def after_avalanche(self, state, load, event):
            self.rec.append("n", int(state.counters["measured"]), np.int64)

        @classmethod
        def summarize(cls, group):
            return {"count": int(group["n"].shape[0])}

    class Hooks:
        @hookimpl
        def ep_register_plugins(self):
            return [InProcess]

    reg = get_registry()
    reg.pm.register(Hooks(), name="in-process test plugin")
    try:
        p = tmp_path / "r.h5"
        d = small_scene(p, avalanches=30, observables=[{"name": tag}])
        scene = tmp_path / "s.yaml"
        scene.write_text(yaml.safe_dump(d))
        r = CliRunner().invoke(main, ["run", str(scene), "-q"])
        assert r.exit_code == 0, r.output
        r = CliRunner().invoke(main, ["show", "--json", str(p)])
        assert r.exit_code == 0, r.output
        assert json.loads(r.output)["observables"][tag] == {"count": 30}
    finally:
        get_registry(refresh=True)
    # a registry of its own (not the process-wide one): run, resume and summary with it
    from epframework.registry import Registry
    from epframework.report import summarize_run

    local = Registry()
    local.load_entry_points(autoload=False)
    local.register_module(Hooks(), source="local hooks")
    q = tmp_path / "q.h5"
    data = small_scene(q, avalanches=30, observables=[{"name": tag}])
    with pytest.raises(Stop):
        Simulation(validate_scene(data, local), registry=local).run(progress=stop_at(40))
    resume_run(q, registry=local)
    assert summarize_run(str(q), registry=local)["observables"][tag] == {"count": 30}


# --------------------------------------------------------------------------- runaway avalanches
def test_a_long_avalanche_is_reported_while_it_runs(tmp_path):
    """A rule whose avalanche cannot end before the heartbeat fired: the watcher reports it meanwhile."""
    import threading
    from typing import Literal

    from ep_plugins.rules import Picard, PicardConfig
    from epframework.registry import Registry

    fired = threading.Event()
    seen = []

    class SlowConfig(PicardConfig):
        name: Literal["slow_test"] = "slow_test"

    class Slow(Picard):
        """Picard whose 3rd avalanche waits until the run has reported it (at most a minute)."""

        Config = SlowConfig

        def relax(self, state, op, load):
            if int(state.counters["avalanches"]) == 3:
                fired.wait(60)
            return super().relax(state, op, load)

    reg = Registry()
    reg.load_entry_points(autoload=False)
    reg.add(Slow, source="tests")
    d = small_scene(tmp_path / "r.h5", avalanches=10)
    d["rule"] = {"name": "slow_test"}
    d["output"]["progress_every_s"] = 0.02

    def heartbeat(sim, avalanche, seconds):
        seen.append((avalanche, seconds))
        if avalanche == 3:  # (the first avalanche may be reported too: it loads the compiled code)
            fired.set()

    Simulation(scene_model(reg).model_validate(d), registry=reg).run(heartbeat=heartbeat)
    assert fired.is_set() and any(a == 3 for a, _ in seen) and all(s >= 0.02 for _, s in seen), seen


def test_resume_of_a_complete_run_removes_a_stale_lock_sidecar(tmp_path):
    # a writer SIGKILLed after it published the complete file (before releasing its lock) leaves
    # .RUN.h5.lock behind; resuming the complete run takes that lock and removes it, changing nothing
    out = tmp_path / "done.h5"
    Simulation(validate_scene(small_scene(out, shape=(8, 8), avalanches=20))).run()
    ref = datasets(out)
    storage.lock_path(out).write_text("999999\n")
    assert resume_run(out) is None
    assert scratch_files(out) == []
    assert_identical(out, ref)


@pytest.mark.parametrize("scene,override,field", [
    ("configs/event_driven2d.yaml", {"rule": {"noise_std": 3.0}}, "rule.event_driven"),  # avalanches need not end
    ("configs/fig5_walkers_no_drift.yaml", {"kernel": {"mu": 1e-300}}, "kernel.power_law_kicks.mu"),
    ("configs/fig5_walkers_no_drift.yaml", {"kernel": {"A": 1e300}}, "kernel.power_law_kicks"),
])
def test_parameters_that_cannot_run_are_refused_at_validation(scene, override, field):
    from pathlib import Path

    d = yaml.safe_load((Path(__file__).resolve().parent.parent / scene).read_text())
    for section, values in override.items():
        d[section].update(values)
    with pytest.raises(SceneError) as e:
        validate_scene(d)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(field), msg
