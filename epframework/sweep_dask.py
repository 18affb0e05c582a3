"""Running the points of a sweep on Dask (``dask.distributed``): a local cluster, a running scheduler,
or a dask-jobqueue cluster (SLURM, PBS, ...).

Each point is one task (:func:`epframework.sweep.run_point`), submitted largest first. Dask reruns the
task of a worker that died (up to ``distributed.scheduler.allowed-failures`` times, 3 by default); the
rerun continues from the point's last checkpoint, so the results are those of an uninterrupted sweep.

Workers get the :class:`SweepWorkerGuard` plugin: SIGINT/SIGTERM received by a worker process make its
running points checkpoint and stop, then the worker retires (so that a batch system's pre-emption
costs nothing but the time since the end of the last avalanche); a worker started by a nanny is also
made to die with its parent (``PR_SET_PDEATHSIG`` on Linux), so that SIGKILL of ``ep sweep`` leaves
no worker behind even while a worker is inside a long compiled call.

A stop of the sweep itself (a signal to ``ep sweep``) is sent to every worker with ``Client.run``;
the points end after their current avalanche with a checkpoint.
"""
from __future__ import annotations

import asyncio
import logging
import os
import signal
import sys
import threading
import time
import uuid
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any, Iterator

from distributed import Client, LocalCluster, as_completed
from distributed.diagnostics.plugin import WorkerPlugin

from . import sweep_point as sp
from .errors import EPError, Interrupted

if TYPE_CHECKING:  # pragma: no cover - the types of what ep sweep hands over
    from .sweep import ClusterConfig, SignalFlag, SweepConfig, Tally

STOP_GRACE_S = 60.0  # how long a stopping sweep waits for its running points to checkpoint
MAX_INTERRUPTS = 3  # a point stopped this many times by its worker's own signals is listed as failed
_SIGNALS = (signal.SIGINT, signal.SIGTERM)


# --------------------------------------------------------------------------- worker side
def _die_with_parent() -> bool:
    """Linux: SIGKILL this process when its parent dies (``prctl(PR_SET_PDEATHSIG)``)."""
    if not sys.platform.startswith("linux"):
        return False
    import ctypes

    parent = os.getppid()
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(1, signal.SIGKILL, 0, 0, 0) != 0:  # PR_SET_PDEATHSIG = 1
        return False
    if os.getppid() != parent:  # the parent died before the call
        os._exit(1)
    return True


class SweepWorkerGuard(WorkerPlugin):
    """Worker plugin of ``ep sweep``: signals checkpoint the running points, then retire the worker;
    a nanny's worker dies with its parent."""

    idempotent = True

    def setup(self, worker: Any) -> None:
        """Install the signal handlers on the worker's main thread and make a nanny's worker die with its parent."""
        self.worker = worker
        self.loop = asyncio.get_running_loop() if _has_loop() else None
        if threading.current_thread() is not threading.main_thread():
            return
        for s in _SIGNALS:
            signal.signal(s, self._handler)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _SIGNALS)  # blocked at spawn by ep sweep (see _blocked)
        if getattr(worker, "nanny", None):
            _die_with_parent()

    def _handler(self, signum: int, frame: Any) -> None:
        if sp.stop_requested("*"):  # a second signal: as if there were no handler
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        sp.request_stop("*", signum)
        if self.loop is not None:
            self.loop.call_soon_threadsafe(lambda: asyncio.ensure_future(self._retire()))

    async def _retire(self) -> None:
        t0 = time.monotonic()
        while sp._running and time.monotonic() - t0 < STOP_GRACE_S:
            await asyncio.sleep(0.05)
        await asyncio.sleep(0.2)  # let the results of the stopped points reach the scheduler
        try:
            await self.worker.close(reason="ep-sweep: signal", nanny=True)
        except Exception:  # noqa: BLE001 - closing anyway
            os._exit(128 + (sp.stop_requested("*") or 15))


def _has_loop() -> bool:
    try:
        asyncio.get_running_loop()
        return True
    except RuntimeError:
        return False


def _worker_info() -> dict[str, Any]:
    import epframework

    return {"epframework": epframework.__version__, "pid": os.getpid()}


