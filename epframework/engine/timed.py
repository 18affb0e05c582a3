"""Time-driven protocols of the lattice engine: segments of physical time instead of avalanches.

A time-driven driver (finite strain rate, imposed stress) hands the rule a :class:`TimedLoad`: run the
dynamics for ``duration`` units of physical time, with every stress driven at ``rate`` (γ̇; 0 under
imposed stress). :class:`~epframework.engine.LatticeRule` passes it to the *timed scheme* of its
family, which the driver asks for at setup (:meth:`LatticeRule.prepare_timed`):

- time-stepped family (:class:`TimedEuler`): forward Euler of ``dΣ_i/dt = γ̇ + Σ_j G_ij ε̇_j`` with
  the rule's own law (``drive`` in ``engine/schemes/euler_template.py``), no separation into
  avalanches; under imposed stress (γ̇ = 0) a step that finds no site active or unstable means the
  system has arrested.
  With ``numerics.scheme: exact`` (:class:`TimedExact`): the same dynamics in continuous time, no dt.
- event-driven family (:class:`KineticMonteCarlo`): rejection-free kinetic Monte Carlo
  (``engine/schemes/kmc_template.py``): each site fails at the rate of the law's ``rate`` piece
  (:meth:`LatticeRule.rate_piece`; default: rate 1 above threshold, 0 below, i.e. the athermal rule
  with a clock), the clock advances by the waiting time of the next failure. Imposed stress only (a
  strain rate would make the rates change between failures).

Both keep the counters ``time`` (physical time), ``arrested`` (1 once the system stopped) and add
to ``strain`` the strain they load (γ̇ × time). The segment's Event: ``size`` = plastic strain
``Σ_i δε_i``, ``duration`` = its time, ``steps`` = steps (time-stepped) or failures (KMC),
``extra``: ``arrested``, ``failures`` (KMC). Segments are resumable bit for bit: every work buffer is
rebuilt from the state at the start of a segment, and segment boundaries are fixed in time.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from ..errors import RunError, SceneError
from ..interfaces import Event, Load
from .avalanche import euler_credit
from .codegen import specialize
from .exact import TOO_MUCH_WORK
from .laws import Piece
from .scheme import DONE, AvalancheStopped, Scheme, compared_threshold, run_with_fft
from .slots import (
    E_ACC,
    E_ACTIVE,
    E_COLUMNS,
    E_DONE,
    E_FFT_STEPS,
    E_INTS,
    E_LOADED,
    E_QUOTA,
    E_SIZE,
    E_TOUCHED,
    K_ACC,
    K_CLOCK,
    K_FAILURES,
    K_INTS,
    K_SIZE,
    K_TOUCHED,
)

if TYPE_CHECKING:  # pragma: no cover
    from .lattice import LatticeRule

ARRESTED, LIMIT = 3, 4
DRIVE_PAUSED = 4  # the drive loop's status after its quota of steps (engine/schemes/euler_template.py)


@dataclass
class TimedLoad(Load):
    """A segment of physical time: run for ``duration`` with every stress driven at ``rate`` (γ̇ ≥ 0)."""

    rate: float = 0.0
    duration: float = 0.0
    timed: ClassVar[bool] = True


def timed_counters(state) -> None:
    """The counters every timed scheme keeps (created at 0 if missing)."""
    state.counters.setdefault("time", 0.0)
    state.counters.setdefault("arrested", 0)


class TimedScheme(Scheme):
    """A scheme that runs segments of physical time (:class:`TimedLoad`)."""

    modes: ClassVar[tuple[str, ...]] = ()  # "rate" (finite strain rate), "stress" (imposed stress)

    def prepare(self, rule: LatticeRule, ctx: Any, mode: str, driver: str) -> None:
        """Check that the scheme runs ``mode``, build its loop and buffers."""
        if mode not in self.modes:
            raise SceneError(f"driver.{driver}: the {rule.law_family} family ({rule.plugin_name()}) cannot run under "
                             f"{'a finite strain rate' if mode == 'rate' else 'imposed stress'}; it runs "
                             f"{' and '.join(self.modes)} driving")
        timed_counters(ctx.state)
        self.setup(rule, ctx)


@dataclass(frozen=True)
class Segment:
    """What one segment of the ``drive`` loop did (:func:`drive_segment`)."""

    status: int  # the loop's status: ARRESTED when nothing can move any more
    steps: int  # time steps integrated
    touched: int  # sites that were active in it
    size: float  # plastic strain (sum over the sites)
    loaded: float  # strain loaded
    columns: int  # kernel columns added in real space
    fft_steps: int  # steps propagated by FFT

    @property
    def arrested(self) -> bool:
        """Whether the segment ended because nothing can move any more."""
        return self.status == ARRESTED


def drive_segment(loop: Any, buf: Any, rule: Any, state: Any, op: Any, load: TimedLoad, dt: float, rng: Any,
                  ints: np.ndarray, acc: np.ndarray, watch: Any = None) -> Segment:
    """Run one segment of the time-stepped family's ``drive`` loop (``round(duration/dt)`` steps at the load's
    strain rate) with the work buffers of ``buf`` (an :class:`EulerScheme`'s, or any object with the same
    attributes) and the random stream ``rng``; ``ints`` (``E_INTS`` int64) and ``acc`` (``E_ACC`` float64) are
    the loop's counters (named slots: :mod:`epframework.engine.slots`). Every buffer is rebuilt from the state,
    so a resumed segment is the same. Returns what the segment did. The one place that calls the loop with its
    positional arguments, for :class:`TimedEuler` and the preparation by flow.

    ``watch(steps, active)`` (a run's stop watcher, or None): a segment at a nonzero rate longer than
    :func:`pause_quota` steps returns to Python every so many steps not skipped (the loop goes on exactly
    where it paused, so the trajectory is the same) and asks it; True gives the segment up: the state
    (stress, plastic strain, active flags, thresholds, the random stream), copied as the segment started,
    is put back and :class:`AvalancheStopped` raised, for the run to checkpoint with the segment's load
    still to do."""
    p = rule.params
    sigma, eps, active, thr_arr = state["sigma"], state["eps"], state["active"], state["threshold"]
    thr = compared_threshold(rule, state)  # as the avalanche scheme: a scalar threshold when uniform
    lo = state["threshold_minus"] if getattr(rule, "two_sided", False) else thr_arr  # unused when one-sided
    nsteps = max(1, int(round(load.duration / dt)))
    sites = np.flatnonzero(active)
    na = sites.size
    buf.alist[:na] = sites
    ints[:] = 0
    ints[E_ACTIVE] = na
    acc[:] = 0.0
    inc = float(load.rate) * dt

    quota = pause_quota(sigma.size)
    kept = None
    if watch is not None and nsteps > quota and inc != 0.0:  # may pause (at zero rate the loop runs the
        # segment in one avalanche call): what giving it up puts back
        names = ["sigma", "eps", "active", "threshold"] + (["threshold_minus"] if lo is not thr_arr else [])
        kept = [(state[k], state[k].copy()) for k in names] + [(rng, rng.copy())]
        ints[E_QUOTA] = quota
    else:
        ints[E_QUOTA] = nsteps + 1  # never pauses

    def call(entry):
        return loop(sigma, thr, thr_arr, lo, active, eps, buf.deps, buf.alist, buf.aold, buf.amt, buf.cand,
                    buf.touched, buf.tflag, buf.kick_i, buf.kick_a, op.greal3, dt, p["onset"], p["offset"],
                    p["relax"], p["renew"], rng, buf.fft_threshold, inc, nsteps, entry, ints, acc)

    credit = euler_credit(eps, buf.deps, acc)
    while True:
        status = run_with_fft(call, op, sigma, buf.deps, lambda: buf.alist[: ints[E_ACTIVE]], credit)
        if status != DRIVE_PAUSED:
            break
        if kept is not None and watch(int(ints[E_DONE]), int(ints[E_ACTIVE])):
            buf.tflag[buf.touched[: int(ints[E_TOUCHED])]] = 0
            for a, b in kept:
                np.copyto(a, b)
            raise AvalancheStopped(int(ints[E_DONE]), int(ints[E_ACTIVE]))
        ints[E_QUOTA] = quota
    buf.tflag[buf.touched[: int(ints[E_TOUCHED])]] = 0
    return Segment(status=int(status), steps=int(ints[E_DONE]), touched=int(ints[E_TOUCHED]), size=float(acc[E_SIZE]),
                   loaded=float(acc[E_LOADED]), columns=int(ints[E_COLUMNS]), fft_steps=int(ints[E_FFT_STEPS]))


def pause_quota(n: int) -> int:
    """Steps (not skipped) between two returns of a long segment to Python: about 2^24 site updates (a few
    ms to some tens of ms), at least 16."""
    return max(16, (1 << 24) // max(1, int(n)))


class TimedEuler(TimedScheme):
    """Segments of the time-stepped family: ``nsteps = round(duration/dt)`` steps of ``drive``."""

    name = "euler_driven"
    law_family = "time_stepped"
    template = "epframework.engine.schemes.euler_template"
    modes = ("rate", "stress")

    def setup(self, rule, ctx):
        """Share the avalanche scheme's buffers (free between segments) and allocate the segment counters."""
        base = rule.scheme  # the avalanche scheme's buffers are free between segments: share them
        self.base = base
        self.dt = base.dt
        self.ints = np.zeros(E_INTS, dtype=np.int64)
        self.acc = np.zeros(E_ACC, dtype=np.float64)
        watch = getattr(ctx, "watch", None)  # a run's stop watcher: a long segment pauses to ask it
        self.watch = None if watch is None else (lambda steps, active: watch(steps, active, "steps"))

    def run(self, rule, state, op, load):
        """Integrate one segment of ``round(duration/dt)`` steps at the load's strain rate and return its Event
        (a long segment under strain is given up at a stop request: :func:`drive_segment`)."""
        b = self.base
        seg = drive_segment(rule.loop.drive, b, rule, state, op, load, self.dt, rule.rng, self.ints, self.acc,
                            watch=self.watch)
        b.columns += seg.columns
        b.fft_steps += seg.fft_steps
        c = state.counters
        c["strain"] += seg.loaded
        c["time"] += seg.steps * self.dt
        if seg.arrested:
            c["arrested"] = 1
        if not math.isfinite(seg.size):
            raise RunError(f"segment {int(c['avalanches'])}: non-finite stress (plastic strain {seg.size})")
        return Event(size=seg.size, steps=seg.steps, duration=seg.steps * self.dt, n_sites=seg.touched,
                     extra={"arrested": float(seg.arrested), "loaded_strain": seg.loaded})


class TimedExact(TimedScheme):
    """Segments of the time-stepped family in continuous time (``numerics.scheme: exact``): the exact
    scheme's loop (:mod:`epframework.engine.exact`) run for the segment's duration from the current
    active sites, every stress driven at γ̇ (finite strain rate) or not at all (imposed stress), with no
    time step. Between events ``dΣ_A/dt = G_AA Σ_A + γ̇ 1`` is solved exactly; the sites active at a
    segment's end stay active, and the next segment starts from them (the process is memoryless, so
    the segments join into one continuous process in law, and a resumed run rebuilds every buffer
    from the state). Under a strain rate the stresses are brought up to date (a sync) at least every
    ``drive_margin/γ̇`` units of time; the candidate test carries that margin (``drive_margin``: 0.1 in
    the stress units of the exact scheme's budget). Event: ``steps`` = events (switches and syncs);
    ``duration`` = the segment's time, not rounded to any dt."""

    name = "exact_driven"
    law_family = "time_stepped"
    modes = ("rate", "stress")
    drive_margin = 0.1  # × the budget's stress scale: the drive's largest stress increase between syncs

    #: the smallest γ̇ τon / scale (scale: the budget's stress scale) the scheme runs: at rest every site
    #: within the drive's margin of its threshold gets a proposal every τon, rejected until the drive has
    #: brought it there, about scale/(γ̇ τon) per site while the drive loads one stress scale
    MIN_RATE_TAU_ON = 1e-7

    def setup(self, rule, ctx):
        """Use the exact scheme's buffers (free between segments); under imposed stress the budget's stress
        scale is at least the imposed stress; refuse a strain rate so small that rejected proposals
        would take the run."""
        self.base = rule.scheme
        self.av = rule.scheme.av
        drv = getattr(ctx.scene, "driver", None) if ctx.scene is not None else None
        name = getattr(drv, "name", "")
        imposed = getattr(drv, "stress", None)
        if isinstance(imposed, (int, float)) and math.isfinite(imposed) and abs(imposed) > self.base.scale:
            # the stress driver shifts every stress to it after this setup: a budget of the old scale
            # would sync at every 1/|stress| of the time (the scale of other scenes is not changed)
            self.base.scale = self.base.stress_scale(abs(float(imposed)))
            self.av.budget = 2.0 * self.base.scale
        rate = getattr(drv, "rate", None)
        tau_on = self.av.tau_on
        if isinstance(rate, (int, float)) and 0.0 < rate * tau_on < self.MIN_RATE_TAU_ON * self.base.scale:
            raise SceneError(f"driver.{name}.rate = {rate:g}: with numerics.scheme exact every site near its "
                             f"threshold gets about scale/(rate·tau_on) = {self.base.scale / (rate * tau_on):.3g} "
                             f"rejected proposals while the drive loads it by the stress scale {self.base.scale:g}; "
                             f"it runs rate ≥ {self.MIN_RATE_TAU_ON * self.base.scale / tau_on:g} (the γ̇ → 0 limit "
                             "is driver quasistatic)")
        self.margin = self.drive_margin * self.av.budget / 2.0  # av.budget = 2 × the stress scale

    def run(self, rule, state, op, load):
        """Integrate one segment exactly at the load's strain rate and return its Event."""
        thr_arr = state["threshold"]
        thr = compared_threshold(rule, state)
        rate, duration = float(load.rate), float(load.duration)
        tspan = self.margin / rate if rate > 0.0 else math.inf
        self.base.keep(rule, state, segment=True)
        try:
            status, size, events, t, nt, loaded = self.av.segment(state["sigma"], thr, state["active"],
                                                                  state["eps"], rate, duration, tspan, thr_arr)
        except AvalancheStopped:
            self.base.undo(rule, state)
            raise
        c = state.counters
        n = int(c["avalanches"])
        if status == TOO_MUCH_WORK:
            raise RunError(self.base.too_much_work(f"segment {n}", op, segment=True))
        if status != DONE:
            raise RunError(f"segment {n}: more than numerics.max_steps = {self.base.max_steps} events within one "
                           "segment; shorten the segment (driver.sample_strain or sample_time) or raise "
                           "numerics.max_steps")
        c["strain"] += loaded
        c["time"] += t
        arrested = t < duration
        if arrested:
            c["arrested"] = 1
        if not math.isfinite(size):
            raise RunError(f"segment {n}: non-finite stress (plastic strain {size})")
        return Event(size=size, steps=events, duration=t, n_sites=nt,
                     extra={"arrested": float(arrested), "loaded_strain": loaded})


class KineticMonteCarlo(TimedScheme):
    """Segments of the event-driven family: rejection-free kinetic Monte Carlo, imposed stress only.

    Per failure one compiled pass: add the failing site's kernel column, recompute every rate and
    the rates' row sums; the pick walks the row sums, then one row (O(rows + L)). Counter
    ``failures``. At most ``numerics.max_steps`` failures per segment (then the run stops with a
    message: shorten the segment)."""

    name = "kmc"
    law_family = "event_driven"
    template = "epframework.engine.schemes.kmc_template"
    modes = ("stress",)

    def setup(self, rule, ctx):
        """Build the kinetic Monte Carlo loop from the rule's drop, renewal and failure-rate pieces and allocate its
        buffers."""
        pieces = {k: v for k, v in rule.pieces.items() if k in ("drop", "renew", "initial")}
        pieces["rate"] = rule.rate_piece(ctx)
        if not isinstance(pieces["rate"], Piece):
            raise SceneError(f"rule.{rule.plugin_name()}: rate_piece must return a Piece")
        self.loop = specialize(self.template, pieces)
        self.p_rate = pieces["rate"].array()
        n = ctx.n_sites
        self.L2 = rule.op.greal3.shape[2]
        self.rate = np.zeros(n, dtype=np.float64)
        self.rowsum = np.zeros(n // self.L2, dtype=np.float64)
        self.touched = np.zeros(n, dtype=np.int64)
        self.tflag = np.zeros(n, dtype=np.uint8)
        self.ints = np.zeros(K_INTS, dtype=np.int64)
        self.acc = np.zeros(K_ACC, dtype=np.float64)
        self.max_failures = int(ctx.numerics.max_steps)
        ctx.state.counters.setdefault("failures", 0)

    def run(self, rule, state, op, load):
        """Advance the system by failures at their rates over the load's duration of physical time (imposed stress only)
        and return its Event."""
        if load.rate != 0.0:
            raise RunError("the kinetic Monte Carlo scheme runs under imposed stress only (rate 0)")
        c, ints, acc, p = state.counters, self.ints, self.acc, rule.params
        t0 = float(c["time"])
        ints[:] = 0
        acc[K_CLOCK] = t0
        acc[K_SIZE] = 0.0
        status = self.loop.run(state["sigma"], state["threshold"], state["eps"], op.greal3, self.rate, self.rowsum,
                               self.touched, self.tflag, rule.rng, self.p_rate, p["drop"], p["renew"],
                               t0 + float(load.duration), self.max_failures, ints, acc)
        failures, nt = int(ints[K_FAILURES]), int(ints[K_TOUCHED])
        self.loop.clear_flags(self.tflag, self.touched, nt)
        c["failures"] += failures
        n = int(c["avalanches"])
        if status == LIMIT:
            raise RunError(f"segment {n}: more than numerics.max_steps = {self.max_failures} failures within one "
                           "segment; shorten the segment (driver.sample_time) or raise numerics.max_steps")
        c["time"] = float(acc[K_CLOCK])
        arrested = status == ARRESTED
        if arrested:
            c["arrested"] = 1
        size = float(acc[K_SIZE])
        if not math.isfinite(size):
            raise RunError(f"segment {n}: non-finite stress (plastic strain {size})")
        return Event(size=size, steps=failures, duration=float(acc[K_CLOCK]) - t0, n_sites=nt,
                     extra={"arrested": float(arrested), "failures": float(failures), "plastic_strain": size})

