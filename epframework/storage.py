"""HDF5 output: one file per run, readable with plain h5py (layout in ``docs/output.md``).

::

    /                    attrs: scene (validated JSON), versions (JSON), seed, format, created,
                                complete (False until the run has finished), sessions (JSON)
    /observables/<name>  attrs: plugin, config (JSON); 1-d resizable datasets (one value per event)
                         and fixed arrays (accumulated histograms)
    /checkpoint          the full run state at the moment the file was written (see checkpoint.py)
    /numerics            datasets resync_avalanche, resync_drift (one row per exact recomputation
                         of the stress); attrs: dtype, recompute_every, drift_max, resync_s and the
                         rule's engine statistics (fft_threshold, columns, fft_steps, fft_calls)
    /timing              attrs: wall_s, steps, avalanches, measured, strain

Crash safety (``docs/reliability.md``). The file at the output path ``RUN.h5`` is never written in
place. The run appends to a *work file* held in memory (h5py's ``core`` driver without backing store,
loaded from ``RUN.h5`` on resume); a checkpoint flushes every buffer and the run state into it, writes
its image to ``.RUN.h5.tmp`` (created exclusively, symlinks not followed), fsyncs that copy and renames
it over ``RUN.h5`` (``os.replace``, atomic on POSIX), then fsyncs the directory. So ``RUN.h5`` is, at
every instant — SIGKILL or power loss during any write included — either absent (before the first
checkpoint), the previous complete checkpoint, or the new one; its per-event datasets always end exactly
at the avalanche its ``/checkpoint`` describes; and a full or failing disk fails one plain ``os.write``,
never an HDF5 write. A writer holds an exclusive ``flock`` on ``.RUN.h5.lock`` for its whole life.
"""
from __future__ import annotations

import errno
import fcntl
import json
import math
import os
import re
import stat
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

import h5py
import numpy as np

from .errors import EPError, RunError
from .layout import INDEX, label_file

# /2: units, descriptions, named dimensions, the shared avalanche index, lattice-shaped state
# (epframework/layout.py); /1 files (no labels, flat state) are still read and resumed.
FORMAT = "epframework-run/2"
FORMATS_READ = ("epframework-run/1", FORMAT)

# Test hook (docs/reliability.md): "K:SECONDS" pauses the K-th checkpoint copy of this process halfway
# through writing the temporary file, after creating "<tmp>.paused", so that a test can SIGKILL it there.
PAUSE_ENV = "EPFRAMEWORK_TEST_PAUSE_IN_CHECKPOINT"
_publishes = 0


class WriteError(RunError):
    """Writing the run's files failed (no space, no permission, I/O error). The file at the output
    path, if any, is still the last complete checkpoint."""


class NonFiniteError(RunError):
    """An observable tried to record a NaN or infinite value."""


def work_path(path: Path) -> Path:
    """The name of the in-memory work file of the run at ``path`` (``.RUN.h5.work``; also stale scratch files)."""
    return path.with_name(f".{path.name}.work")


def tmp_path(path: Path) -> Path:
    """The temporary file a checkpoint is written to before it replaces the run at ``path`` (``.RUN.h5.tmp``)."""
    return path.with_name(f".{path.name}.tmp")


def lock_path(path: Path) -> Path:
    """The lock sidecar file of the run at ``path`` (``.RUN.h5.lock``)."""
    return path.with_name(f".{path.name}.lock")


def create_exclusive(p: Path) -> int:
    """Create the new file ``p`` for writing and return its descriptor; whatever is at ``p`` (a stale
    scratch file, or a planted symlink, which is removed, never followed) is unlinked first."""
    _unlink_quiet(p)
    return os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0),
                   0o666)


