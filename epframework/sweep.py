"""Sweeps: one scene run over a grid of overrides (sizes × seeds ...), on one machine or a cluster, resumable.

A sweep file (YAML)::

    scene: picard2d.yaml              # relative to the sweep file
    set: {driver.avalanches: 5000}    # overrides applied to every run
    grid:                             # cartesian product of dotted keys
      lattice.shape: [[16, 16], [32, 32], [64, 64]]
      seed: [1, 2, 3]
    output_dir: runs/fss_picard2d     # relative to the working directory
    jobs: 2                           # worker processes of the local Dask cluster (ep sweep --jobs)
    # scheduler: tcp://host:8786      # an existing Dask scheduler instead (ep sweep --scheduler)
    # cluster: {type: slurm, jobs: 8, cores: 1, memory: 4GB, walltime: "04:00:00"}   # dask-jobqueue

``ep sweep FILE`` validates every point before starting any, takes a lock on the output directory,
then runs the points: with ``jobs: 1`` one after another in the ``ep sweep`` process, otherwise as
tasks of a Dask cluster (:mod:`epframework.sweep_dask`). A point runs into ``NAME.h5.partial`` and is
renamed to ``NAME.h5`` when complete, so a rerun skips finished points and continues the others from
their last checkpoint, bit-identically. ``sweep.json`` in the output directory lists the points and
their grid values. ``docs/cluster.md`` tells how to run a sweep on a cluster.
"""
from __future__ import annotations

import copy
import errno
import itertools
import json
import math
import os
import signal
import socket
import threading
import time
from pathlib import Path
from typing import Any, Callable, Literal, Optional

from pydantic import ConfigDict, Field, PositiveInt, ValidationError

from .config import CoreConfig, format_validation_error, parse_override, read_scene_dict, set_dotted, validate_scene
from .errors import EPError, Interrupted, SceneError
from .sweep_point import (  # noqa: F401 - part of this module's interface (ep sweep's points)
    JOBQUEUE_TYPES,
    _file_info,
    _running,
    _stop_lock,
    _stop_signal,
    partial_path,
    request_stop,
    run_point,
    running_points,
    shorter_measurement,
    stop_requested,
    stored_scene,
    work_units,
)

MAX_VALUES = 100_000  # a sweep file, its scene or an override expanding to more values than this is refused
MAX_POINTS = 20_000  # a grid of more points than this is refused before it is planned (each is a validated scene)
MAX_NAME_BYTES = 200  # a run name longer than this would not fit a file name (255 bytes) with .h5.partial etc.

class ClusterConfig(CoreConfig):
    """The ``cluster:`` section: a dask-jobqueue cluster. Keys other than ``type``, ``jobs`` and
    ``maximum_jobs`` go to the dask-jobqueue class as they are (``cores``, ``memory``, ``walltime``,
    ``queue``, ``account``, ``processes``, ``job_extra_directives``, ``job_script_prologue`` ...)."""

    model_config = ConfigDict(extra="allow", frozen=True)
    type: Literal["slurm", "pbs", "sge", "lsf", "htcondor", "oar", "moab"] = Field(
        description="the batch system (dask-jobqueue's SLURMCluster, PBSCluster, ...)")
    jobs: PositiveInt = Field(1, description="batch jobs to submit (each runs `processes` Dask workers)")
    maximum_jobs: Optional[PositiveInt] = Field(
        None, description="scale adaptively between 0 and this many jobs instead of a fixed `jobs`")


class SweepConfig(CoreConfig):
    """A sweep file: one scene, overrides for every point, a grid of overrides, where to write, how to run."""

    scene: str = Field(description="scene file, relative to the sweep file")
    grid: dict[str, list[Any]] = Field(default_factory=dict, description="dotted key → values (cartesian product)")
    set: dict[str, Any] = Field(default_factory=dict, description="dotted key → value for every run")
    output_dir: str = Field(description="directory of the run files")
    jobs: PositiveInt = Field(1, description="worker processes of the local Dask cluster (1: no Dask, one "
                              "point after another in the ep sweep process)")
    scheduler: Optional[str] = Field(None, description="address of a running Dask scheduler to use instead")
    cluster: Optional[ClusterConfig] = Field(None, description="a dask-jobqueue cluster to start instead")


