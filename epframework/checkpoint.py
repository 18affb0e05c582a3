"""The run state as stored in a run file's ``/checkpoint`` group, and how it is put back.

What a checkpoint holds (everything a run's future depends on, see ``docs/reliability.md``)::

    /checkpoint               attrs: format, avalanches, measured, reason (start | interval | signal | final),
                                     written (local time), wall_s (run time so far, all sessions),
                                     counters (JSON), numpy_streams (JSON: every PCG64 generator's state),
                                     lengths (JSON: {group: {dataset: length}} of the per-event datasets),
                                     fft_threshold (the resolved numerics.fft_threshold; -1: none),
                                     engine_stats (JSON: the rule's statistics summed over sessions),
                                     sha256 (checksum of every dataset of the file and the attributes
                                     above with the stored scene and seed; verified on resume)
    /checkpoint/state/<name>            every array of the State (exact dtype; one value per site: lattice-shaped)
    /checkpoint/compiled_streams/<name> every compiled (xoshiro256**) stream's 4-word state
    /checkpoint/observables/<name>/...  every observable's state_dict() (nested dicts become groups)

Restoring assumes a run built again from the same scene (stored in the file), which recreates every
array and stream with the right shape; the values are then overwritten in place, so plugins that keep
references to state arrays or to a compiled stream keep seeing the restored values.
"""
from __future__ import annotations

import hashlib
import json
import logging
import math
import time
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from .errors import RunError

if TYPE_CHECKING:  # pragma: no cover
    from .interfaces import Observable
    from .state import Context, State, Streams


class Checkpointed(Protocol):
    """What a checkpoint reads of a run and puts back (:class:`epframework.simulation.Simulation`
    gives it): the state, the streams, the observables by group label, the run time, the engine
    statistics, the resolved FFT threshold (``ctx.fft_threshold``) and the run file's writer (for
    its path in messages)."""

    state: State
    streams: Streams
    ctx: Context
    writer: Any
    #: run time and engine statistics of the sessions before this one (set by :func:`restore`)
    wall_before: float
    stats_before: dict[str, float]
    #: the load of an avalanche given up at a signal (stored as ``pending_load``), or None
    pending_load: Any

    def labelled_observables(self) -> list[tuple[str, Observable]]:
        """The observables with the labels that name their groups and checkpoint entries."""
        ...

    def elapsed(self) -> float:
        """Wall-clock seconds of the run so far, sessions before this one included."""
        ...

    def engine_stats(self) -> dict[str, float]:
        """The engine's counters summed over the sessions so far."""
        ...

log = logging.getLogger("epframework")

CHECKPOINT_FORMAT = "epframework-checkpoint/2"
OLD_FORMATS = ("epframework-checkpoint/1",)  # no checksum: resumed with a warning
#: checkpoint attributes covered by the checksum (with the state, streams and observables' datasets
#: and the run's stored scene and seed); ``written``, ``reason`` and ``wall_s`` are informational
DIGEST_ATTRS = ("format", "avalanches", "measured", "counters", "numpy_streams", "lengths", "fft_threshold",
                "engine_stats")


def text(v: Any) -> str:
    """An attribute as str (checkpoint attributes are stored as fixed-length bytes)."""
    return v.decode() if isinstance(v, bytes) else str(v)


def _put(group: Any, name: str, value: np.ndarray) -> None:
    """Write ``value`` as dataset ``name``, in place when shape and dtype match (no file growth)."""
    value = np.asarray(value)
    if name in group:
        ds = group[name]
        if ds.shape == value.shape and ds.dtype == value.dtype:
            ds[...] = value
            return
        del group[name]
    group.create_dataset(name, data=value)


def _put_tree(group: Any, d: dict[str, Any]) -> None:
    from .layout import is_scale

    for k in [k for k in group if k not in d and not is_scale(group[k])]:  # dimension scales stay
        del group[k]
    for k, v in d.items():
        if isinstance(v, dict):
            _put_tree(group.require_group(k), v)
        else:
            _put(group, k, v)


def _get_tree(group: Any) -> dict[str, Any]:
    import h5py

    from .layout import is_scale

    return {k: (_get_tree(v) if isinstance(v, h5py.Group) else v[()]) for k, v in group.items() if not is_scale(v)}


def _lattice_shaped(arrays: dict[str, np.ndarray], shape: tuple[int, ...] | None) -> dict[str, np.ndarray]:
    """The state arrays with one value per site as arrays of the lattice's shape (views, no copy)."""
    if not shape:
        return dict(arrays)
    n = int(np.prod(shape))
    return {k: (a.reshape(shape) if a.ndim == 1 and a.size == n else a) for k, a in arrays.items()}


def _plain(v: Any) -> Any:
    if isinstance(v, bytes):
        return v.decode("utf-8", "surrogateescape")
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    return v