class RunLock:
    """An exclusive ``flock`` on the sidecar file ``.RUN.h5.lock`` (holding the owner's pid), held for a
    writer's whole life: a second writer of the same run is refused at once, naming the holder."""

    def __init__(self, path: Path):
        self.run = path
        self.path = lock_path(path)
        self.fd: int | None = None

    def holder(self) -> str:
        """The lock holder as written in the lock file (``pid 1234``, or ``pid unknown``)."""
        try:
            with open(self.path, "rb") as f:
                pid = f.read(32).decode("ascii", "replace").strip()
        except OSError:
            pid = ""
        return f"pid {pid}" if pid.isdigit() else "pid unknown"

    def acquire(self) -> None:
        """Take the lock without waiting and write our pid into it; a held lock raises RunError naming its holder."""
        flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
        for _ in range(100):
            try:
                fd = os.open(self.path, flags, 0o644)
            except OSError as e:
                if e.errno == errno.ELOOP:
                    _unlink_quiet(self.path)  # a planted symlink: removed, never followed
                    continue
                raise RunError(f"{self.run}: cannot create the lock file {self.path.name}: {describe_oserror(e)}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as e:
                os.close(fd)
                if e.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise RunError(f"{self.run}: another process ({self.holder()}) is writing this run; "
                                   "refusing a second writer") from None
                raise RunError(f"{self.run}: cannot lock {self.path.name}: {describe_oserror(e)}") from None
            try:  # the file may have been unlinked by its previous holder between our open and flock
                same = os.stat(self.path, follow_symlinks=False).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                continue
            try:
                os.ftruncate(fd, 0)
                os.write(fd, f"{os.getpid()}\n".encode())
            except OSError:  # a full disk: the lock holds all the same, its holder is then "pid unknown"
                pass
            self.fd = fd
            return
        raise RunError(f"{self.run}: cannot lock {self.path.name} (it keeps changing)")  # pragma: no cover

    def release(self) -> None:
        """Remove the lock file and release the lock (a no-op when it is not held)."""
        fd, self.fd = self.fd, None
        if fd is not None:
            _unlink_quiet(self.path)  # while still holding it: a waiting writer then retries on a new file
            os.close(fd)


def describe_oserror(e: BaseException) -> str:
    """A one-line reason for an I/O failure (``no space left on device (ENOSPC)``)."""
    code = getattr(e, "errno", None)
    if code == errno.ENOSPC:
        return "no space left on device (ENOSPC)"
    if code == errno.EDQUOT:
        return "disk quota exceeded (EDQUOT)"
    if code in (errno.EACCES, errno.EPERM):
        return "permission denied"
    if code == errno.EROFS:
        return "read-only file system"
    if code == errno.ENOENT:
        return "no such file or directory"
    if code is not None and code in errno.errorcode:
        return f"{os.strerror(code).lower()} ({errno.errorcode[code]})"
    return " ".join(str(e).split()) or type(e).__name__


def _unlink_quiet(p: Path) -> None:
    try:
        p.unlink()
    except OSError:
        pass


def _fsync_dir(d: Path) -> None:
    try:
        fd = os.open(d, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - some file systems refuse fsync on directories
        pass
    finally:
        os.close(fd)


def _pause_hook(dst: Path) -> float:
    spec = os.environ.get(PAUSE_ENV)
    if not spec:
        return 0.0
    k, _, secs = spec.partition(":")
    return float(secs or 30) if int(k) == _publishes else 0.0


def _write_all(fd: int, data: bytes | memoryview) -> None:
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


def write_file(dst: Path, data: bytes, chunk: int = 1 << 22) -> None:
    """Write ``data`` to the new file ``dst`` (created exclusively, symlinks not followed) and fsync it.
    The only function that writes a run's bytes to disk; fault-injection tests monkeypatch it."""
    pause = _pause_hook(dst)
    fd = create_exclusive(dst)
    try:
        view = memoryview(data)
        half = len(view) // 2 if pause else -1
        done = 0
        while done < len(view):
            n = chunk if half < 0 or done >= half else min(chunk, half - done)
            _write_all(fd, view[done:done + n])
            done += n
            if pause and done >= half:
                Path(f"{dst}.paused").write_text(f"{os.getpid()} {len(view)}")
                time.sleep(pause)
                pause = 0.0
        os.fsync(fd)
    finally:
        os.close(fd)


class Recorder:
    """An observable's handle on its HDF5 group. Per-event values are buffered and appended to
    resizable datasets on :meth:`flush`; :meth:`write` replaces a whole array.

    Float values must be finite: a NaN or an infinity raises :class:`NonFiniteError` (the run stops
    and nothing of that avalanche is written). Do not keep ``rec.group`` (or any h5py object): the
    run file may be reopened (resume, a later version of the writer); use ``rec.group`` when needed.
    """

    def __init__(self, writer: RunWriter, gpath: str):
        self.writer = writer
        self.gpath = gpath
        self._buf: dict[str, list] = {}
        self._dtypes: dict[str, np.dtype] = {}
        self.meta: dict[str, tuple[str, str, tuple[str, ...] | None]] = {}
        self._appended = False

    def describe(self, name: str, units: str, description: str, dims: tuple[str, ...] | None = None) -> None:
        """Declare the ``units`` and ``description`` attributes of dataset ``name`` (and, for a fixed
        array, the names of its dimensions; per-event series get the dimension ``avalanche``)."""
        self.meta[name] = (units, description, tuple(dims) if dims is not None else None)

    def end_event(self, index: int) -> None:
        """Record ``index`` (the avalanche number) in the group's ``avalanche`` series when something
        was appended during this event: the shared index of the per-event series."""
        if self._appended:
            self._appended = False
            buf = self._buf.get(INDEX)
            if buf is None:
                buf = self._buf[INDEX] = []
                self._dtypes[INDEX] = np.dtype(np.int64)
            buf.append(index)

    @property
    def in_event(self) -> bool:
        """Whether something was appended since the last :meth:`end_event` (an event under way)."""
        return self._appended

    def continue_event(self) -> None:
        """Say that the rows appended before a checkpoint belong to the event under way (an avalanche given
        up at a signal and relaxed again on resume): its :meth:`end_event` records the index."""
        self._appended = True

    @property
    def group(self) -> h5py.Group:
        """The HDF5 group of this recorder in the writer's in-memory work file."""
        return self.writer.file[self.gpath]

    def append(self, name: str, value: Any, dtype: Any = np.float64) -> None:
        """Buffer one value of the series ``name`` (its dtype fixed by the first call); a NaN or infinite float raises
        NonFiniteError."""
        buf = self._buf.get(name)
        if buf is None:
            buf = self._buf[name] = []
            self._dtypes[name] = np.dtype(dtype)
        if self._dtypes[name].kind == "f" and not math.isfinite(value):
            raise NonFiniteError(f"non-finite value {float(value)!r} recorded for {self.gpath}/{name} (never written)")
        buf.append(value)
        self._appended = True

    def write(self, name: str, array: Any) -> None:
        """Write (or replace) the whole fixed array ``name``."""
        array = np.asarray(array)
        if array.dtype.kind in "fc" and not np.all(np.isfinite(array)):
            raise NonFiniteError(f"non-finite values recorded for {self.gpath}/{name} (never written)")
        g = self.group
        if name in g and g[name].shape == array.shape and g[name].dtype == array.dtype:
            g[name][...] = array  # in place: no new allocation in the file
            return
        if name in g:
            del g[name]
        g.create_dataset(name, data=array)

    def pending(self) -> int:
        """Values buffered in memory, not yet written."""
        return sum(len(v) for v in self._buf.values())

    def flush(self) -> None:
        """Append the buffered values to the group's resizable datasets."""
        g = None
        for name, values in self._buf.items():
            if not values:
                continue
            g = g if g is not None else self.group
            data = np.asarray(values, dtype=self._dtypes[name])
            if name not in g:
                g.create_dataset(name, data=data, maxshape=(None,), chunks=(min(max(len(data), 1024), 65536),))
            else:
                ds = g[name]
                n = ds.shape[0]
                ds.resize((n + len(data),))
                ds[n:] = data
            values.clear()

    def lengths(self) -> dict[str, int]:
        """Lengths of the group's resizable (per-event) datasets."""
        return {k: int(ds.shape[0]) for k, ds in self.group.items()
                if isinstance(ds, h5py.Dataset) and ds.maxshape == (None,)}

    def truncate(self, lengths: dict[str, int]) -> None:
        """Cut the resizable datasets to ``lengths`` (those not named are removed)."""
        g = self.group
        for k, n in self.lengths().items():
            want = lengths.get(k, 0)
            if want > n:
                raise RunError(f"{self.gpath}/{k}: {n} values in the file, the checkpoint expects {want}")
            if k not in lengths:
                del g[k]
            elif n != want:
                g[k].resize((want,))


class RunWriter:
    """The run's files: the output ``path`` (only ever replaced atomically) and the in-memory work file.

    The work file is an HDF5 file held in memory (h5py's ``core`` driver without backing store): the
    run appends to it and nothing reaches the disk between checkpoints, so a full or failing disk can
    only fail :func:`write_file` — a plain ``OSError`` — never an HDF5 write half done (which h5py
    reports from deallocators by the thousand, and which could crash the interpreter).

    New run: :meth:`check_new` (before any computation; takes the lock), :meth:`create`, :meth:`recorder`
    per observable, then :meth:`checkpoint` (repeatedly) and :meth:`finish`; :meth:`abort` on failure.
    Resume: :meth:`lock` and :meth:`open_existing` instead. The lock (:class:`RunLock`) is released by
    the final checkpoint or :meth:`abort`.
    """

    BLOCK = 1 << 20  # growth step of the in-memory file

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.work = work_path(self.path)  # the name of the in-memory file (and of stale scratch files)
        self.tmp = tmp_path(self.path)
        self.file: Any = None  # the in-memory h5py.File while the run writes; None once closed
        self.recorders: list[Recorder] = []
        self._names: set[str] = set()
        self.published_avalanches: int | None = None  # avalanche count of the checkpoint at self.path
        self.replacing = False  # --force over an existing file: it stays until the first real checkpoint
        self._lock = RunLock(self.path)
        self.lattice_shape: tuple[int, ...] | None = None  # for the dimensions of /checkpoint/state
        self.state_meta: dict[str, tuple[str, str]] = {}  # units, description of state arrays

    # ------------------------------------------------------------------ opening
    def lock(self) -> None:
        """Take the run's lock (refused at once, naming the holder, if another writer has it)."""
        if self._lock.fd is None:
            self._lock.acquire()

    def unlock(self) -> None:
        """Release the run's lock."""
        self._lock.release()

    def check_new(self, force: bool = False) -> None:
        """Fail early (before the run is built) when the output cannot or must not be written; take the lock."""
        p = self.path
        if p.is_dir():
            raise RunError(f"{p}: is a directory")
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
        except (FileExistsError, NotADirectoryError):
            raise RunError(f"{p}: cannot create the output directory {p.parent}: a file is in the way") from None
        except OSError as e:
            raise RunError(f"{p}: cannot create the output directory {p.parent}: {describe_oserror(e)}") from None
        if not os.access(p.parent, os.W_OK | os.X_OK):
            try:
                ro = bool(os.statvfs(p.parent).f_flag & os.ST_RDONLY)
            except (OSError, AttributeError):
                ro = False
            raise RunError(f"{p}: cannot write in {p.parent}: {'read-only file system' if ro else 'permission denied'}")
        self.lock()
        try:
            if p.exists() and not force:
                raise RunError(f"{p}: exists; pass --force to overwrite it (or --resume {p} to continue it)")
            self.replacing = p.exists()
        except BaseException:
            self.unlock()
            raise

    def _io(self, what: str, e: BaseException) -> WriteError:
        if self.published_avalanches is not None:
            where = (f"{self.path} still holds the checkpoint at avalanche {self.published_avalanches}: "
                     f"resume with `ep run --resume {self.path}` once this is fixed")
        elif self.replacing:
            where = f"{self.path} still holds the previous run, untouched"
        else:
            where = f"nothing was written to {self.path}"
        return WriteError(f"{self.path}: {what} failed: {describe_oserror(e)}; {where}")

    def _memory_file(self, image: bytes | None) -> h5py.File:
        name = f"{self.work}.{os.getpid()}.{id(self)}".encode()
        fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
        fapl.set_fapl_core(block_size=self.BLOCK, backing_store=False)
        if image is None:
            fid = h5py.h5f.create(name, h5py.h5f.ACC_TRUNC, fapl=fapl)
        else:
            fapl.set_file_image(image)
            fid = h5py.h5f.open(name, h5py.h5f.ACC_RDWR, fapl=fapl)
        return h5py.File(fid)

    def create(self, scene_json: str, versions: dict[str, Any], seed: int) -> None:
        """Start a new in-memory run file holding the scene, versions, seed and creation time, with an empty
        ``observables`` group."""
        _unlink_quiet(self.tmp)
        _unlink_quiet(self.work)  # a stale scratch file of an older version
        f = self.file = self._memory_file(None)
        f.attrs["format"] = FORMAT
        f.attrs["scene"] = scene_json
        f.attrs["versions"] = json.dumps(versions)
        f.attrs["seed"] = int(seed)
        f.attrs["created"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        f.attrs["complete"] = False
        f.attrs["sessions"] = json.dumps([{"started": f.attrs["created"], "from_avalanche": 0}])
        f.create_group("observables")

    def open_existing(self) -> None:
        """Resume: load the run at ``path`` into the in-memory work file (stale scratch files are ignored)."""
        self.lock()
        with read_run_checked(self.path) as f:
            if "checkpoint" not in f:
                raise RunError(f"{self.path}: has no checkpoint to resume from")
            try:
                self.published_avalanches = int(f["checkpoint"].attrs["avalanches"])
            except (KeyError, TypeError, ValueError):
                raise RunError(f"{self.path}: malformed checkpoint (no avalanche count)") from None
        _unlink_quiet(self.tmp)
        _unlink_quiet(self.work)
        try:
            image = self.path.read_bytes()
        except OSError as e:
            raise RunError(f"{self.path}: cannot read: {describe_oserror(e)}") from None
        try:
            self.file = self._memory_file(image)
        except (OSError, RuntimeError, ValueError) as e:
            raise RunError(f"{self.path}: not a readable HDF5 run file: {_hdf5_reason(e)}") from None
        s = json.loads(self.file.attrs.get("sessions", "[]"))
        s.append({"started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "from_avalanche": self.published_avalanches})
        self.file.attrs["sessions"] = json.dumps(s)

    def recorder(self, name: str, plugin: str, config_json: str) -> Recorder:
        """A new recorder for the observable group ``name`` (with its plugin and config as attributes); two observables
        may not share a group."""
        if name in self._names:
            raise RunError(f"observables: two observables write to the group {name!r}")
        self._names.add(name)
        g = self.file["observables"].require_group(name)
        g.attrs["plugin"] = plugin
        g.attrs["config"] = config_json
        rec = Recorder(self, g.name)
        self.recorders.append(rec)
        return rec

    def numerics(self) -> Recorder:
        """The recorder of the ``/numerics`` group (drift records, engine statistics); part of every
        checkpoint like the observables' recorders."""
        rec = next((r for r in self.recorders if r.gpath == "/numerics"), None)
        if rec is None:
            self.file.require_group("numerics")
            rec = Recorder(self, "/numerics")
            self.recorders.append(rec)
        return rec

    # ------------------------------------------------------------------ writing
    def flush(self) -> None:
        """Write every recorder's buffered values to the work file (an I/O failure raises RunError)."""
        try:
            for rec in self.recorders:
                rec.flush()
        except (OSError, RuntimeError, MemoryError) as e:
            raise self._io("writing the work file", e) from None

    def set_timing(self, **values: Any) -> None:
        """Store the given keyword values as attributes of the run's ``timing`` group."""
        g = self.file.require_group("timing")
        for k, v in values.items():
            g.attrs[k] = v

    def checkpoint(self, write_state, avalanches: int, final: bool = False, timing: dict | None = None,
                   publish: bool = True) -> None:
        """Flush, write the state (``write_state(group, lengths)``), then publish the work file at ``path``
        (unless ``publish`` is False: the state is then only in the work file)."""
        global _publishes
        self.flush()
        try:
            lengths = {rec.gpath: rec.lengths() for rec in self.recorders}
            # labels first: the checkpoint's checksum (written by write_state) covers every dataset,
            # dimension scales included; the state group is labelled from the previous checkpoint on
            label_file(self.file, self.recorders, self.lattice_shape, self.state_meta)
            g = self.file.require_group("checkpoint")
            write_state(g, lengths)
            if timing:
                self.set_timing(**timing)
            if final:
                self.file.attrs["complete"] = True
            if not publish:
                return
            self.file.flush()
            image = self.file.id.get_file_image()
        except (OSError, RuntimeError, MemoryError) as e:
            raise self._io("writing the checkpoint into the work file", e) from None
        _publishes += 1
        try:
            write_file(self.tmp, image)
            os.replace(self.tmp, self.path)
            _fsync_dir(self.path.parent)
        except OSError as e:
            _unlink_quiet(self.tmp)
            raise self._io("writing the checkpoint" if not final else "writing the final file", e) from None
        del image
        self.published_avalanches = int(avalanches)
        self.replacing = False
        if final:
            f, self.file = self.file, None
            f.close()
            self.unlock()

    def abort(self) -> None:
        """Stop writing: drop the work file, remove scratch, release the lock; ``path`` keeps the last checkpoint."""
        f, self.file = self.file, None
        if f is not None:
            try:
                f.close()  # in memory: nothing to flush to a disk
            except Exception:  # must not mask the error that stopped the run
                pass
        _unlink_quiet(self.tmp)
        self.unlock()


def read_run(path: str | Path) -> h5py.File:
    """Open a run file for reading (a regular file with the run format attribute), or one ``RunError``."""
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise RunError(f"{path}: no such file") from None
    except OSError as e:
        raise RunError(f"{path}: cannot read: {describe_oserror(e)}") from None
    if not stat.S_ISREG(st.st_mode):
        raise RunError(f"{path}: not a regular file")
    try:
        f = h5py.File(path, "r")
    except Exception as e:  # OSError for most damage; h5py raises others for crafted superblocks
        raise RunError(f"{path}: not a readable HDF5 run file: {_hdf5_reason(e)}") from None
    try:
        fmt = f.attrs.get("format")
    except Exception:
        fmt = None
    if fmt not in FORMATS_READ:
        f.close()
        raise RunError(f"{path}: not an epframework run file (format attribute missing)")
    return f


def _hdf5_reason(e: BaseException) -> str:
    """HDF5's reason for refusing to open a file, in words (not the library's raw text when it is known)."""
    text = " ".join(str(e).split())
    if "file signature not found" in text:
        return "not an HDF5 file"
    if "truncated file" in text:
        return "truncated (a torn or incomplete copy)"
    if getattr(e, "errno", None) is not None:
        return describe_oserror(e)
    inner = re.search(r"\((.*)\)\s*$", text)
    return inner.group(1) if inner else text


@contextmanager
def read_run_checked(path: str | Path) -> Iterator[h5py.File]:
    """``with read_run_checked(p) as f:`` — :func:`read_run`, and any error while the body reads the file
    (a missing dataset or attribute, a wrong type, unreadable data) becomes one ``RunError`` naming it."""
    f = read_run(path)
    try:
        yield f
    except EPError:
        raise
    except Exception as e:
        raise RunError(f"{path}: malformed run file ({type(e).__name__}: {' '.join(str(e).split())})") from None
    finally:
        try:
            f.close()
        except Exception:
            pass
