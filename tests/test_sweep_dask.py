"""Sweeps on Dask: a real LocalCluster with a worker killed mid-point, a sweep through --scheduler,
SIGINT/SIGTERM/SIGKILL to a real `ep sweep -j 2`, the directory lock, hostile sweep files, job arrays."""
import json
import logging
import os
import shlex
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import h5py
import pytest
import yaml
from reliability_helpers import assert_identical, cli_env, ep_cmd

from epframework.errors import Interrupted, SceneError
from epframework.sweep import DirectoryLock, dry_run, list_commands, plan, run_index, run_point, run_sweep

ROOT = Path(__file__).parent.parent
GRID = {"lattice.shape": [[12, 12], [16, 16]], "seed": [1, 2, 3]}
GRID4 = {"lattice.shape": [[12, 12], [16, 16]], "seed": [1, 2]}  # four of the six points
SET = {"driver.avalanches": 1200, "driver.transient_strain": 0.5, "numerics.dt": 0.05,
       "output.checkpoint_every_avalanches": 100, "output.checkpoint_every_s": 0}


def write_sweep(d: Path, grid=None, set_=None, **extra) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    doc = {"scene": str(ROOT / "configs" / "picard2d.yaml"), "set": set_ or SET, "grid": grid or GRID,
           "output_dir": str(d / "out"), **extra}
    p = d / "sweep.yaml"
    p.write_text(yaml.safe_dump(doc))
    return p


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The six points run without interruption, one after another in this process."""
    p = write_sweep(tmp_path_factory.mktemp("ref"))
    runs = run_sweep(p, jobs=1, echo=lambda m: None)
    return {r["name"]: r["path"] for r in runs}


@pytest.fixture(scope="module")
def cluster():
    """A real LocalCluster of two worker processes, shared by the tests of this module."""
    from distributed import Client, LocalCluster

    c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                     silence_logs=logging.ERROR)
    client = Client(c)
    yield c, client
    client.close()
    c.close()


def same_as_reference(runs, reference):
    for r in runs:
        assert_identical(r["path"], reference[r["name"]])


def checkpoint_at(path: Path) -> int:
    try:
        with h5py.File(path, "r") as f:
            return int(f["checkpoint"].attrs["avalanches"])
    except (OSError, KeyError):
        return -1


def wait_for_checkpoints(out: Path, proc=None, timeout=120.0) -> list[Path]:
    """Partial files with a checkpoint past the start (points under way)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        got = [p for p in out.glob("*.partial") if checkpoint_at(p) >= 200]
        if got:
            return got
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"ep sweep ended early: {proc.returncode} {proc.stderr.read()}")
        time.sleep(0.02)
    raise AssertionError("no point got under way")


@pytest.mark.slow
def test_a_worker_killed_mid_point_is_rerun_from_its_checkpoint(tmp_path, cluster, reference):
    lc, client = cluster
    p = write_sweep(tmp_path)
    out = tmp_path / "out"
    done: dict = {}
    t = threading.Thread(target=lambda: done.update(runs=run_sweep(p, scheduler=lc.scheduler_address,
                                                                    echo=lambda m: None)))
    t.start()
    killed = None
    t0 = time.monotonic()
    while killed is None and time.monotonic() - t0 < 120:
        under_way = {q.name[: -len(".h5.partial")] for q in out.glob("*.partial") if 200 <= checkpoint_at(q) < 900}
        for addr, keys in client.processing().items():
            names = [k.split("-")[2] for k in keys if str(k).startswith("ep-point-")]
            if any(n in under_way for n in names):
                pid = client.run(os.getpid, workers=[addr])[addr]
                os.kill(pid, signal.SIGKILL)
                killed = next(n for n in names if n in under_way)
                break
        time.sleep(0.02)
    t.join(300)
    assert killed, "no point was caught under way"
    assert not t.is_alive() and "runs" in done
    runs = done["runs"]
    with h5py.File(out / f"{killed}.h5") as f:
        sessions = json.loads(f.attrs["sessions"])
    assert len(sessions) == 2 and sessions[1]["from_avalanche"] >= 200  # it continued, not restarted
    same_as_reference(runs, reference)
    assert not list(out.glob("*.partial"))