# --------------------------------------------------------------------------- hostile input
def check_size(obj: Any, where: str, limit: int = MAX_VALUES) -> None:
    """Refuse, in one line naming ``where``, a YAML value that expands to more than ``limit`` values
    (an alias bomb: shared references that grow exponentially when serialized) or refers to itself.
    Shared references are counted as often as they occur, in time proportional to the distinct nodes."""
    memo: dict[int, int] = {}
    open_: set[int] = set()

    def count(o: Any) -> int:
        if not isinstance(o, (dict, list)):
            return 1
        i = id(o)
        if i in memo:
            return memo[i]
        if i in open_:
            raise SceneError(f"{where}: refers to itself (a recursive YAML alias)")
        open_.add(i)
        n = 1
        for v in (o.values() if isinstance(o, dict) else o):
            n += count(v)
            if n > limit:
                raise SceneError(f"{where}: expands to more than {limit} values (a YAML alias bomb?); refused")
        open_.discard(i)
        memo[i] = n
        return n

    try:
        count(obj)
    except RecursionError:
        raise SceneError(f"{where}: nested too deeply") from None


# --------------------------------------------------------------------------- planning
def _fmt(v: Any) -> str:
    if isinstance(v, (list, tuple)):
        return "x".join(_fmt(x) for x in v)
    return str(v).replace("/", "-").replace(" ", "")


def run_name(values: dict[str, Any]) -> str:
    """The file name stem of a point: ``shape16x16_seed1`` for ``{lattice.shape: [16, 16], seed: 1}``."""
    return "_".join(f"{k.split('.')[-1]}{_fmt(v)}" for k, v in values.items()) or "run"


def read_sweep(path: str | Path) -> SweepConfig:
    """Read and validate a sweep file (one line naming the field on error)."""
    path = Path(path)
    data = read_scene_dict(path)
    check_size(data, str(path))
    try:
        return SweepConfig.model_validate(data)
    except ValidationError as e:
        raise SceneError(f"{path}: {format_validation_error(e)}") from None


def parse_sets(texts: list[str] | tuple[str, ...]) -> dict[str, Any]:
    """``--set dotted.key=VALUE`` strings as a dict (VALUE read as YAML; alias bombs refused)."""
    out: dict[str, Any] = {}
    for t in texts:
        k, v = parse_override(t)
        check_size(v, f"--set {k}")
        out[k] = v
    return out


def plan(path: str | Path, overrides: dict[str, Any] | None = None) -> tuple[SweepConfig, list[dict[str, Any]]]:
    """Read and validate a sweep; return it and its points, in grid order: dicts with ``index``,
    ``name``, ``values`` (grid values), ``scene`` (validated), ``path`` (the run file).

    Every point is validated before anything is serialized (names, manifest, the scenes sent to
    workers), and the sweep file, its scene and the overrides are refused first if they expand to
    more than :data:`MAX_VALUES` values."""
    path = Path(path)
    sweep = read_sweep(path)
    base = read_scene_dict(path.parent / sweep.scene)
    check_size(base, str(path.parent / sweep.scene))
    for k, v in {**sweep.set, **(overrides or {})}.items():
        set_dotted(base, k, copy.deepcopy(v))
    keys = list(sweep.grid)
    n_points = math.prod(len(sweep.grid[k]) for k in keys)
    if n_points > MAX_POINTS:
        raise SceneError(f"{path}: grid: {' × '.join(str(len(sweep.grid[k])) for k in keys)} = {n_points} points, "
                         f"more than a sweep plans ({MAX_POINTS}); split it into several sweeps")
    runs = []
    for i, combo in enumerate(itertools.product(*[sweep.grid[k] for k in keys])):
        values = dict(zip(keys, combo, strict=True))
        data = copy.deepcopy(base)  # keeps shared references shared: nothing is expanded here
        for k, v in values.items():
            set_dotted(data, k, copy.deepcopy(v))
        try:
            scene = validate_scene(data)
        except SceneError as e:
            raise SceneError(f"{path}: run {run_name(values)}: {e}") from None
        name = run_name(values)
        if len(name.encode()) > MAX_NAME_BYTES:
            raise SceneError(f"{path}: grid values give a run name of {len(name.encode())} bytes ({name[:40]}...), "
                             f"longer than a file name can hold ({MAX_NAME_BYTES}); use shorter grid values")
        runs.append({"index": i, "name": name, "values": values, "scene": scene,
                     "path": str(Path(sweep.output_dir) / f"{name}.h5")})
    names = [r["name"] for r in runs]
    if len(set(names)) != len(names):
        raise SceneError(f"{path}: grid values give clashing run names")
    return sweep, runs


