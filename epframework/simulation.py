"""One run of one scene."""
from __future__ import annotations

import json
import logging
import math
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from . import __version__
from .errors import AvalancheStopped, EPError, Interrupted, RunError, SceneError
from .interfaces import kernel_kappa
from .registry import Registry, get_registry
from .state import Context, State, Streams

log = logging.getLogger("epframework")


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (``MemAvailable`` of /proc/meminfo, else the free
    physical pages), or None where the system does not say."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, OSError, ValueError):
        return None


def check_memory(scene: Any, n_sites: int, kernel: Any, rule: Any) -> None:
    """Refuse, before anything is allocated, a lattice whose state would not fit in the memory available
    (12000² used 3.5 GB before it failed); the estimate is the plugins' ``bytes_per_site``."""
    per = int(getattr(kernel, "bytes_per_site", 0)) + int(getattr(rule, "bytes_per_site", 0))
    avail = available_memory()
    if per <= 0 or avail is None:
        return
    need = per * n_sites
    if need > avail:
        raise SceneError(f"lattice.shape: {list(scene.lattice.shape)} ({n_sites} sites) needs about "
                         f"{need / 2**30:.3g} GiB ({per} bytes per site for kernel.{scene.kernel.name} and "
                         f"rule.{scene.rule.name}), more than the {avail / 2**30:.3g} GiB available")