@pytest.mark.slow
def test_sweep_through_scheduler_flag(tmp_path, reference):
    """`dask scheduler` and `dask worker` started here, as docs/cluster.md says; `ep sweep --scheduler FILE`."""
    p = write_sweep(tmp_path, grid=GRID4)
    sched = tmp_path / "scheduler.json"
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    procs = [subprocess.Popen(dask + ["--scheduler-file", str(sched), "--port", "0", "--dashboard-address", ":0",
                                      "--host", "127.0.0.1"], env=cli_env(), stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)]
    try:
        t0 = time.monotonic()
        while not sched.exists() and time.monotonic() - t0 < 60:
            time.sleep(0.05)
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", "--scheduler-file", str(sched),
                                       "--nworkers", "2", "--nthreads", "1", "--host", "127.0.0.1"], env=cli_env(),
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True))
        r = subprocess.run(ep_cmd("sweep", p, "--scheduler", sched), capture_output=True, text=True,
                           env=cli_env(), timeout=300)
    finally:
        for q in reversed(procs):
            os.killpg(q.pid, signal.SIGTERM)
        for q in procs:
            try:
                q.wait(20)
            except subprocess.TimeoutExpired:
                os.killpg(q.pid, signal.SIGKILL)
    assert r.returncode == 0, r.stderr
    assert "on the Dask scheduler" in r.stderr and "4/4 done" in r.stderr
    same_as_reference(plan(p)[1], reference)


def descendants(pid: int):
    import psutil

    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


@pytest.mark.parametrize("sig,group", [(signal.SIGINT, True), (signal.SIGTERM, True), (signal.SIGTERM, False)],
                         ids=["SIGINT-group", "SIGTERM-group", "SIGTERM-alone"])
@pytest.mark.slow
def test_signal_to_the_process_group_checkpoints_and_exits(tmp_path, sig, group, reference):
    """To the whole process group (Ctrl-C, a batch system), and to ep sweep alone (then it stops its workers)."""
    import psutil

    p = write_sweep(tmp_path, grid=GRID4)
    out = tmp_path / "out"
    proc = subprocess.Popen(ep_cmd("sweep", p, "-j", "2"), stderr=subprocess.PIPE, stdout=subprocess.DEVNULL,
                            text=True, env=cli_env(), start_new_session=True)
    try:
        wait_for_checkpoints(out, proc)
        kids = descendants(proc.pid)
        (os.killpg if group else os.kill)(proc.pid, sig)
        t0 = time.monotonic()
        rc = proc.wait(timeout=10)  # the bound: within 10 s
        took = time.monotonic() - t0
        err = proc.stderr.read()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert rc == 128 + sig, err
    assert "Traceback" not in err, err
    last = err.strip().splitlines()[-1]
    assert last.startswith(f"[ep sweep] stopped by {signal.Signals(sig).name}") and "continue with" in last, err
    import re

    assert int(re.search(r"(\d+) with a checkpoint", last).group(1)) >= 1, last  # the running points kept theirs
    gone, alive = psutil.wait_procs(kids, timeout=10)
    assert not alive, alive  # no worker left behind
    print(f"exit {took:.2f} s after {signal.Signals(sig).name} ({'group' if group else 'alone'})")
    runs = run_sweep(p, jobs=1, echo=lambda m: None)
    resumed = 0
    for r in runs:
        with h5py.File(r["path"]) as f:
            resumed += json.loads(f.attrs["sessions"])[-1]["from_avalanche"] > 0
    assert resumed >= 1
    same_as_reference(runs, reference)


