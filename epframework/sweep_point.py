"""What a sweep (:mod:`epframework.sweep`) and its Dask executor (:mod:`epframework.sweep_dask`)
share: one point's files and its run, the stop requests of this process, the batch systems' names.
Below both, so that neither imports the other back."""
from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path
from typing import Any, Callable

from .config import validate_scene
from .errors import SceneError

JOBQUEUE_TYPES = {"slurm": "SLURMCluster", "pbs": "PBSCluster", "sge": "SGECluster", "lsf": "LSFCluster",
                  "htcondor": "HTCondorCluster", "oar": "OARCluster", "moab": "MoabCluster"}


# --------------------------------------------------------------------------- state on disk
def partial_path(path: str | Path) -> Path:
    """The file a point runs into, ``NAME.h5.partial``, until it is complete."""
    return Path(f"{path}.partial")


def stored_scene(path: Path) -> Any:
    """The scene stored in a run file, through today's models (keys added since, with their defaults,
    do not make an old run different)."""
    from .storage import read_run

    with read_run(path) as f:
        stored = json.loads(f.attrs["scene"])
    try:
        return json.loads(validate_scene(stored).to_json())
    except SceneError:
        return stored


def _file_info(path: Path) -> dict[str, Any]:
    from .storage import read_run

    with read_run(path) as f:
        complete = bool(f.attrs.get("complete", False))
        aval = int(f["checkpoint"].attrs.get("avalanches", 0)) if "checkpoint" in f else 0
    return {"scene": stored_scene(path), "complete": complete, "avalanches": aval}


def shorter_measurement(stored: dict[str, Any], want: dict[str, Any]) -> bool:
    """Whether the stored scene (JSON data) is ``want`` but for fewer measured avalanches (``driver.avalanches``):
    a complete run of it can go on from its end (``resume_run(..., extend_to=...)``)."""
    a = stored.get("driver", {}).get("avalanches") if isinstance(stored.get("driver"), dict) else None
    b = want.get("driver", {}).get("avalanches")
    if any(not isinstance(v, int) or isinstance(v, bool) for v in (a, b)) or b <= a:
        return False
    return {**stored, "driver": {**stored["driver"], "avalanches": b}} == want


def work_units(run: dict[str, Any]) -> float:
    """A rough cost of a point for ordering and the time estimate: sites × measured avalanches."""
    s = run["scene"]
    return float(s.lattice.n_sites) * float(getattr(s.driver, "avalanches", 1) or 1)


# --------------------------------------------------------------------------- one point
# Worker-side stop requests: a signal received by this process, or a stop asked by a sweep (token).
_stop_lock = threading.Lock()
_stop_signal: dict[str, int] = {}
_running: set[str] = set()


def request_stop(token: str, signum: int) -> None:
    """Ask the points of sweep ``token`` running in this process to checkpoint and stop."""
    with _stop_lock:
        _stop_signal[token] = int(signum)


def running_points() -> list[str]:
    """The points running in this process (paths)."""
    with _stop_lock:
        return sorted(_running)


def stop_requested(token: str | None) -> int | None:
    """The signal number that stops the points of sweep ``token`` in this process, or None."""
    with _stop_lock:
        return _stop_signal.get("*") or (_stop_signal.get(token) if token else None)


def _copy_exclusive(src: Path, dst: Path) -> None:
    """Copy ``src`` to ``dst`` through a temporary file renamed into place (``dst`` is whole or absent)."""
    import shutil

    tmp = dst.with_name(f".{dst.name}.copy")
    try:
        shutil.copyfile(src, tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, dst)
    finally:
        if tmp.exists():
            tmp.unlink()


def run_point(scene_json: str, path: str, token: str | None = None,
              report: Callable[[Any], None] | None = None) -> dict[str, Any]:
    """Run one point of a sweep into ``PATH.partial``, renamed to ``PATH`` when complete; a checkpoint
    left in ``PATH.partial`` (or an incomplete ``PATH`` written by ``ep run``) is continued,
    bit-identically. Returns ``{"status": "done" | "not started", "seconds", "from_avalanche"}``.

    In the main thread, SIGINT/SIGTERM stop the run after a checkpoint (:class:`Interrupted`); in a
    worker thread the same happens when :func:`request_stop` is called for ``token`` (or the worker
    process got a signal). ``Interrupted`` is never caught here. ``report(sim)``, if given, is called
    after every event of the run (the sweep's progress lines)."""
    from .config import scene_from_json
    from .simulation import Simulation, resume_run

    with _stop_lock:  # registered before the stop check: a stopping sweep waits for it or it does not start
        _running.add(path)
    try:
        if stop_requested(token):
            return {"status": "not started", "seconds": 0.0, "from_avalanche": 0}
        scene = scene_from_json(scene_json)
        final, part = Path(path), partial_path(path)
        t0 = time.perf_counter()

        def poll(sim: Any) -> None:
            s = stop_requested(token)
            if s:
                sim.request_stop(s)

        worker = threading.current_thread() is not threading.main_thread()

        def poll_and_report(sim: Any) -> None:
            poll(sim)
            if report is not None:
                report(sim)

        progress: Callable[[Any], None] | None = poll_and_report if worker else report
        want = json.loads(scene.to_json())

        def go_on(p: Path) -> int:  # continue p; a complete run of fewer avalanches goes on from its end
            info = _file_info(p)
            longer = info["complete"] and shorter_measurement(info["scene"], want)
            resume_run(p, progress=progress, extend_to=scene.driver.avalanches if longer else None)
            return int(info["avalanches"])

        start = 0
        final_info = _file_info(final) if final.exists() else None
        if final_info is not None and not final_info["complete"]:  # written by `ep run ... --output PATH`
            start = go_on(final)
        else:
            if final_info is not None and not part.exists():  # complete and shorter (point_state): a copy goes on
                _copy_exclusive(final, part)
            if part.exists():
                start = go_on(part)
            else:
                Simulation(scene).run(output=str(part), progress=progress)
            os.replace(part, final)  # the final name exists only for complete runs
    finally:
        with _stop_lock:
            _running.discard(path)
    return {"status": "done", "seconds": time.perf_counter() - t0, "from_avalanche": start}