# --------------------------------------------------------------------------- clusters
@contextmanager
def _blocked() -> Iterator[None]:
    """Block SIGINT/SIGTERM in this thread while a cluster starts: the threads Dask creates and the
    worker processes they spawn inherit the mask, so a signal sent to the process group then is held
    until the worker's plugin handles it (no KeyboardInterrupt traceback from a half-started worker).
    This thread gets the held signals when the block ends."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def jobqueue_cluster(cfg: ClusterConfig, scale: bool = True) -> Any:
    """The dask-jobqueue cluster of a ``cluster:`` section (``scale``: submit its jobs). Each worker
    runs one point at a time (``--nthreads 1``: the compiled loops are serial). Refused in one line
    where dask-jobqueue or the batch system's submit command is missing."""
    import shutil

    try:
        import dask_jobqueue
    except ImportError:
        raise EPError("cluster: needs dask-jobqueue: pip install 'epframework[cluster]'") from None
    cls = getattr(dask_jobqueue, sp.JOBQUEUE_TYPES[cfg.type])
    kw = dict(cfg.model_extra or {})
    kw.setdefault("cores", 1)
    kw.setdefault("memory", "4GB")
    kw.setdefault("processes", 1)
    kw["worker_extra_args"] = list(kw.get("worker_extra_args") or []) + ["--nthreads", "1"]
    submit = getattr(getattr(cls, "job_cls", None), "submit_command", None)
    if scale and submit and shutil.which(submit.split()[0]) is None:
        raise EPError(f"cluster: type {cfg.type} submits jobs with {submit.split()[0]}, which is not on this machine: "
                      "run ep sweep on a login node of the cluster")
    try:
        cluster = cls(**kw)
    except (TypeError, ValueError) as e:
        raise EPError(f"cluster: {' '.join(str(e).split())}") from None
    if scale:
        if cfg.maximum_jobs:
            cluster.adapt(minimum_jobs=0, maximum_jobs=cfg.maximum_jobs)
        else:
            cluster.scale(jobs=cfg.jobs)
    return cluster


def connect(mode: str, jobs: int, sweep: SweepConfig, scheduler: str | None, debug: bool) -> tuple[Client, Any]:
    """A client (and the cluster it owns, or None) for ``mode``: ``local``, ``scheduler`` or ``cluster``."""
    level = logging.WARNING if debug else logging.CRITICAL
    for name in ("distributed", "dask_jobqueue", "tornado", "asyncio"):
        logging.getLogger(name).setLevel(level)
    cluster = None
    with _blocked():
        try:
            if mode == "local":
                cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                                       dashboard_address=":0", silence_logs=level)
                client = Client(cluster)
            elif mode == "cluster":
                assert sweep.cluster is not None  # the mode is "cluster" only with a cluster: section
                cluster = jobqueue_cluster(sweep.cluster)
                client = Client(cluster)
            elif scheduler and os.path.isfile(scheduler):  # a scheduler file (dask scheduler --scheduler-file)
                client = Client(scheduler_file=scheduler, timeout="20s")
            else:
                client = Client(scheduler, timeout="20s")
        except EPError:
            raise
        except OSError as e:
            raise EPError(f"cannot reach the Dask scheduler {scheduler}: {' '.join(str(e).split())}") from None
        client.register_plugin(SweepWorkerGuard(), name="epframework-sweep-guard")
    return client, cluster


# --------------------------------------------------------------------------- the loop
def run_on_dask(todo: list[dict], tally: Tally, flag: SignalFlag, *, mode: str, jobs: int,
                sweep: SweepConfig, scheduler: str | None, debug: bool = False) -> None:
    """Run ``todo`` as Dask tasks until all are done or failed, or the sweep is stopped (``flag``)."""
    client, cluster = connect(mode, jobs, sweep, scheduler, debug)
    token = uuid.uuid4().hex[:12]
    try:
        if mode == "scheduler":
            _check_workers(client)
        attempts: dict[str, int] = {}
        futs: dict[Any, dict] = {}

        def submit(r: dict) -> Any:
            attempts[r["name"]] = attempts.get(r["name"], 0) + 1
            f = client.submit(sp.run_point, r["scene"].to_json(), os.path.abspath(r["path"]), token,
                              key=f"ep-point-{r['name']}-{token}-{attempts[r['name']]}", pure=False,
                              priority=int(sp.work_units(r)))
            futs[f] = r
            return f

        ac = as_completed([submit(r) for r in todo])
        stopping_since = None
        next_poll = 0.0
        while not ac.is_empty():
            batch = [(f, futs.pop(f)) for f in ac.next_batch(block=False)]
            if batch:
                tally.running = _running_count(client, futs) or 0
            for f, r in batch:
                _outcome(f, r, tally, flag, stopping_since is not None, attempts, lambda r=r: ac.add(submit(r)))
            if flag.signum is not None and stopping_since is None:
                stopping_since = time.monotonic()
                next_poll = 0.0
                _call_workers(client, sp.request_stop, token, flag.signum)
            if stopping_since is not None:
                # done when no worker runs a point any more: the stopped ones have written their checkpoint
                # (points not started yet are not waited for: they are simply left for the next run)
                if flag.hard or time.monotonic() - stopping_since > STOP_GRACE_S:
                    break
                if time.monotonic() >= next_poll:
                    next_poll = time.monotonic() + 0.2
                    running = _call_workers(client, sp.running_points)
                    if running is not None and not any(v for v in running.values() if isinstance(v, list)):
                        break
            if time.monotonic() >= next_poll and stopping_since is None:
                next_poll = time.monotonic() + 5.0
                tally.tick(_running_count(client, futs))
            flag.event.wait(0.1)
    finally:
        _close(client, cluster)