@pytest.mark.slow
def test_sigkill_of_ep_sweep_leaves_no_worker_and_the_rerun_finishes(tmp_path):
    import psutil

    p = write_sweep(tmp_path, grid={"lattice.shape": [[16, 16]], "seed": [1, 2]})
    out = tmp_path / "out"
    proc = subprocess.Popen(ep_cmd("sweep", p, "-j", "2"), stderr=subprocess.PIPE, stdout=subprocess.DEVNULL,
                            text=True, env=cli_env(), start_new_session=True)
    try:
        wait_for_checkpoints(out, proc)
        kids = descendants(proc.pid)
        assert len([k for k in kids if "python" in k.name().lower()]) >= 2
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        gone, alive = psutil.wait_procs(kids, timeout=10)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    assert not alive, [(k.pid, k.name()) for k in alive]
    # the lock died with the process: a rerun is not refused and finishes the sweep
    runs = run_sweep(p, jobs=1, echo=lambda m: None)
    assert all(Path(r["path"]).exists() for r in runs)


@pytest.mark.slow
def test_a_second_sweep_on_the_directory_is_refused_naming_the_holder(tmp_path):
    p = write_sweep(tmp_path, grid={"seed": [1]}, set_={**SET, "lattice.shape": [12, 12], "driver.avalanches": 100})
    (tmp_path / "out").mkdir()
    for shared in (False, True):
        with DirectoryLock(tmp_path / "out", shared=shared):
            r = subprocess.run(ep_cmd("sweep", p), capture_output=True, text=True, env=cli_env(), timeout=60)
            assert r.returncode == 2
            lines = r.stderr.strip().splitlines()
            assert len(lines) == 1 and "another sweep is running" in lines[0] and str(os.getpid()) in lines[0], r.stderr
    # array tasks share the lock: --index runs side by side
    with DirectoryLock(tmp_path / "out", shared=True):
        run_index(p, 0, echo=lambda m: None)
    assert dry_run(p)[-1].startswith("1 points: 1 done")
    # a symlink planted at the lock file is not followed
    from epframework.errors import EPError

    victim = tmp_path / "victim"
    victim.write_text("keep")
    (tmp_path / "out2").mkdir()
    (tmp_path / "out2" / DirectoryLock.NAME).symlink_to(victim)
    with pytest.raises(EPError, match="cannot open the sweep's lock file"):
        DirectoryLock(tmp_path / "out2").__enter__()
    assert victim.read_text() == "keep"


def test_interrupted_pickles():
    import pickle

    e = pickle.loads(pickle.dumps(Interrupted(2, "x", 5)))
    assert isinstance(e, Interrupted) and (e.signum, e.path, e.avalanches) == (2, "x", 5)
    assert str(e) == str(Interrupted(2, "x", 5))


@pytest.mark.slow
def test_interrupted_during_a_resumed_point_is_not_swallowed(tmp_path):
    """A stop during the resume of a point raises Interrupted and keeps the resumed progress (the point
    is never restarted from scratch)."""
    from epframework import sweep as sw
    from epframework.simulation import Simulation

    p = write_sweep(tmp_path, grid={"seed": [7]}, set_={**SET, "lattice.shape": [16, 16], "driver.avalanches": 20000})
    (r,) = plan(p)[1]
    part = Path(r["path"] + ".partial")
    part.parent.mkdir(parents=True)

    class Stop(BaseException):
        pass

    def stop(sim):
        if sim.state.counters["avalanches"] == 250:
            raise Stop

    with pytest.raises(Stop):
        Simulation(r["scene"]).run(output=str(part), progress=stop)
    assert checkpoint_at(part) == 200
    caught = {}

    def worker():
        try:
            run_point(r["scene"].to_json(), r["path"], token="t1")
        except BaseException as e:  # noqa: BLE001
            caught["e"] = e

    t = threading.Thread(target=worker)
    t.start()
    while r["path"] not in sw._running and t.is_alive():
        time.sleep(0.001)
    time.sleep(0.05)
    sw.request_stop("t1", signal.SIGTERM)
    t.join(60)
    assert isinstance(caught.get("e"), Interrupted), caught
    with h5py.File(part) as f:
        sessions = json.loads(f.attrs["sessions"])
        at = int(f["checkpoint"].attrs["avalanches"])
    assert [s["from_avalanche"] for s in sessions] == [0, 200] and at > 200
    assert not Path(r["path"]).exists()


BOMB = "a: &a [x, x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{c}: &{c} [*{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}]\n"
    for p, c in zip("abcdefgh", "bcdefghi", strict=True))