class Simulation:
    """Builds the plugins a scene names, and runs them in a fixed order.

    Build (once; before the output file is touched, so a refused kernel writes nothing)::

        op = kernel.operator(ctx)          # e.g. G_q → real-space kernel; FFT plans only on first use
        rule.setup(ctx, op)                # allocates the rule's state arrays
        driver.setup(ctx, rule, op)
        obs.start(ctx, recorder)           # for every observable, in scene order

    Run::

        while not driver.finished(state):
            load = driver.load(state, rule)              # e.g. add x_min, trigger the weakest site
            obs.after_load(state, load)                  # observables see the loaded state
            event = rule.relax(state, op, load)          # the avalanche, to its end
            counters: avalanches += 1, steps += event.steps, measured += load.steady
            every numerics.recompute_every avalanches: rule.resync(state, op)   # exact Σ, drift recorded
            obs.after_avalanche(state, load, event)      # observables see the stable state
            every output.flush_every events: recorders flush to the work file
            on SIGINT/SIGTERM: checkpoint, raise Interrupted
            every output.checkpoint_every_avalanches events or checkpoint_every_s seconds: checkpoint
        rule.resync(state, op, apply=False)               # drift since the last recomputation, recorded
        obs.finish(state); numerics written; final checkpoint; the work file becomes the output file

    A checkpoint (also written once before the first avalanche) stores the state arrays, counters,
    random streams and observables' ``state_dict`` and publishes the run file atomically (see
    :mod:`epframework.storage`). Guards: a non-finite load amount, avalanche size, recorded value or
    (at checkpoints) state array stops the run with the avalanche number; nothing of it is written.
    A resumed run (``resume=True``) is built the same way, then ``checkpoint.restore`` puts the state back
    after ``obs.start`` and the loop continues: the results are bit-identical to an uninterrupted run.

    Observables with ``steady_only = True`` (the default) are called only for measured events.
    """

    def __init__(self, scene: Any, registry: Registry | None = None):
        self.registry = registry or get_registry()
        self.scene = scene
        self.state = State()
        self.streams = Streams(scene.seed)
        self.kernel = self.registry.build("kernel", scene.kernel)
        self.rule = self.registry.build("rule", scene.rule)
        self.driver = self.registry.build("driver", scene.driver)
        self.observables = [self.registry.build("observable", c) for c in scene.observables]
        self.ctx = Context(
            shape=tuple(scene.lattice.shape),
            dtype=np.dtype(scene.numerics.dtype),
            numerics=scene.numerics,
            streams=self.streams,
            state=self.state,
            scene=scene,
            lattice=scene.lattice,
        )
        self.op = None
        self.wall_s = 0.0  # run time of this session
        self.wall_before = 0.0  # run time of earlier sessions (resumed runs)
        self.writer: Any = None  # the RunWriter while the run writes
        self._stop_signal: int | None = None
        self.drift_max = 0.0  # largest stress drift found by the exact recomputations
        self.extending = False  # a resume that raises driver.avalanches (resume_run(extend_to=...))
        self.resync_s = 0.0
        self.avalanche_started: float | None = None  # monotonic time the running avalanche began
        #: (events or steps, active sites, which of the two) of the running avalanche or segment at the
        #: scheme's last pause (exact scheme; Euler in a long time-driven segment), or None
        self.avalanche_progress: tuple[int, int, str] | None = None
        #: the load of an avalanche given up at a stop request (its state put back to before it): the
        #: checkpoint keeps it and a resumed run relaxes it first, without loading again
        self.pending_load: Any = None
        self.ctx.watch = self._watch_avalanche
        self.fixed_fft_threshold: int | None = None  # a resumed run's stored value (set before build)
        self.stats_before: dict[str, float] = {}  # engine statistics of earlier sessions (resumed runs)

    # ------------------------------------------------------------------ what checkpoints and sweeps use
    def labelled_observables(self) -> list[tuple[str, Any]]:
        """``(label, observable)`` of every observable, in scene order: the label names its group
        ``/observables/<label>`` and its part of a checkpoint."""
        from .config import observable_label

        return [(observable_label(c), o) for c, o in zip(self.scene.observables, self.observables, strict=True)]

    def _watch_avalanche(self, events: int, active: int, what: str = "events") -> bool:
        """Called by a scheme that pauses inside a long avalanche or segment: note its progress (``events``
        counted as ``what``: events, or steps of a time-stepped segment; for the heartbeat) and say whether
        the run is being stopped (the scheme then gives the avalanche up)."""
        self.avalanche_progress = (events, active, what)
        return self._stop_signal is not None

    def phase(self) -> str:
        """The driver's :meth:`~epframework.interfaces.Driver.phase`, for progress lines; a driver whose text fails
        gives ``phase unknown (ErrorType)`` instead (a progress line must not stop the run)."""
        try:
            return str(self.driver.phase(self.state))
        except Exception as e:  # noqa: BLE001 - a plugin's text, read for display only
            return f"phase unknown ({type(e).__name__})"

    def request_stop(self, signum: int) -> None:
        """Ask the run to stop after the running avalanche, with a checkpoint (as SIGINT/SIGTERM do);
        it then raises :class:`~epframework.errors.Interrupted` with ``signum``. Safe from another thread."""
        if self._stop_signal is None:
            self._stop_signal = int(signum)

    # ------------------------------------------------------------------ metadata
    def versions(self) -> dict[str, Any]:
        """The versions the run depends on (libraries, FFT backend, every plugin used), stored in the run file."""
        used = [("kernel", self.scene.kernel.name), ("rule", self.scene.rule.name), ("driver", self.scene.driver.name)]
        used += [("observable", c.name) for c in self.scene.observables]
        plugins = {}
        for fam, name in used:
            info = self.registry.info(fam, name)
            plugins[f"{fam}.{name}"] = {"distribution": info.distribution, "version": info.version,
                                         "class": f"{info.cls.__module__}.{info.cls.__qualname__}"}
        from importlib.metadata import PackageNotFoundError, version

        def dist(name: str) -> str | None:
            try:
                return version(name)
            except PackageNotFoundError:
                return None

        libs = {k: dist(k) for k in ("numpy", "scipy", "numba", "pyfftw", "h5py", "pydantic")}
        return {"epframework": __version__, "python": sys.version.split()[0], **libs,
                "fft_backend": getattr(self.op, "backend", None), "plugins": plugins}

    # ------------------------------------------------------------------ build
    def build(self) -> None:
        """Build the operator, the rule's state and the driver (before any file is written)."""
        ctx = self.ctx
        sc = self.scene
        check_memory(sc, ctx.n_sites, self.kernel, self.rule)
        self.op = _built(f"kernel.{sc.kernel.name}", self.kernel.operator, ctx)
        ctx.op = self.op
        ctx.rule = self.rule
        ctx.fft_threshold = self.resolve_fft_threshold()
        ctx.driver = self.driver
        if ctx.numerics.scheme == "auto":  # the scheme used is the same on resume: same scene, same rule
            scheme = _built(f"rule.{sc.rule.name}", self.rule.auto_scheme, ctx)
            ctx.numerics = ctx.numerics.model_copy(update={"scheme": scheme})
        _built(f"rule.{sc.rule.name}", self.rule.setup, ctx, self.op)
        missing = [c for c in getattr(self.rule, "counters", ()) if c not in self.state.counters]
        if missing:
            raise RunError(f"rule.{sc.rule.name}: declares the counters {missing} but its setup did not add them")
        _built(f"driver.{sc.driver.name}", self.driver.setup, ctx, self.rule, self.op)
        from .state import check_provided  # declared state: each part added what it declares

        check_provided(self.state, [(f"kernel.{sc.kernel.name}", self.kernel), (f"rule.{sc.rule.name}", self.rule),
                                    (f"driver.{sc.driver.name}", self.driver)])

    def resolve_fft_threshold(self) -> int | None:
        """``numerics.fft_threshold`` as the number of active sites above which a step propagates by FFT,
        resolved once per run (``auto``: the operator's cost model; ``measured``: timed now) and stored
        with the run, so a resumed run uses the same value (``fixed_fft_threshold``). None: the
        operator has no FFT path (walker systems)."""
        if self.fixed_fft_threshold is not None:
            return int(self.fixed_fft_threshold)
        thr = self.scene.numerics.fft_threshold
        if isinstance(thr, int):
            return thr
        how = getattr(self.op, "auto_fft_threshold" if thr == "auto" else "measured_fft_threshold", None)
        return int(how()) if how is not None else None

    def preflight(self) -> None:
        """Refuse, before any file is written, a scene whose kernel makes the run unable to finish:
        forward-Euler steps beyond the stable range (``dt·max|G_q| ≥ 2``, for rules that declare
        ``euler_dt``, under ``numerics.scheme: euler``), or a stress-conserving kernel (``G_{q=0} = 0``) without an explicit
        ``numerics.max_steps`` budget (its avalanches need not end; not for time-driven drivers,
        ``Driver.timed``, whose segments end on their own)."""
        gq = getattr(self.op, "gq", None)
        if gq is None:
            return
        num, kname = self.ctx.numerics, f"kernel.{self.scene.kernel.name}"
        gmax = float(np.max(np.abs(gq)))
        if getattr(self.rule, "euler_dt", False) and num.scheme == "euler" and num.dt * gmax >= 2.0:
            raise RunError(f"numerics.dt: {num.dt} is beyond the forward-Euler stable range of {kname}: "
                           f"dt·max|G_q| = {num.dt * gmax:.4g} ≥ 2 (use dt < {2.0 / gmax:.4g})")
        if kernel_kappa(self.op) == 0.0 and "max_steps" not in num.model_fields_set and not self.driver.timed:
            raise RunError(f"{kname}: G_(q=0) = 0 conserves the stress (κ = 0), so an avalanche need not end; "
                           f"set numerics.max_steps explicitly (a step budget per avalanche) or use κ > 0")

    def engine_stats(self) -> dict[str, float]:
        """The rule's engine statistics (``stats()``) plus the operator's ``fft_calls``, summed over all
        sessions of the run (a resumed run adds its own to the stored ones)."""
        now = {k: v for k, v in self.rule.stats().items() if k != "fft_threshold"}
        now["fft_calls"] = int(getattr(self.op, "fft_calls", 0))
        out = dict(self.stats_before)
        for k, v in now.items():
            out[k] = out.get(k, 0) + v
        return out

    # ------------------------------------------------------------------ run
    def elapsed(self) -> float:
        """Run time of all sessions so far (seconds)."""
        t0 = getattr(self, "_t0", None)
        return self.wall_before + (time.perf_counter() - t0 if t0 is not None else 0.0)

    def run(self, output: str | None = None, force: bool = False, progress: Callable | None = None, *,
            resume: bool = False, checkpoint_every_s: float | None = None,
            checkpoint_every_avalanches: int | None = None, handle_signals: bool = True,
            heartbeat: Callable[[Simulation, int, float], None] | None = None) -> str:
        """Run to the end; write the HDF5 file; return its path.

        ``heartbeat(sim, avalanche, seconds)`` is called from a watcher thread every
        ``output.progress_every_s`` seconds while one avalanche goes on that long (a runaway avalanche
        is reported while it runs; compiled code must release the GIL or return now and then for the
        thread to get its turn).

        ``resume=True`` continues the run stored at ``output`` (see :func:`resume_run`). The checkpoint
        intervals default to the scene's ``output.checkpoint_every_s`` / ``output.checkpoint_every_avalanches``
        (0 turns one off). With ``handle_signals`` (main thread only) SIGINT/SIGTERM end the current
        avalanche, write a checkpoint and raise :class:`~epframework.errors.Interrupted`.
        """
        from .storage import RunWriter

        if output is not None:
            out = os.fspath(output)
            if out == "" or "\x00" in out:
                raise SceneError(f"output: {'an empty path' if out == '' else 'a path with a NUL byte'} "
                                 f"(give a run file such as runs/name.h5)")
        path = Path(output or self.scene.output.path)
        oc = self.scene.output
        self.every_s = oc.checkpoint_every_s if checkpoint_every_s is None else float(checkpoint_every_s)
        self.every_aval = oc.checkpoint_every_avalanches if checkpoint_every_avalanches is None \
            else int(checkpoint_every_avalanches)
        writer = self.writer = RunWriter(path)
        writer.lattice_shape = tuple(self.scene.lattice.shape)
        writer.state_meta = self.state.meta
        try:
            if resume:
                writer.lock()
            else:
                from .config import check_round_trip

                check_round_trip(self.scene, self.registry)  # a resume rebuilds the run from the stored scene
                writer.check_new(force)  # before any computation; takes the lock
            self._t0 = time.perf_counter()
            with _StopOnSignal(self, handle_signals), _Watch(self, heartbeat):
                self._run(writer, resume, progress)
        except BaseException:
            writer.abort()  # the output path keeps its last complete checkpoint; the lock is released
            raise
        return str(path)

    def _run(self, writer, resume: bool, progress) -> None:
        from . import checkpoint

        if resume:  # the value the run was started with (a measured threshold is not measured again)
            self.fixed_fft_threshold = checkpoint.stored_fft_threshold(writer.path)
            self._keep_fft_backend(writer.path)
        self.build()  # a refused kernel (positive Fourier mode...) stops here: nothing is written
        self.preflight()
        try:
            if resume:
                try:
                    self._reopen(writer)
                except EPError:
                    raise
                except Exception as e:  # a crafted or damaged file: missing groups, wrong types...
                    raise RunError(f"{writer.path}: malformed run file ({type(e).__name__}: "
                                   f"{' '.join(str(e).split())})") from None
            else:
                writer.create(self.scene.to_json(), self.versions(), self.scene.seed)
                self._start_observables(writer)
                # with --force over an old file the first checkpoint published is the first after an
                # avalanche: a new run that fails at once leaves the old file untouched
                self._checkpoint("start", publish=not writer.replacing)
            self._loop(writer, progress)
            self.rule.settle(self.state)  # the final state exact, whatever the scheme kept pending
            self._resync(apply=False)
            for obs in self.observables:
                obs.finish(self.state)
            self._write_numerics()
            self._checkpoint("final", final=True)
        except BaseException:
            writer.abort()  # the output path keeps its last complete checkpoint
            raise
        finally:
            self.wall_s = self.elapsed() - self.wall_before

    def _keep_fft_backend(self, path: Path) -> None:
        """A resumed run whose scene leaves ``numerics.fft_backend`` to ``auto`` keeps the backend it was started
        with (stored in its versions): what ``auto`` picks for a size may change between versions, and the two
        backends' FFT steps differ at round-off. A stored pyfftw that is not installed any more falls back to
        ``auto`` (the resume then warns that results may not be bit-identical, as for any version change)."""
        import importlib.util

        from .storage import read_run_checked

        if self.ctx.numerics.fft_backend != "auto":
            return
        with read_run_checked(path) as f:
            try:
                stored = json.loads(f.attrs.get("versions", "{}")).get("fft_backend")
            except (ValueError, TypeError, AttributeError):  # malformed versions: the resume warns of them
                stored = None
        if stored == "scipy" or (stored == "pyfftw" and importlib.util.find_spec("pyfftw") is not None):
            self.ctx.numerics = self.ctx.numerics.model_copy(update={"fft_backend": stored})

    def _start_observables(self, writer) -> None:
        from .config import observable_json

        self._numerics = writer.numerics()
        # the scheme run (auto resolved), from the first checkpoint on: ep show of an interrupted run says it too
        self._numerics.group.attrs["scheme"] = self.ctx.numerics.scheme
        for i, ((label, obs), cfg) in enumerate(zip(self.labelled_observables(), self.scene.observables, strict=True)):
            _built(f"observables[{i}].{cfg.name}", obs.start, self.ctx,
                   writer.recorder(label, cfg.name, observable_json(cfg)))

    def _reopen(self, writer) -> None:
        """Resume: load the run file, start the observables on it and put the checkpoint back."""
        from . import checkpoint

        writer.open_existing()
        self._start_observables(writer)
        lengths = checkpoint.restore(self, writer.file["checkpoint"])  # verified against the stored scene
        if self.extending:  # the longer scene from the next checkpoint on (its checksum covers the scene)
            f = writer.file
            f.attrs["scene"] = self.scene.to_json()
            f.attrs["complete"] = False
            sessions = json.loads(f.attrs.get("sessions", "[]"))
            if sessions:
                sessions[-1]["extended_to"] = int(self.scene.driver.avalanches)
                f.attrs["sessions"] = json.dumps(sessions)
        self._t0 = time.perf_counter()
        for rec in writer.recorders:
            rec.truncate(lengths.get(rec.gpath, {}))
        g = self._numerics.group
        if "resync_drift" in g and g["resync_drift"].shape[0]:
            self.drift_max = float(np.max(g["resync_drift"][()]))

    def _timing(self) -> dict[str, Any]:
        c = self.state.counters
        return dict(wall_s=self.elapsed(), steps=int(c["steps"]), avalanches=int(c["avalanches"]),
                    measured=int(c["measured"]), strain=float(c["strain"]))

    def _checkpoint(self, reason: str, final: bool = False, publish: bool = True) -> None:
        from . import checkpoint

        c = self.state.counters
        try:
            checkpoint.check_finite(self.state)
        except RunError as e:
            raise RunError(f"avalanche {int(c['avalanches'])}: {e}{self._kept()}") from None
        self.writer.checkpoint(checkpoint.writer_for(self, reason), int(c["avalanches"]), final=final,
                               timing=self._timing(), publish=publish)
        self._last_ckpt_t = time.monotonic()
        self._last_ckpt_aval = int(c["avalanches"])

    def _kept(self) -> str:
        w = self.writer
        if w is None or w.published_avalanches is None:
            return "; nothing was written"
        return f"; nothing after avalanche {w.published_avalanches} was written ({w.path} holds that checkpoint)"

    def _resync(self, apply: bool = True) -> None:
        t0 = time.perf_counter()
        drift = self.rule.resync(self.state, self.op, apply=apply)
        self.resync_s += time.perf_counter() - t0
        if drift is None:
            return
        if not np.isfinite(drift):
            raise RunError(f"avalanche {int(self.state.counters['avalanches'])}: non-finite stress (drift {drift})")
        self.drift_max = max(self.drift_max, drift)
        self._numerics.append("resync_avalanche", int(self.state.counters["avalanches"]), np.int64)
        self._numerics.append("resync_drift", drift)

    def _write_numerics(self) -> None:
        g = self._numerics.group
        num = self.ctx.numerics  # the scheme auto resolved to
        g.attrs["dtype"] = num.dtype
        g.attrs["scheme"] = num.scheme
        if num.scheme in ("exact", "local"):
            g.attrs["dt"] = f"ignored ({num.scheme} scheme)"
        g.attrs["recompute_every"] = num.recompute_every
        g.attrs["drift_max"] = self.drift_max
        g.attrs["resync_s"] = self.resync_s
        if self.ctx.fft_threshold is not None:
            g.attrs["fft_threshold"] = int(self.ctx.fft_threshold)
        for k, v in self.engine_stats().items():
            g.attrs[k] = v

    def _loop(self, writer, progress) -> None:
        st, rule, op, driver = self.state, self.rule, self.op, self.driver
        obs_all = self.observables
        obs_always = [o for o in obs_all if not o.steady_only]
        # who reads the state arrays itself: the rule is settled first (a scheme may keep work pending)
        settle_load = bool(getattr(driver, "reads_stress", True))
        settles = {id(obs_all): any(getattr(o, "reads_stress", True) for o in obs_all),
                   id(obs_always): any(getattr(o, "reads_stress", True) for o in obs_always)}
        c = st.counters
        flush_every = self.scene.output.flush_every
        every_s, every_aval = self.every_s, self.every_aval
        self._last_ckpt_t = time.monotonic()
        self._last_ckpt_aval = int(c["avalanches"])
        since_flush = 0
        every = self.scene.numerics.recompute_every
        obs_recs = [r for r in writer.recorders if r.gpath.startswith("/observables/")]
        while self.pending_load is not None or not driver.finished(st):
            n = int(c["avalanches"])
            try:
                if self.pending_load is not None:  # given up at a stop request: loaded and noted already
                    load, self.pending_load = self.pending_load, None
                    targets = obs_all if load.steady else obs_always
                else:
                    if settle_load:
                        rule.settle(st)
                    load = driver.load(st, rule)
                    if not math.isfinite(load.amount) or math.isinf(load.x_min):  # x_min NaN: not given
                        raise RunError(f"non-finite stress before loading (x_min = {load.x_min!r})")
                    targets = obs_all if load.steady else obs_always
                    if settles[id(targets)]:
                        rule.settle(st)
                    for o in targets:
                        o.after_load(st, load)
                self.avalanche_started = time.monotonic()
                self.avalanche_progress = None
                try:
                    event = rule.relax(st, op, load)
                except AvalancheStopped:  # a signal inside a long avalanche: the state is back before it
                    self.avalanche_started = None
                    self.pending_load = load
                    break
                self.avalanche_started = None
                if not math.isfinite(event.size):
                    raise RunError(f"non-finite stress (avalanche size {event.size!r})")
                c["avalanches"] += 1
                c["steps"] += event.steps
                if load.steady:
                    c["measured"] += 1
                if every and c["avalanches"] % every == 0:
                    self._resync()  # scheduled by the counter: a resumed run recomputes at the same avalanches
                if settles[id(targets)]:
                    rule.settle(st)
                for o in targets:
                    o.after_avalanche(st, load, event)
                for rec in obs_recs:
                    rec.end_event(n)  # the shared avalanche index of the rows written in this event
            except RunError as e:
                msg = str(e)
                if not msg.startswith("avalanche "):
                    msg = f"avalanche {n}: {msg}"
                raise type(e)(msg + self._kept()) from None
            except ArithmeticError as e:  # a plugin's arithmetic overflowed (a config value it cannot take)
                raise RunError(f"avalanche {n}: arithmetic error in the plugins ({type(e).__name__}: "
                               f"{' '.join(str(e).split())}){self._kept()}") from None
            since_flush += 1
            if since_flush >= flush_every:
                writer.flush()
                since_flush = 0
            if self._stop_signal is not None:
                self._checkpoint("signal")
                raise Interrupted(self._stop_signal, writer.path, int(c["avalanches"]))
            if (every_aval and c["avalanches"] - self._last_ckpt_aval >= every_aval) or \
                    (every_s and time.monotonic() - self._last_ckpt_t >= every_s):
                self._checkpoint("interval")
            if progress is not None:
                progress(self)
        if self.pending_load is not None:  # the avalanche given up: checkpoint with its load, then stop
            self._checkpoint("signal")
            raise Interrupted(self._stop_signal or signal.SIGTERM, writer.path, int(c["avalanches"]))