def _outcome(f: Any, r: dict, tally: Tally, flag: SignalFlag, stopping: bool, attempts: dict,
             resubmit: Any) -> None:
    from distributed.scheduler import KilledWorker

    name = r["name"]
    if f.status == "finished":
        res = f.result()
        if res["status"] == "done":
            tally.finish(name, res["seconds"], res["from_avalanche"])
        return
    if f.status == "cancelled":
        return
    exc = f.exception()
    if stopping or flag.signum is not None:  # whatever ended it, a stopped point keeps its last checkpoint
        tally.stopped.append(name)
        return
    if not isinstance(exc, Exception):  # lost with its worker (status "lost"): run it again
        if attempts[name] < MAX_INTERRUPTS:
            resubmit()
        else:
            tally.fail(name, f"lost {attempts[name]} times with its worker")
        return
    if isinstance(exc, Interrupted):
        if attempts[name] < MAX_INTERRUPTS:  # its worker alone was stopped (pre-empted): run it elsewhere
            resubmit()
        else:
            tally.fail(name, f"stopped {attempts[name]} times by signals to its workers; last: {exc}")
    elif isinstance(exc, KilledWorker):
        tally.fail(name, "its worker died while running it, on every try (out of memory? killed?); "
                         f"its last checkpoint is kept ({' '.join(str(exc).split())})")
    elif isinstance(exc, EPError):
        tally.fail(name, " ".join(str(exc).split()))
    else:
        tally.fail(name, f"internal error ({type(exc).__name__}: {' '.join(str(exc).split())})")


def _call_workers(client: Client, fn: Any, *args: Any, timeout: float = 5.0) -> dict | None:
    """``fn(*args)`` on every worker (``Client.run``); None when they did not all answer within ``timeout``."""
    out: dict = {}

    def call() -> None:
        try:
            out["r"] = client.run(fn, *args, on_error="ignore")
        except Exception:  # noqa: BLE001 - a closing cluster: no answer
            pass

    t = threading.Thread(target=call, daemon=True)
    t.start()
    t.join(timeout)
    return out.get("r")


def _running_count(client: Client, futs: dict) -> int | None:
    try:
        keys = {f.key for f in futs}
        return sum(1 for ks in client.processing().values() for k in ks if k in keys)
    except Exception:  # noqa: BLE001 - the count is cosmetic
        return None


def _check_workers(client: Client) -> None:
    import epframework

    info = client.run(_worker_info, on_error="return")
    if not info:
        client.wait_for_workers(1, timeout=60)
        info = client.run(_worker_info, on_error="return")
    for addr, v in info.items():
        if isinstance(v, BaseException):
            raise EPError(f"Dask worker {addr} cannot run epframework ({type(v).__name__}: {v})")
        if v["epframework"] != epframework.__version__:
            raise EPError(f"Dask worker {addr} has epframework {v['epframework']}, this is {epframework.__version__}")


def _close(client: Client, cluster: Any) -> None:
    # default timeouts: shorter ones make distributed's own exit handlers wait longer (measured: 12 s, not 2 s)
    try:
        client.close(timeout=10)
    except Exception:  # noqa: BLE001 - closing anyway
        pass
    if cluster is not None:
        try:
            cluster.close(timeout=10)
        except Exception:  # noqa: BLE001
            pass