@pytest.mark.parametrize("where", ["set", "grid", "scene", "cli"])
@pytest.mark.slow
def test_yaml_alias_bombs_are_refused_before_anything_is_serialized(tmp_path, where):
    scene = (ROOT / "configs" / "picard2d.yaml").read_text()
    scene_path = tmp_path / "scene.yaml"
    doc = "bombs:\n" + "".join("  " + line + "\n" for line in BOMB.splitlines())
    if where == "scene":
        scene_path.write_text(BOMB + scene + "\ndescription: *i\n")
    else:
        scene_path.write_text(scene)
    body = {"set": "set: {description: *i}\n", "grid": "grid: {description: [*i]}\n"}.get(where, "")
    p = tmp_path / "sweep.yaml"
    p.write_text(doc + f"scene: {scene_path}\noutput_dir: {tmp_path / 'out'}\n" + body)
    args = []
    if where == "cli":  # the same bomb as one flow-style --set value
        flow = "[&a [x,x,x,x,x,x,x,x,x,x], " + ", ".join(
            f"&{c} [" + ",".join([f"*{q}"] * 10) + "]" for q, c in zip("abcdefgh", "bcdefghi", strict=True)) + "]"
        args = ["--set", f"description={flow}"]
    r = subprocess.run(ep_cmd("sweep", p, "--dry-run", *args), capture_output=True, text=True, env=cli_env(),
                       timeout=60)
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "expands to more than" in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()


def cli(*args):
    """``ep ARGS`` in this process (click's runner): the command line without the start-up cost."""
    from click.testing import CliRunner

    from epframework.cli import main

    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.mark.slow
def test_list_index_and_dry_run(tmp_path):
    from epframework.config import load_scene

    p = write_sweep(tmp_path, set_={**SET, "driver.avalanches": 150})
    sweep, runs = plan(p)
    cmds = list_commands(p)
    assert len(cmds) == len(runs) == 6
    for cmd, r in zip(cmds, runs, strict=True):  # each command gives the point's scene and file
        args = shlex.split(cmd)
        assert args[:2] == ["ep", "run"] and args[-2:] == ["--output", r["path"]]
        sets = [args[i + 1] for i, a in enumerate(args) if a == "--set"]
        assert load_scene(args[2], sets).to_json() == r["scene"].to_json()
    assert dry_run(p)[-1] == "6 points: 0 done, 0 partial, 6 to run"
    # point 4 through a listed `ep run` command, point 1 with --index: both count as done for the sweep
    r = cli(*shlex.split(cmds[4])[1:])
    assert r.exit_code == 0, r.stderr
    r = cli("sweep", p, "--index", "1")
    assert r.exit_code == 0, r.stderr
    lines = dry_run(p)
    assert lines[1].split()[1] == "done" and lines[4].split()[1] == "done" and lines[0].split()[1] == "to"
    assert lines[-1] == "6 points: 2 done, 0 partial, 4 to run"
    r = cli("sweep", p, "--index", "6")
    assert r.exit_code == 2 and r.stderr.strip() == "error: --index 6: the sweep has 6 points (0 to 5)"
    # --set changes every point: the files made before are then another scene's
    r = subprocess.run(ep_cmd("sweep", p, "--dry-run", "--set", "driver.transient_strain=0.75"), capture_output=True,
                       text=True, env=cli_env(), timeout=60)
    assert r.returncode == 0 and r.stdout.strip().splitlines()[-1] == "6 points: 0 done, 0 partial, 4 to run, 2 stale"
    # but more measured avalanches of the same scene lengthen the complete points from their ends
    r = subprocess.run(ep_cmd("sweep", p, "--dry-run", "--set", "driver.avalanches=160"), capture_output=True,
                       text=True, env=cli_env(), timeout=60)
    assert r.returncode == 0 and r.stdout.strip().splitlines()[-1] == "6 points: 0 done, 2 partial, 4 to run"