def _built(where: str, f: Callable, *args: Any) -> Any:
    """Call a plugin's build step; what it raises that is not one of the framework's errors (a config
    value the plugin cannot take: an overflow, an array too large) becomes one ``RunError`` naming it."""
    try:
        return f(*args)
    except EPError:
        raise
    except (ArithmeticError, ValueError, MemoryError, IndexError) as e:
        raise RunError(f"{where}: cannot be built with this configuration ({type(e).__name__}: "
                       f"{' '.join(str(e).split())})") from None


class _Watch:
    """A daemon thread calling ``heartbeat(sim, avalanche, seconds)`` every ``output.progress_every_s``
    seconds while the current avalanche has run at least that long."""

    def __init__(self, sim: Simulation, heartbeat: Callable | None):
        self.sim, self.heartbeat = sim, heartbeat
        self.every = float(sim.scene.output.progress_every_s)
        self.done = threading.Event()
        self.thread: threading.Thread | None = None

    def _watch(self) -> None:
        assert self.heartbeat is not None  # the thread is started only with a heartbeat
        while not self.done.wait(self.every):
            t0 = self.sim.avalanche_started
            if t0 is None:
                continue
            running = time.monotonic() - t0
            if running >= self.every:
                try:
                    self.heartbeat(self.sim, int(self.sim.state.counters["avalanches"]), running)
                except Exception:  # a failing progress display must not stop the run  # pragma: no cover
                    log.exception("heartbeat failed")

    def __enter__(self):
        self.sim.avalanche_started = None
        if self.heartbeat is not None:
            self.thread = threading.Thread(target=self._watch, name="ep-heartbeat", daemon=True)
            self.thread.start()
        return self

    def __exit__(self, *exc):
        self.done.set()
        if self.thread is not None:
            self.thread.join()
        return False