# --------------------------------------------------------------------------- state on disk
def point_state(run: dict[str, Any]) -> tuple[str, str]:
    """``(state, detail)`` of a point on disk: ``done``, ``partial`` (a checkpoint to continue from, or a
    complete run of the same scene with fewer measured avalanches than the sweep now asks for: it goes on
    from its end, :func:`~epframework.sweep_point.run_point`), ``to run``, ``stale`` (a file made with another
    scene) or ``unreadable``."""
    want = json.loads(run["scene"].to_json())
    final, part = Path(run["path"]), partial_path(run["path"])
    for p in (final, part):
        if not p.exists():
            continue
        try:
            info = _file_info(p)
        except Exception as e:  # noqa: BLE001 - any malformed file: one line, never a traceback
            return "unreadable", f"{p}: {' '.join(str(e).split()) or type(e).__name__}"
        if info["scene"] != want:
            if info["complete"] and shorter_measurement(info["scene"], want):
                if p == final and part.exists():
                    continue  # its extension is under way in PATH.partial
                return "partial", (f"{p}: complete with {info['scene']['driver']['avalanches']} measured avalanches, "
                                   f"goes on from its end to {want['driver']['avalanches']}")
            return "stale", f"{p}: exists but was made with another scene than the sweep now gives"
        if p == final and info["complete"]:
            return "done", str(p)
        total = getattr(run["scene"].driver, "avalanches", None)
        return "partial", f"{p}: checkpoint at avalanche {info['avalanches']}" + (
            f" (measured target {total})" if total else "")
    return "to run", ""


# --------------------------------------------------------------------------- the directory lock
class DirectoryLock:
    """An advisory lock (``flock``) on ``DIR/.ep-sweep.lock`` held for the life of a sweep: exclusive
    for ``ep sweep``, shared for ``ep sweep --index`` (job arrays run many at once). A second holder
    is refused at once, in one line naming the holder's pid and host. Released by the kernel when the
    process ends, however it ends."""

    NAME = ".ep-sweep.lock"

    def __init__(self, directory: str | Path, shared: bool = False):
        self.path = Path(directory) / self.NAME
        self.shared = shared
        self.fd: int | None = None

    def __enter__(self) -> "DirectoryLock":
        import fcntl

        try:  # never through a symlink planted in the directory
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
        except OSError as e:
            raise EPError(f"{self.path}: cannot open the sweep's lock file: {e.strerror}") from None
        try:
            fcntl.flock(fd, (fcntl.LOCK_SH if self.shared else fcntl.LOCK_EX) | fcntl.LOCK_NB)
        except OSError as e:
            os.close(fd)
            if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise EPError(f"{self.path}: cannot lock: {e.strerror}") from None
            raise EPError(f"{self.path.parent}: another sweep is running on this directory "
                          f"({self._holder()}); wait for it or stop it") from None
        self.fd = fd
        if not self.shared:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()} {socket.gethostname()}\n".encode())
        return self

    def _holder(self) -> str:
        try:
            pid_host = self.path.read_text().split()
        except OSError:
            pid_host = []
        pids = _flock_pids(self.path)
        if len(pid_host) == 2 and (not pids or pid_host[0] in pids):
            return f"ep sweep, pid {pid_host[0]} on {pid_host[1]}"
        if pids:
            return f"pid {', '.join(sorted(pids, key=int))} (ep sweep --index)"
        return "holder unknown"

    def __exit__(self, *exc: Any) -> None:
        if self.fd is not None:
            if not self.shared:
                os.ftruncate(self.fd, 0)
            os.close(self.fd)
            self.fd = None