def digest(g: Any) -> str:
    """SHA-256 of everything a resume reads from the run file of the checkpoint group ``g``: every dataset
    of the file (name, dtype, shape, maximal shape, bytes, in sorted order: the state, streams and
    observables' accumulators under ``g`` and every per-event series), the attributes ``DIGEST_ATTRS``
    of ``g`` and the run's stored ``scene`` and ``seed``."""
    import h5py

    h = hashlib.sha256()

    def feed(*parts: Any) -> None:
        for p in parts:
            b = p if isinstance(p, bytes) else json.dumps(p, sort_keys=True).encode()
            h.update(len(b).to_bytes(8, "little"))
            h.update(b)

    root = g.file.attrs
    feed("scene", _plain(root.get("scene")), "seed", _plain(root.get("seed")))
    for k in DIGEST_ATTRS:
        feed(k, _plain(g.attrs.get(k)))
    if "pending_load" in g.attrs:  # only where there is one: the digests of every other checkpoint stay
        feed("pending_load", _plain(g.attrs["pending_load"]))
    names: list[str] = []
    f = g.file
    f.visit(names.append)
    for name in sorted(names):
        obj = f[name]
        if isinstance(obj, h5py.Dataset):
            a = np.ascontiguousarray(obj[()])
            feed(name, a.dtype.str, list(a.shape), list(obj.maxshape or ()), a.tobytes())
    return h.hexdigest()


def stored_fft_threshold(path: Any) -> int | None:
    """The FFT threshold a run's checkpoint was made with (None: not recorded or no FFT path)."""
    from .storage import read_run_checked

    with read_run_checked(path) as f:
        v = f["checkpoint"].attrs.get("fft_threshold") if "checkpoint" in f else None
    try:
        v = int(v) if v is not None else -1
    except (TypeError, ValueError):
        raise RunError(f"{path}: malformed checkpoint (fft_threshold {v!r})") from None
    return v if v >= 0 else None


def check_finite(state: Any) -> None:
    """Raise if a floating state array holds NaN or ±inf (such a state is never checkpointed), except
    +inf where ``state.infinite_ok`` allows it (the thresholds of pinned sites)."""
    allowed = getattr(state, "infinite_ok", {})
    for name, a in state.arrays.items():
        if a.dtype.kind in "fc" and not np.isfinite(a).all():
            bad = ~np.isfinite(a).reshape(-1)
            ok = allowed.get(name)
            if ok is not None and ok.size:
                bad[ok] &= ~np.isposinf(a.reshape(-1)[ok])
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise RunError(f"non-finite stress: state array {name!r} holds {a.flat[i].item()!r} at site {i}")


def writer_for(sim: Checkpointed, reason: str):
    """A function ``write(group, lengths)`` storing the simulation's current state in ``group``."""

    def write(g: Any, lengths: dict[str, dict[str, int]]) -> None:
        st = sim.state
        _put_tree(g.require_group("state"), _lattice_shaped(st.arrays, tuple(sim.ctx.shape)))
        streams = sim.streams.state_dict()
        _put_tree(g.require_group("compiled_streams"), streams["compiled"])
        _put_tree(g.require_group("observables"),
                  {label: dict(obs.state_dict()) for label, obs in sim.labelled_observables()})
        c = st.counters
        a = g.attrs
        # strings as fixed-length ASCII: rewriting a variable-length string attribute leaves ~4 KiB of
        # dead global-heap space in the file at every checkpoint
        a["format"] = np.bytes_(CHECKPOINT_FORMAT)
        a["avalanches"] = int(c["avalanches"])
        a["measured"] = int(c["measured"])
        a["reason"] = np.bytes_(reason)
        a["written"] = np.bytes_(time.strftime("%Y-%m-%dT%H:%M:%S%z"))
        a["wall_s"] = float(sim.elapsed())
        a["counters"] = np.bytes_(json.dumps(dict(c)))  # floats round-trip exactly (shortest repr)
        a["numpy_streams"] = np.bytes_(json.dumps(streams["numpy"]))
        a["lengths"] = np.bytes_(json.dumps(lengths))
        thr = sim.ctx.fft_threshold
        a["fft_threshold"] = int(thr) if thr is not None else -1
        a["engine_stats"] = np.bytes_(json.dumps(sim.engine_stats()))
        pending = sim.pending_load
        if pending is not None:  # an avalanche given up at a signal: the resumed run relaxes this load first
            in_event = [r.gpath for r in sim.writer.recorders if r.in_event]  # rows of the avalanche given up
            a["pending_load"] = np.bytes_(json.dumps(pending_load_record(pending, in_event)))
        elif "pending_load" in a:
            del a["pending_load"]
        a["sha256"] = np.bytes_(digest(g))  # read back from the group: exactly what a resume will check

    return write


