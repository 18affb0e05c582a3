"""Checkpoints, resume, signals, fault injection and guards, in process (docs/reliability.md)."""
import errno
import os
import signal

import h5py
import pytest
from reliability_helpers import (
    assert_identical,
    checkpoint_avalanches,
    datasets,
    make_registry,
    no_nonfinite,
    scratch_files,
    small_scene,
)

from epframework import storage
from epframework.config import scene_model, validate_scene
from epframework.errors import Interrupted, RunError
from epframework.simulation import Simulation, resume_run
from epframework.storage import WriteError


class Stop(BaseException):
    """Stands for a crash at a chosen avalanche (the process dies; nothing runs after it)."""


def stop_at(n):
    def progress(sim):
        if sim.state.counters["avalanches"] == n:
            raise Stop

    return progress


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run (checkpoints every 25 avalanches) and its datasets."""
    p = tmp_path_factory.mktemp("ref") / "ref.h5"
    Simulation(validate_scene(small_scene(p))).run()
    return datasets(p)


def crash_then_resume(path, at, **kw):
    scene = validate_scene(small_scene(path, **kw))
    with pytest.raises(Stop):
        Simulation(scene).run(progress=stop_at(at))
    assert scratch_files(path) == []  # the work file is scratch and removed
    return resume_run(path)


def test_uninterrupted_file_is_complete(tmp_path):
    p = tmp_path / "r.h5"
    sim = Simulation(validate_scene(small_scene(p, avalanches=50)))
    sim.run()
    with h5py.File(p) as f:
        assert bool(f.attrs["complete"]) and f["checkpoint"].attrs["reason"] == b"final"
        assert f["observables/xmin/x_min"].shape == (50,)
        assert int(f["checkpoint"].attrs["avalanches"]) == sim.state.counters["avalanches"]
    assert scratch_files(p) == []
    assert resume_run(p) is None  # complete: nothing to resume


@pytest.mark.parametrize("at", [1, 37, 150, 299])
@pytest.mark.slow
def test_resume_is_bit_identical(tmp_path, reference, at):
    sim = crash_then_resume(tmp_path / "r.h5", at)
    assert sim.state.counters["measured"] == 300
    assert_identical(tmp_path / "r.h5", reference)


@pytest.mark.slow
def test_resume_is_bit_identical_on_the_fft_path(tmp_path):
    """Avalanches with more than 3 active sites propagate by FFT (pyfftw plans made again on resume)."""
    ref = tmp_path / "ref.h5"
    sim = Simulation(validate_scene(small_scene(ref, fft_threshold=3)))
    sim.run()
    assert sim.op.fft_calls > 100
    crash_then_resume(tmp_path / "r.h5", 160, fft_threshold=3)
    assert_identical(tmp_path / "r.h5", ref)


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["pyfftw", "scipy"])
def test_a_resumed_run_keeps_the_fft_backend_it_was_started_with(tmp_path, monkeypatch, backend):
    """What ``fft_backend: auto`` picks for a size may change between versions (today: scipy up to 4096 sites):
    a run started when auto meant ``backend`` at this size resumes with it, bit-identically to the run that
    was not stopped, although auto means the other one now."""
    import json

    from epframework.engine import propagator

    if backend == "pyfftw" and not propagator.HAVE_PYFFTW:
        pytest.skip("pyfftw is not installed")
    then, now = (0, 10**9) if backend == "pyfftw" else (10**9, 0)  # sites up to which auto takes scipy
    monkeypatch.setattr(propagator.Propagator, "SCIPY_UP_TO_SITES", then)
    ref = tmp_path / "ref.h5"
    sim = Simulation(validate_scene(small_scene(ref, fft_threshold=3)))
    sim.run()
    assert sim.op.backend == backend and sim.op.fft_calls > 100
    p = tmp_path / "r.h5"
    with pytest.raises(Stop):
        Simulation(validate_scene(small_scene(p, fft_threshold=3))).run(progress=stop_at(160))
    monkeypatch.setattr(propagator.Propagator, "SCIPY_UP_TO_SITES", now)
    resumed = resume_run(p)
    assert resumed.op.backend == backend
    assert_identical(p, ref)
    with h5py.File(p) as f:
        assert json.loads(f.attrs["versions"])["fft_backend"] == backend


@pytest.mark.slow
def test_resume_twice_with_other_cadence_and_flush(tmp_path, reference):
    """Checkpoint cadence and flush size never change the results."""
    p = tmp_path / "r.h5"
    scene = validate_scene(small_scene(p, every=3, flush_every=1))
    with pytest.raises(Stop):
        Simulation(scene).run(progress=stop_at(100))
    assert checkpoint_avalanches(p) == 99
    with pytest.raises(Stop):
        resume_run(p, progress=stop_at(205), checkpoint_every_avalanches=50)
    assert checkpoint_avalanches(p) == 199
    resume_run(p, checkpoint_every_avalanches=0)
    assert_identical(p, reference)
    with h5py.File(p) as f:
        import json

        assert [s["from_avalanche"] for s in json.loads(f.attrs["sessions"])] == [0, 99, 199]


@pytest.mark.slow
def test_wall_time_checkpoints(tmp_path):
    p = tmp_path / "r.h5"
    d = small_scene(p, avalanches=200, every=0)
    d["output"]["checkpoint_every_s"] = 1e-9  # every avalanche
    with pytest.raises(Stop):
        Simulation(validate_scene(d)).run(progress=stop_at(60))
    assert checkpoint_avalanches(p) == 60  # the checkpoint after avalanche 60 came before the crash


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.slow
def test_signal_ends_the_avalanche_and_checkpoints(tmp_path, reference, signum):
    p = tmp_path / "r.h5"
    sent = []

    def progress(sim):
        if sim.state.counters["avalanches"] == 123 and not sent:
            sent.append(1)
            os.kill(os.getpid(), signum)

    with pytest.raises(Interrupted) as e:
        Simulation(validate_scene(small_scene(p, every=1000))).run(progress=progress)
    assert e.value.signum == signum and f"ep run --resume {p}" in str(e.value)
    with h5py.File(p) as f:
        assert f["checkpoint"].attrs["reason"] == b"signal" and not f.attrs["complete"]
    # the avalanche during which the signal came (the 124th) was finished and is in the checkpoint
    assert checkpoint_avalanches(p) == 124
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # handlers restored
    resume_run(p)
    assert_identical(p, reference)


# --------------------------------------------------------------------------- fault injection
def _failing_copy(fail_on, exc, half=True):
    """write_file that works until call ``fail_on``, then writes half of the file and raises ``exc``."""
    real = storage.write_file
    calls = []

    def write(dst, data, chunk=1 << 22):
        calls.append(dst)
        if len(calls) < fail_on:
            return real(dst, data, chunk)
        if half:
            with open(dst, "wb") as f:
                f.write(data[: len(data) // 2])
        raise exc

    return write


@pytest.mark.parametrize(
    "exc,expect",
    [
        (OSError(errno.EIO, "Input/output error"), "input/output error (EIO)"),
        (OSError(errno.ENOSPC, "No space left on device"), "no space left on device (ENOSPC)"),
        (PermissionError(errno.EACCES, "Permission denied"), "permission denied"),
    ],
    ids=["write-fails-midway", "disk-full", "permission"],
)
@pytest.mark.slow
def test_failed_checkpoint_write_keeps_the_previous_one(tmp_path, reference, monkeypatch, exc, expect):
    p = tmp_path / "r.h5"
    monkeypatch.setattr(storage, "write_file", _failing_copy(4, exc))  # checkpoints: start, 25, 50, then 75 fails
    with pytest.raises(WriteError) as e:
        Simulation(validate_scene(small_scene(p))).run()
    msg = str(e.value)
    assert expect in msg and "checkpoint at avalanche 50" in msg and f"ep run --resume {p}" in msg, msg
    assert "\n" not in msg
    assert checkpoint_avalanches(p) == 50 and scratch_files(p) == []
    monkeypatch.undo()
    resume_run(p)
    assert_identical(p, reference)


@pytest.mark.slow
def test_disk_full_while_appending_data(tmp_path, reference, monkeypatch):
    """ENOSPC from the HDF5 layer (appending events to the work file) between checkpoints."""
    p = tmp_path / "r.h5"
    real = storage.Recorder.flush
    n = []

    def flush(self):
        n.append(1)
        if len(n) > 60:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(self)

    monkeypatch.setattr(storage.Recorder, "flush", flush)
    with pytest.raises(WriteError, match=r"no space left on device \(ENOSPC\); .* holds the checkpoint at avalanche"):
        Simulation(validate_scene(small_scene(p))).run()
    kept = checkpoint_avalanches(p)
    assert 0 < kept < 300
    monkeypatch.undo()
    resume_run(p)
    assert_identical(p, reference)


def test_cannot_create_the_first_file(tmp_path, monkeypatch):
    """No checkpoint yet: the error says nothing was written; no file, no scratch left."""
    p = tmp_path / "r.h5"
    monkeypatch.setattr(storage, "write_file", _failing_copy(1, PermissionError(errno.EACCES, "Permission denied")))
    with pytest.raises(WriteError, match="permission denied; nothing was written"):
        Simulation(validate_scene(small_scene(p))).run()
    assert not p.exists() and scratch_files(p) == []


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0,
                    reason="root writes into read-only directories; the monkeypatched EACCES tests cover it")
def test_read_only_directory(tmp_path):
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o555)
    try:
        with pytest.raises(RunError, match="permission denied"):
            Simulation(validate_scene(small_scene(d / "r.h5"))).run()
    finally:
        d.chmod(0o755)


def test_read_only_directory_as_seen_by_the_writer(tmp_path, monkeypatch):
    """os.access says the directory is not writable: refused before anything is computed."""
    monkeypatch.setattr(storage.os, "access", lambda *a, **k: False)
    with pytest.raises(RunError, match=r"cannot write in .*: permission denied"):
        Simulation(validate_scene(small_scene(tmp_path / "r.h5"))).run()


def test_output_directory_is_created_or_refused(tmp_path):
    Simulation(validate_scene(small_scene(tmp_path / "a" / "b" / "r.h5", avalanches=5))).run()
    assert (tmp_path / "a" / "b" / "r.h5").exists()
    (tmp_path / "file").write_text("x")
    with pytest.raises(RunError, match="cannot create the output directory .*: a file is in the way"):
        Simulation(validate_scene(small_scene(tmp_path / "file" / "r.h5"))).run()


def test_existing_output_needs_force(tmp_path):
    p = tmp_path / "r.h5"
    p.write_bytes(b"precious")
    with pytest.raises(RunError, match="exists; pass --force"):
        Simulation(validate_scene(small_scene(p, avalanches=5))).run()
    assert p.read_bytes() == b"precious"
    Simulation(validate_scene(small_scene(p, avalanches=5))).run(force=True)
    assert checkpoint_avalanches(p) > 0


def test_resume_refuses_what_it_cannot_resume(tmp_path):
    with pytest.raises(RunError, match="no such file"):
        resume_run(tmp_path / "nope.h5")
    (tmp_path / "junk.h5").write_bytes(b"\x89HDF\r\n\x1a\n torn")
    with pytest.raises(RunError, match="not a readable HDF5 run file"):
        resume_run(tmp_path / "junk.h5")


# --------------------------------------------------------------------------- guards
@pytest.mark.parametrize("value", [float("nan"), float("inf"), float("-inf")])
@pytest.mark.slow
def test_nonfinite_stress_stops_the_run_and_is_never_written(tmp_path, value):
    reg = make_registry()
    p = tmp_path / "r.h5"
    d = small_scene(p)
    d["driver"] = {"name": "poison_test", "avalanches": 300, "transient_strain": 1.0, "at": 45, "value": value}
    scene = scene_model(reg).model_validate(d)
    with pytest.raises(RunError) as e:
        Simulation(scene, registry=reg).run()
    msg = str(e.value)
    assert msg.startswith("avalanche 45: ") and "non-finite" in msg and "nothing after avalanche 25 was written" in msg, msg
    assert no_nonfinite(p) and checkpoint_avalanches(p) == 25


def test_nonfinite_state_caught_at_checkpoint_without_observables(tmp_path):
    """−inf on a site that never yields reaches no recorded value: the checkpoint refuses the state."""
    reg = make_registry()
    p = tmp_path / "r.h5"
    d = small_scene(p, observables=[{"name": "avalanches"}])
    d["driver"] = {"name": "poison_test", "avalanches": 300, "transient_strain": 1.0, "at": 45, "value": float("-inf")}
    with pytest.raises(RunError, match=r"avalanche 50: non-finite stress: state array 'sigma' holds -inf at site 3; "
                                       r"nothing after avalanche 25 was written"):
        Simulation(scene_model(reg).model_validate(d), registry=reg).run()
    assert no_nonfinite(p) and checkpoint_avalanches(p) == 25


def test_positive_fourier_mode_is_refused_before_the_run(tmp_path):
    reg = make_registry()
    p = tmp_path / "r.h5"
    d = small_scene(p, kernel={"name": "unstable_test"})
    with pytest.raises(RunError, match=r"kernel unstable_test: positive Fourier mode G_q = 0.5"):
        Simulation(scene_model(reg).model_validate(d), registry=reg).run()
    assert not p.exists() and scratch_files(p) == []


def test_endless_avalanche_names_max_steps(tmp_path):
    """κ = 0 conserves stress: once the mean stress nears the threshold avalanches need not end."""
    p = tmp_path / "r.h5"
    d = small_scene(p, shape=(8, 8), kernel={"name": "eshelby", "kappa": 0.0}, max_steps=2000, scheme="euler")
    with pytest.raises(RunError, match=r"avalanche \d+ did not stop within numerics.max_steps = 2000 steps") as e:
        Simulation(validate_scene(d)).run()
    assert "\n" not in str(e.value) and "was written" in str(e.value)
    assert no_nonfinite(p)


@pytest.mark.slow
def test_frequent_checkpoints_do_not_grow_the_file(tmp_path):
    """Checkpoints overwrite the state in place (fixed-length attributes, same-shape datasets)."""
    sizes = []
    for every in (1, 0):
        p = tmp_path / f"r{every}.h5"
        Simulation(validate_scene(small_scene(p, avalanches=40, every=every, flush_every=1000))).run()
        sizes.append(p.stat().st_size)
    assert sizes[0] < 1.05 * sizes[1], sizes


@pytest.mark.slow
def test_resume_is_bit_identical_with_exact_recomputations(tmp_path):
    """The exact stress recomputation (numerics.recompute_every) is scheduled by the avalanche counter,
    so a resumed run recomputes at the same avalanches; its drift records (/numerics) match too."""
    ref = tmp_path / "ref.h5"
    Simulation(validate_scene(small_scene(ref, recompute_every=20))).run()
    with h5py.File(ref) as f:
        assert f["numerics/resync_avalanche"].shape[0] > 10
    crash_then_resume(tmp_path / "r.h5", 163, recompute_every=20)
    assert_identical(tmp_path / "r.h5", ref)
    with h5py.File(tmp_path / "r.h5") as f, h5py.File(ref) as g:
        assert f["numerics"].attrs["drift_max"] == g["numerics"].attrs["drift_max"]


# --------------------------------------------------------------------------- lengthening a measurement
EXTRA_CHECK = ("numerics/resync_avalanche", "numerics/resync_drift")  # one drift check more, at the old end


def test_extending_a_complete_run_gives_the_longer_runs_avalanches(tmp_path, reference):
    """A complete run of 120 avalanches extended to 300 holds, bit for bit, what the run of 300 holds (the
    reference), but for one drift check more in /numerics at avalanche 120's end; the file's scene says 300."""
    import json

    p = tmp_path / "r.h5"
    Simulation(validate_scene(small_scene(p, avalanches=120))).run()
    sim = resume_run(p, extend_to=300)
    assert sim is not None and sim.state.counters["measured"] == 300
    got = datasets(p)
    for k in EXTRA_CHECK:
        assert got[k][1][0] == reference[k][1][0] + 1, k
    same = {k: v for k, v in got.items() if k not in EXTRA_CHECK}
    assert same == {k: v for k, v in reference.items() if k not in EXTRA_CHECK}
    with h5py.File(p) as f:
        assert bool(f.attrs["complete"]) and json.loads(f.attrs["scene"])["driver"]["avalanches"] == 300
        sessions = json.loads(f.attrs["sessions"])
        assert sessions[-1]["extended_to"] == 300 and sessions[-1]["from_avalanche"] > 120
        drift = f["numerics/resync_drift"][()]
    assert drift.max() < 1e-10


def test_an_interrupted_extension_resumes_as_the_longer_run(tmp_path, reference):
    """Stopped during the extension, the file holds the longer scene (incomplete): a plain resume finishes it."""
    p = tmp_path / "r.h5"
    Simulation(validate_scene(small_scene(p, avalanches=120))).run()
    with pytest.raises(Stop):
        resume_run(p, extend_to=300, progress=stop_at(250))
    with h5py.File(p) as f:
        assert not bool(f.attrs["complete"])
    assert resume_run(p) is not None
    got = datasets(p)
    assert {k: v for k, v in got.items() if k not in EXTRA_CHECK} == \
        {k: v for k, v in reference.items() if k not in EXTRA_CHECK}


@pytest.mark.parametrize("extend_to", [120, 119, 0, -5, True, 2.5])
def test_an_extension_that_is_not_longer_is_refused_and_changes_nothing(tmp_path, extend_to):
    from epframework.errors import SceneError

    p = tmp_path / "r.h5"
    Simulation(validate_scene(small_scene(p, avalanches=120))).run()
    before = datasets(p)
    with pytest.raises(SceneError, match="driver.avalanches = 120") as e:
        resume_run(p, extend_to=extend_to)
    assert "\n" not in str(e.value)
    assert datasets(p) == before and scratch_files(p) == []


def test_an_extension_of_a_driver_without_an_avalanche_count_is_refused(tmp_path):
    from epframework.errors import SceneError

    p = tmp_path / "r.h5"
    d = small_scene(p, shape=(8, 8))
    d["driver"] = {"name": "strain_rate", "rate": 0.05, "strain": 0.2, "transient_strain": 0.1, "sample_strain": 0.05}
    d["observables"] = [{"name": "flow"}]
    Simulation(validate_scene(d)).run()
    with pytest.raises(SceneError, match="does not end on a number of measured avalanches"):
        resume_run(p, extend_to=1000)