def test_failed_points_are_listed_and_do_not_stop_the_others(tmp_path):
    """κ = 0 with a tiny step budget fails at its first avalanche; the other point runs to the end."""
    p = write_sweep(tmp_path, grid={"numerics.max_steps": [1, 10_000_000]},
                    set_={**SET, "lattice.shape": [12, 12], "driver.avalanches": 100})
    r = cli("sweep", p)
    assert r.exit_code == 1, r.stderr
    assert "Traceback" not in r.stderr
    failed = [x for x in r.stderr.splitlines() if x.startswith("[ep sweep]   failed max_steps1:")]
    assert len(failed) == 1, r.stderr
    assert (tmp_path / "out" / "max_steps10000000.h5").exists()


@pytest.mark.slow
def test_failed_points_on_dask_are_listed_and_do_not_stop_the_others(tmp_path, cluster):
    lc, _ = cluster
    p = write_sweep(tmp_path, grid={"numerics.max_steps": [1, 10_000_000], "seed": [1, 2]},
                    set_={**SET, "lattice.shape": [12, 12], "driver.avalanches": 100})
    msgs: list[str] = []
    from epframework.sweep import PointsFailed

    with pytest.raises(PointsFailed, match="2 of 4 points failed"):
        run_sweep(p, scheduler=lc.scheduler_address, echo=msgs.append)
    failed = [m for m in msgs if m.startswith("[ep sweep]   failed max_steps1_seed")]
    assert len(failed) == 2 and all("max_steps" in m and "\n" not in m for m in failed), msgs
    assert all((tmp_path / "out" / f"max_steps10000000_seed{s}.h5").exists() for s in (1, 2))


@pytest.mark.slow
def test_cluster_section_builds_a_slurm_job_script(tmp_path):
    """Without a SLURM scheduler: the cluster section becomes a SLURMCluster whose job script carries
    the section's keys; scaling refuses in one line where sbatch is missing."""
    import shutil

    from epframework.errors import EPError
    from epframework.sweep import read_sweep
    from epframework.sweep_dask import jobqueue_cluster

    p = write_sweep(tmp_path, cluster={"type": "slurm", "jobs": 4, "cores": 1, "memory": "2GB",
                                       "walltime": "01:00:00", "queue": "short", "account": "proj42",
                                       "job_extra_directives": ["--signal=B:TERM@120"]})
    cfg = read_sweep(p).cluster
    c = jobqueue_cluster(cfg, scale=False)
    try:
        script = c.job_script()
    finally:
        c.close()
    for s in ("#SBATCH -p short", "#SBATCH -A proj42", "#SBATCH -t 01:00:00", "#SBATCH --signal=B:TERM@120",
              "--nthreads 1"):
        assert s in script, script
    if shutil.which("sbatch") is None:
        with pytest.raises(EPError, match="submits jobs with sbatch, which is not on this machine"):
            jobqueue_cluster(cfg)
    p = write_sweep(tmp_path / "bad", cluster={"type": "slurm", "no_such_key": 1})
    with pytest.raises(EPError, match="cluster: "):
        jobqueue_cluster(read_sweep(p).cluster, scale=False)
    with pytest.raises(SceneError, match="cluster.type"):
        read_sweep(write_sweep(tmp_path / "bad2", cluster={"type": "torque"}))


def test_a_stopped_index_point_names_one_way_to_continue(tmp_path, monkeypatch):
    """``ep sweep --index`` stopped by a signal: one line, the checkpoint and the sweep command to run again
    (not also the ``ep run --resume`` of the point's own message)."""
    import epframework.sweep as sw
    from epframework.errors import Interrupted

    def stopped(path, index, **kw):
        raise Interrupted(15, tmp_path / "p.h5.partial", 7)

    monkeypatch.setattr(sw, "run_index", stopped)
    (tmp_path / "s.yaml").write_text("")
    r = cli("sweep", str(tmp_path / "s.yaml"), "--index", "0")
    assert r.exit_code == 143
    assert r.stderr.strip() == (f"stopped: interrupted by SIGTERM after avalanche 7: checkpoint written to "
                                f"{tmp_path / 'p.h5.partial'}; continue with: ep sweep {tmp_path / 's.yaml'} --index 0")