def _flock_pids(path: Path) -> set[str]:
    """Pids holding a flock on ``path`` (Linux ``/proc/locks``; empty elsewhere)."""
    try:
        st = os.stat(path)
        lines = Path("/proc/locks").read_text().splitlines()
    except OSError:
        return set()
    dev = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
    pids = set()
    for line in lines:
        parts = line.split()
        if "FLOCK" in parts and len(parts) >= 6:
            i = parts.index("FLOCK")
            if len(parts) > i + 4 and parts[i + 4] == dev:
                pids.add(parts[i + 3])
    return pids


# --------------------------------------------------------------------------- progress, summary
def _fmt_s(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600}h{s // 60 % 60:02d}m" if s >= 3600 else (f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s")


class Tally:
    """Counts of a sweep session and the time estimate (throughput in work units, see :func:`work_units`)."""

    def __init__(self, todo: list[dict[str, Any]], echo: Callable[[str], None], every_s: float = 30.0):
        self.todo = {r["name"]: r for r in todo}
        self.echo = echo
        self.every_s = every_s
        self.t0 = time.monotonic()
        self.last = self.t0
        self.done: list[str] = []
        self.failed: dict[str, str] = {}
        self.stopped: list[str] = []
        self.running = 0
        self.units_total = sum(work_units(r) for r in todo) or 1.0
        self.units_done = 0.0

    def finish(self, name: str, seconds: float, resumed: int) -> None:
        """Count the point ``name`` as done (``seconds`` it took, ``resumed``: the avalanche it continued from) and
        print the progress."""
        self.done.append(name)
        self.units_done += work_units(self.todo[name])
        extra = f", continued from avalanche {resumed}" if resumed else ""
        self.echo(f"[ep sweep] done {name} ({seconds:.1f} s{extra}); {self.line()}")
        self.last = time.monotonic()

    def fail(self, name: str, why: str) -> None:
        """Count the point ``name`` as failed for the reason ``why`` and print the progress."""
        self.failed[name] = why
        self.units_done += work_units(self.todo[name])
        self.echo(f"[ep sweep] FAILED {name}: {why}; {self.line()}")
        self.last = time.monotonic()

    def line(self) -> str:
        """One progress line: points done, running, failed and left, time elapsed and the estimated time to go."""
        n = len(self.todo)
        left = n - len(self.done) - len(self.failed)
        el = time.monotonic() - self.t0
        eta = el * (self.units_total - self.units_done) / self.units_done if self.units_done > 0 else math.inf
        run = f", {self.running} running" if self.running else ""
        return (f"{len(self.done)}/{n} done{run}, {len(self.failed)} failed, {left} left, "
                f"{_fmt_s(el)} elapsed, ~{_fmt_s(eta) if left else '0s'} to go")

    def tick(self, running: int | None = None) -> None:
        """Update the number of running points and print the progress line if ``every_s`` seconds have passed since the
        last one."""
        if running is not None:
            self.running = running
        now = time.monotonic()
        if now - self.last >= self.every_s:
            self.last = now
            self.echo(f"[ep sweep] {self.line()}")


class PointReport:
    """Progress lines of one running point (inline sweeps: its run is in this process): every ``every_s``
    seconds, what its driver says of its phase (:meth:`~epframework.interfaces.Driver.phase`: the
    preparation, the transient and what it waits for, or steady), the measured events (or the driver's
    ``progress_counter``: cycles) against the number asked, the events so far and their rate in this
    session, and the time since the point started here. Hours-long campaign points otherwise print nothing between their start and end."""

    def __init__(self, name: str, echo: Callable[[str], None], every_s: float):
        self.name, self.echo, self.every_s = name, echo, every_s
        self.t0 = self.last = time.monotonic()
        self.first: int | None = None

    def __call__(self, sim: Any) -> None:
        c = sim.state.counters
        if self.first is None:
            self.first = int(c["avalanches"])
        now = time.monotonic()
        if now - self.last < self.every_s:
            return
        self.last = now
        n = int(c["avalanches"])
        rate = (n - self.first) / max(now - self.t0, 1e-9)
        phase = sim.phase()
        cfg = sim.driver.config
        counter = getattr(cfg, "progress_counter", "measured")  # what the driver counts to ``avalanches``: cycles
        self.echo(f"[ep sweep] {self.name}: {phase}; {int(c.get(counter, 0))}/{cfg.avalanches} "
                  f"{'measured' if counter == 'measured' else counter}, {n} events ({rate:.3g}/s), "
                  f"{_fmt_s(now - self.t0)} here")


class SignalFlag:
    """SIGINT/SIGTERM set ``signum`` and ``event`` (the sweep stops); a second signal sets ``hard``."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.hard = False
        self.event = threading.Event()
        self.old: dict[int, Any] = {}

    def _handler(self, signum: int, frame: Any) -> None:
        if self.signum is not None:
            self.hard = True
        else:
            self.signum = signum
        self.event.set()

    def __enter__(self) -> "SignalFlag":
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                self.old[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc: Any) -> None:
        for s, h in self.old.items():
            signal.signal(s, h)


class SweepStopped(EPError):
    """A sweep was stopped by SIGINT/SIGTERM; running points were checkpointed. ``exit_code`` is
    128 + the signal number."""

    def __init__(self, signum: int, message: str):
        self.signum = int(signum)
        self.exit_code = 128 + self.signum
        super().__init__(message)

    def __reduce__(self) -> Any:
        return (type(self), (self.signum, str(self)))


class PointsFailed(EPError):
    """Some points of a sweep failed (each listed with its one-line error); the others ran. Exit 1."""

    exit_code = 1


def summary_counts(runs: list[dict[str, Any]]) -> dict[str, int]:
    """How many points are in each state on disk (see :func:`point_state`)."""
    out = {"done": 0, "partial": 0, "to run": 0, "stale": 0, "unreadable": 0}
    for r in runs:
        out[point_state(r)[0]] += 1
    return out


# --------------------------------------------------------------------------- the sweep
def _resolve(sweep: SweepConfig, jobs: int | None, scheduler: str | None) -> tuple[str, int]:
    if scheduler:
        return "scheduler", 0
    if jobs is not None:
        return ("inline" if jobs == 1 else "local"), jobs
    if sweep.scheduler:
        return "scheduler", 0
    if sweep.cluster is not None:
        return "cluster", 0
    return ("inline" if sweep.jobs == 1 else "local"), sweep.jobs


def prepare(path: str | Path, overrides: dict[str, Any] | None = None) -> tuple[SweepConfig, list[dict], list[dict]]:
    """Plan a sweep and check its directory: returns the sweep, every point and the points left to
    run. A file made with another scene, or unreadable, refuses the whole sweep in one line."""
    sweep, runs = plan(path, overrides)
    todo = []
    for r in runs:
        state, detail = point_state(r)
        if state in ("stale", "unreadable"):
            what = "remove it, or set another output_dir" if state == "stale" else "remove it to run the point again"
            raise SceneError(f"{detail} ({what})")
        if state != "done":
            todo.append(r)
    return sweep, runs, todo


def run_sweep(path: str | Path, jobs: int | None = None, echo: Callable[[str], None] = print, *,
              scheduler: str | None = None, overrides: dict[str, Any] | None = None,
              debug: bool = False, progress_every_s: float = 300.0) -> list[dict[str, Any]]:
    """Run every point of the sweep not done yet; return the points (see :func:`plan`).

    ``jobs`` (default: the sweep's) worker processes of a local Dask cluster, or ``scheduler``, the
    address of a running Dask scheduler, or the sweep file's ``cluster:``. ``jobs == 1`` runs the points
    one after another in this process. A failed point does not stop the others: they are listed at
    the end and :class:`~epframework.errors.EPError` is raised. SIGINT/SIGTERM stop the sweep after
    the running points have written a checkpoint: :class:`SweepStopped` (exit 130/143). Points run in this
    process print a progress line every ``progress_every_s`` seconds (:class:`PointReport`; 0: none)."""
    sweep, runs, todo = prepare(path, overrides)
    out = _output_dir(sweep)
    mode, n = _resolve(sweep, jobs, scheduler)
    with DirectoryLock(out):
        manifest = {"sweep": str(path), "scene": sweep.scene, "grid": sweep.grid, "set": sweep.set,
                    "overrides": overrides or {},
                    "runs": [{"name": r["name"], "values": r["values"], "path": Path(r["path"]).name} for r in runs]}
        tmp = out / ".sweep.json.tmp"
        tmp.write_text(json.dumps(manifest, indent=1))
        os.replace(tmp, out / "sweep.json")
        where = {"inline": "in this process", "local": f"on a local Dask cluster of {n} workers",
                 "scheduler": f"on the Dask scheduler {scheduler or sweep.scheduler}",
                 "cluster": f"on a {sweep.cluster.type if sweep.cluster else ''} cluster (dask-jobqueue)"}[mode]
        echo(f"[ep sweep] {len(runs)} runs, {len(runs) - len(todo)} already done, {len(todo)} to run {where}; "
             f"output in {out}")
        tally = Tally(todo, echo)
        todo = sorted(todo, key=work_units, reverse=True)  # largest first: the shortest total time
        with SignalFlag() as flag:
            if not todo:
                pass
            elif mode == "inline":
                _run_inline(todo, tally, flag, progress_every_s)
            else:
                from .sweep_dask import run_on_dask

                run_on_dask(todo, tally, flag, mode=mode, jobs=n, sweep=sweep,
                            scheduler=scheduler or sweep.scheduler, debug=debug)
        _finish(path, runs, tally, flag)
    return runs


def _output_dir(sweep: SweepConfig) -> Path:
    out = Path(sweep.output_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        from .storage import describe_oserror

        raise EPError(f"output_dir {out}: cannot create it: {describe_oserror(e)}") from None
    return out


def _run_inline(todo: list[dict], tally: Tally, flag: SignalFlag, every_s: float = 0.0) -> None:
    for r in todo:
        if flag.signum is not None:
            return
        tally.running = 1
        report = PointReport(r["name"], tally.echo, every_s) if every_s > 0 else None
        try:
            res = run_point(r["scene"].to_json(), r["path"], report=report)
        except Interrupted as e:
            flag.signum = flag.signum or e.signum
            tally.stopped.append(r["name"])
            return
        except KeyboardInterrupt:  # a second signal inside the run: its last checkpoint stays
            flag.signum, flag.hard = flag.signum or signal.SIGINT, True
            return
        except EPError as e:
            tally.fail(r["name"], " ".join(str(e).split()))
            continue
        except Exception as e:  # noqa: BLE001 - a bug in one point must not stop the others
            tally.fail(r["name"], f"internal error ({type(e).__name__}: {' '.join(str(e).split())})")
            continue
        finally:
            tally.running = 0
        tally.finish(r["name"], res["seconds"], res["from_avalanche"])


def _finish(path: str | Path, runs: list[dict], tally: Tally, flag: SignalFlag) -> None:
    c = summary_counts(runs)
    el = _fmt_s(time.monotonic() - tally.t0)
    if flag.signum is not None:
        name = signal.Signals(flag.signum).name
        how = "at once (second signal)" if flag.hard else "after checkpointing the running points"
        raise SweepStopped(flag.signum, f"[ep sweep] stopped by {name} {how}: {c['done']}/{len(runs)} done, "
                           f"{c['partial']} with a checkpoint, {c['to run']} not started, {len(tally.failed)} failed "
                           f"after {el}; continue with: ep sweep {path}")
    tally.echo(f"[ep sweep] finished in {el}: {c['done']}/{len(runs)} done ({len(tally.done)} in this session), "
               f"{len(tally.failed)} failed")
    if tally.failed:
        for name, why in tally.failed.items():
            tally.echo(f"[ep sweep]   failed {name}: {why}")
        raise PointsFailed(f"{len(tally.failed)} of {len(runs)} points failed (listed above); the others are done")


# --------------------------------------------------------------------------- job arrays, dry run
def _yaml_value(v: Any) -> str:
    import yaml

    return yaml.safe_dump(v, default_flow_style=True, width=10**9).strip().removesuffix("...").strip()


def list_commands(path: str | Path, overrides: dict[str, Any] | None = None) -> list[str]:
    """One ``ep run`` command per point (in index order), giving the same scene and the same output
    file as the sweep: for job arrays on clusters without Dask."""
    import shlex

    path = Path(path)
    sweep, runs = plan(path, overrides)
    scene = path.parent / sweep.scene
    cmds = []
    for r in runs:
        sets = {**sweep.set, **(overrides or {}), **r["values"]}
        args = ["ep", "run", str(scene)] + [a for k, v in sets.items() for a in ("--set", f"{k}={_yaml_value(v)}")]
        cmds.append(" ".join(shlex.quote(a) for a in args + ["--output", r["path"]]))
    return cmds


def run_index(path: str | Path, index: int, echo: Callable[[str], None] = print,
              overrides: dict[str, Any] | None = None, progress_every_s: float = 300.0) -> dict[str, Any]:
    """Run point ``index`` (0-based, as ``--list`` and ``--dry-run`` number them) in this process:
    done already → nothing; a checkpoint → continued. Holds a shared lock on the output directory
    (array tasks run side by side; a whole ``ep sweep`` on the directory is refused meanwhile).
    SIGINT/SIGTERM: checkpoint and :class:`~epframework.errors.Interrupted`."""
    sweep, runs = plan(path, overrides)
    if not 0 <= index < len(runs):
        raise EPError(f"--index {index}: the sweep has {len(runs)} points (0 to {len(runs) - 1})")
    r = runs[index]
    state, detail = point_state(r)
    if state in ("stale", "unreadable"):
        raise SceneError(detail)
    if state == "done":
        echo(f"[ep sweep] point {index} ({r['name']}) is done: {r['path']}")
        return r
    out = _output_dir(sweep)
    with DirectoryLock(out, shared=True):
        echo(f"[ep sweep] point {index} of {len(runs)}: {r['name']}" + (f" ({detail})" if detail else ""))
        report = PointReport(r["name"], echo, progress_every_s) if progress_every_s > 0 else None
        res = run_point(r["scene"].to_json(), r["path"], report=report)
    echo(f"[ep sweep] done {r['name']} in {res['seconds']:.1f} s: {r['path']}")
    return r


def dry_run(path: str | Path, overrides: dict[str, Any] | None = None) -> list[str]:
    """Lines telling every point, its state on disk (done, partial, to run) and the totals."""
    _, runs = plan(path, overrides)
    lines = []
    counts: dict[str, int] = {}
    for r in runs:
        state, detail = point_state(r)
        counts[state] = counts.get(state, 0) + 1
        vals = " ".join(f"{k}={_yaml_value(v)}" for k, v in r["values"].items())
        lines.append(f"{r['index']:>4}  {state:<10} {r['name']:<28} {vals}" + (f"  [{detail}]" if state != "done" and detail else ""))
    lines.append(f"{len(runs)} points: " + ", ".join(f"{counts.get(k, 0)} {k}" for k in ("done", "partial", "to run"))
                 + "".join(f", {counts[k]} {k}" for k in ("stale", "unreadable") if counts.get(k)))
    return lines