def _load_types() -> dict[str, type]:
    from .engine.timed import TimedLoad
    from .interfaces import Load

    return {"Load": Load, "TimedLoad": TimedLoad}


def pending_load_record(load: Any, in_event: list[str]) -> dict[str, Any]:
    """The load of an avalanche given up at a signal, as stored in the checkpoint (``pending_load``), with
    the recorders that appended rows for it before (``in_event``: their groups)."""
    import dataclasses

    name = type(load).__name__
    if _load_types().get(name) is not type(load) or not dataclasses.is_dataclass(load):
        raise RunError(f"cannot checkpoint a load of type {name} in the middle of its avalanche")
    return {"type": name, "fields": {f.name: getattr(load, f.name) for f in dataclasses.fields(load)},
            "in_event": list(in_event)}


def pending_load_from(d: Any) -> Any:
    """The load stored by :func:`pending_load_record`."""
    cls = _load_types().get(str(d.get("type"))) if isinstance(d, dict) else None
    if cls is None or not isinstance(d.get("fields"), dict) or not isinstance(d.get("in_event", []), list):
        raise RunError(f"pending_load is malformed: {d!r}"[:200])
    return cls(**d["fields"])


def restore(sim: Checkpointed, g: Any) -> dict[str, dict[str, int]]:
    """Put the checkpoint ``g`` back into a freshly built simulation; return the dataset lengths.

    The checksum is verified first: a checkpoint changed after it was written (a flipped byte, an
    edited value) is refused and nothing of it is used. Any other malformation is one ``RunError``."""
    w = sim.writer
    where = f"{w.path if w is not None else g.file.filename}: checkpoint"
    try:
        fmt = text(g.attrs.get("format", ""))
        if fmt == CHECKPOINT_FORMAT:
            want = text(g.attrs.get("sha256", ""))
            if not want:
                raise RunError(f"{where} has no checksum: refusing to resume it")
            if digest(g) != want:
                raise RunError(f"{where} does not match its checksum (the file was corrupted or edited after "
                               "it was written): refusing to resume it")
        elif fmt in OLD_FORMATS:
            log.warning("%s: written by an older version without a checksum; it cannot be verified", where)
        else:
            raise RunError(f"{where}: unknown format {fmt!r} (expected {CHECKPOINT_FORMAT})")
        return _restore(sim, g)
    except RunError as e:
        if str(e).startswith(where):
            raise
        raise RunError(f"{where}: {e}") from None
    except Exception as e:  # a crafted or damaged file: missing groups, wrong types, unreadable data
        raise RunError(f"{where} is malformed ({type(e).__name__}: {' '.join(str(e).split())})") from None


def _restore(sim: Checkpointed, g: Any) -> dict[str, dict[str, int]]:
    st = sim.state
    saved = _get_tree(g["state"])
    if set(saved) != set(st.arrays):
        raise RunError(f"state arrays {sorted(saved)} do not match this build's {sorted(st.arrays)}")
    for name, value in saved.items():
        a = st.arrays[name]
        if value.size == a.size and value.shape != a.shape:  # stored in the lattice's shape (or flat, older files)
            value = value.reshape(a.shape)
        if a.shape != value.shape or a.dtype != value.dtype:
            raise RunError(f"state array {name!r} is {value.dtype}{value.shape}, the run has {a.dtype}{a.shape}")
        a[...] = value
    counters = json.loads(g.attrs["counters"])
    if not isinstance(counters, dict) or not all(
            isinstance(k, str) and isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            for k, v in counters.items()):
        raise RunError("checkpoint counters are malformed")
    st.counters.clear()
    st.counters.update(counters)
    compiled = {k: np.asarray(v, dtype=np.uint64) for k, v in _get_tree(g["compiled_streams"]).items()}
    sim.streams.load_state_dict({"numpy": json.loads(g.attrs["numpy_streams"]), "compiled": compiled})
    obs_saved = _get_tree(g["observables"]) if "observables" in g else {}
    for label, obs in sim.labelled_observables():
        obs.load_state_dict(obs_saved.get(label, {}))
    sim.wall_before = float(g.attrs.get("wall_s", 0.0))
    sim.pending_load = None
    if "pending_load" in g.attrs:
        d = json.loads(g.attrs["pending_load"])
        sim.pending_load = pending_load_from(d)
        for rec in getattr(sim.writer, "recorders", ()):
            if rec.gpath in d.get("in_event", []):
                rec.continue_event()
    sim.stats_before = {k: v for k, v in json.loads(g.attrs.get("engine_stats", "{}")).items()
                        if isinstance(v, (int, float))}
    return json.loads(g.attrs["lengths"])