class _StopOnSignal:
    """SIGINT/SIGTERM set ``sim._stop_signal``; the loop checkpoints at the end of the avalanche.
    A second signal raises KeyboardInterrupt at once (the last checkpoint stays valid)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, sim: Simulation, enabled: bool):
        self.sim = sim
        self.enabled = enabled and threading.current_thread() is threading.main_thread()
        self.old: dict[int, Any] = {}

    def _handler(self, signum, frame):
        if self.sim._stop_signal is not None:
            raise KeyboardInterrupt
        self.sim._stop_signal = signum

    def __enter__(self):
        self.sim._stop_signal = None
        if self.enabled:
            for s in self.SIGNALS:
                self.old[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc):
        for s, h in self.old.items():
            signal.signal(s, h)
        return False


def run_scene(scene: Any, output: str | None = None, force: bool = False, progress: Callable | None = None,
              **kw: Any) -> str:
    """Run a validated scene to its end and return the path of the run file."""
    return Simulation(scene).run(output=output, force=force, progress=progress, **kw)


def stored_scene(path: Any, scene_json: Any, registry: Registry | None = None) -> Any:
    """The scene stored in a run file, validated again (a damaged or edited one is one ``SceneError``)."""
    from .config import scene_from_json
    from .errors import SceneError

    try:
        return scene_from_json(scene_json, registry)
    except SceneError as e:
        raise SceneError(f"{path}: stored scene: {e}") from None


def extended_scene(path: Any, scene: Any, measured: int, registry: Registry | None = None) -> Any:
    """The stored ``scene`` of the run in ``path`` with ``driver.avalanches`` raised to ``measured`` (validated
    again); a driver that does not count measured avalanches, or a count that is not larger, is one
    ``SceneError``."""
    from .config import scene_from_json

    data = json.loads(scene.to_json())
    current = data["driver"].get("avalanches")  # a field of the driver's config (not a property of it)
    if not isinstance(current, int) or isinstance(current, bool):
        raise SceneError(f"{path}: --extend-to: the driver {scene.driver.name!r} does not end on a number of "
                         f"measured avalanches (driver.avalanches)")
    if isinstance(measured, bool) or not isinstance(measured, int) or measured <= current:
        raise SceneError(f"{path}: --extend-to {measured!r}: must be a number of measured avalanches larger than "
                         f"the run's driver.avalanches = {current}")
    data["driver"]["avalanches"] = measured
    try:
        return scene_from_json(json.dumps(data), registry)
    except SceneError as e:
        raise SceneError(f"{path}: --extend-to {measured}: {e}") from None


def resume_run(path: str | Path, registry: Registry | None = None, progress: Callable | None = None,
               scene: Any = None, extend_to: int | None = None, **kw: Any) -> Simulation | None:
    """Continue the run stored in ``path`` from its checkpoint, in place; return the Simulation, or
    None when the run in ``path`` is already complete. The scene is the one stored in the file
    (``scene``: that scene, when the caller has already validated it with :func:`stored_scene`).

    ``extend_to``: measure that many avalanches in all instead of the stored ``driver.avalanches`` (more): a
    complete run goes on from its end (its final checkpoint) as if it had asked for them from the start — the
    same avalanches, bit for bit, as a run of the longer scene, but for one extra drift check in ``/numerics``
    at the old end — and the file's scene says the new count from its next checkpoint on."""
    from .storage import read_run_checked

    with read_run_checked(path) as f:
        try:
            scene_json = f.attrs["scene"]
            complete = bool(f.attrs.get("complete", False))
            stored_versions = json.loads(f.attrs.get("versions", "{}"))
            if not isinstance(stored_versions, dict):
                raise ValueError("versions is not a mapping")
        except (KeyError, ValueError, TypeError, OSError) as e:
            raise RunError(f"{path}: malformed run file ({type(e).__name__}: {' '.join(str(e).split())})") from None
        if not complete and "checkpoint" not in f:
            raise RunError(f"{path}: has no checkpoint to resume from")
    if extend_to is not None:
        registry = registry or get_registry()
        base = scene if scene is not None else stored_scene(path, scene_json, registry)
        scene = extended_scene(path, base, extend_to, registry)
        complete = False
    if complete:
        # a writer killed after publishing the complete file leaves its lock sidecar behind: take the
        # lock (refused if a writer is still alive) and release it, which removes the stale sidecar
        from .storage import RunLock

        lock = RunLock(Path(path))
        lock.acquire()
        lock.release()
        return None
    registry = registry or get_registry()
    sim = Simulation(scene if scene is not None else stored_scene(path, scene_json, registry), registry=registry)
    now = sim.versions()
    for key in ("epframework", "numpy", "scipy", "numba", "pyfftw"):
        if stored_versions.get(key) != now.get(key):
            log.warning("%s: written with %s %s, resumed with %s: results may not be bit-identical",
                        path, key, stored_versions.get(key), now.get(key))
    sim.extending = extend_to is not None
    sim.run(output=str(path), resume=True, progress=progress, **kw)
    return sim

