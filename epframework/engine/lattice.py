"""The lattice engine: the avalanche state every lattice rule shares, schemes, and rules built from laws.

A lattice rule (:class:`LatticeRule`) is a *law* — one compiled :class:`~epframework.engine.laws.Piece`
per slot, see :mod:`epframework.engine.laws` — run by a *scheme* (:class:`Scheme`). The engine owns

- the state: ``sigma`` (stress), ``sigma0`` (initial stress), ``threshold`` (per site, always read per
  site), ``eps`` (plastic strain, float64) and what the scheme adds (``active`` for the time-stepped
  scheme); the exact recomputation ``Σ = Σ(0) + γ + G ∗ ε`` (:meth:`LatticeRule.resync`);
- the random streams (compiled stream ``rule``; ``thresholds`` for the initial thresholds), which are
  part of every checkpoint, as the state arrays are;
- the propagation (real-space kernel columns or FFT) and the unstable-site bookkeeping, inside the
  schemes' compiled loops.

The seam for a new scheme: subclass :class:`Scheme`, give ``template`` (a module laid out like
:mod:`epframework.engine.schemes.picard_template`: ``# law`` imports for the slots it calls, ``# flag``
switches, an ``avalanche`` function), ``family`` (which laws fit), ``arrays`` (state it adds) and
implement ``setup`` (work buffers) and ``run`` (one avalanche: it gets the rule, whose ``loop`` is the
template specialized for the law, ``params[slot]`` the pieces' parameter arrays, ``rng`` the stream).
"""
from __future__ import annotations

import math
from typing import Any, ClassVar, Mapping

import numpy as np

from ..errors import RunError, SceneError
from ..interfaces import ActivationRule, Event, Load
from ..lattice import pinned_sites
from .codegen import specialize, template_slots
from .laws import Piece
from .propagator import Propagator, distances_uniform, initial_stress, is_uniform

# status codes of the compiled loops
DONE, NEED_FFT, TOO_MANY_STEPS = 0, 1, 2


class Scheme:
    """How one avalanche is integrated, for every law of one family (see the module docstring)."""

    name: ClassVar[str] = ""
    family: ClassVar[str] = ""  # laws declare the family they belong to
    template: ClassVar[str] = ""  # module of the compiled loop template
    arrays: ClassVar[tuple[str, ...]] = ()  # state arrays the scheme adds (beyond the engine's)
    counters: ClassVar[tuple[str, ...]] = ()  # state counters the scheme keeps

    @classmethod
    def slots(cls) -> list[str]:
        """The law slots the template calls."""
        return template_slots(cls.template)[0]

    def setup(self, rule: LatticeRule, ctx: Any) -> None:
        """Allocate work buffers (zero between avalanches, so not part of the state)."""

    def run(self, rule: LatticeRule, state: Any, op: Propagator, load: Load) -> Event:
        """Run one avalanche to its end."""
        raise NotImplementedError

    def stats(self) -> dict[str, float]:
        """Counters of the scheme for ``/numerics`` (e.g. kernel columns, FFT steps)."""
        return {}


def resolve_fft_threshold(ctx: Any, op: Propagator) -> int:
    """The active-site count above which a step propagates by FFT: the run's resolved value if the
    simulation gives one (``ctx.fft_threshold`` or ``ctx.extras["fft_threshold"]``), else
    ``numerics.fft_threshold`` resolved here (auto: cost model; measured: timed; or the integer)."""
    v = getattr(ctx, "fft_threshold", None)
    if v is None:
        v = getattr(ctx, "extras", {}).get("fft_threshold")
    if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
        return int(v)
    thr = ctx.numerics.fft_threshold
    if thr == "auto":
        return op.auto_fft_threshold()
    if thr == "measured":
        return op.measured_fft_threshold()
    return int(thr)


class PicardScheme(Scheme):
    """Time-stepped scheme of the Picard family: forward Euler with stochastic switching (dt steps)."""

    name = "picard"
    family = "time_stepped"
    template = "epframework.engine.schemes.picard_template"
    arrays = ("active",)

    def setup(self, rule, ctx):
        """Allocate the scheme's work buffers, resolve its FFT threshold and add the ``active`` array to the state."""
        n, dtype = ctx.n_sites, ctx.dtype
        self.dt = ctx.numerics.dt
        self.max_steps = ctx.numerics.max_steps
        self.fft_threshold = resolve_fft_threshold(ctx, rule.op)
        self.deps = np.zeros(n, dtype=dtype)
        self.alist = np.zeros(n, dtype=np.int64)
        self.aold = np.zeros(n, dtype=np.int64)
        self.cand = np.zeros(n, dtype=np.int64)
        self.amt = np.zeros(n, dtype=dtype)
        self.touched = np.zeros(n, dtype=np.int64)
        self.tflag = np.zeros(n, dtype=np.uint8)
        self.kick_i = np.zeros(n, dtype=np.int64)
        self.kick_a = np.zeros(n, dtype=np.float64)
        self.ints = np.zeros(6, dtype=np.int64)
        self.acc = np.zeros(1, dtype=np.float64)
        self.columns = 0  # kernel columns added in real space, all avalanches
        self.fft_steps = 0  # integration steps propagated by FFT
        ctx.state.add("active", np.zeros(n, dtype=np.uint8))

    def stats(self):
        """Engine statistics for ``/numerics``: the FFT threshold, kernel columns added in real space and steps
        propagated by FFT."""
        return {"fft_threshold": self.fft_threshold, "columns": self.columns, "fft_steps": self.fft_steps}

    def run(self, rule, state, op, load):
        """Integrate one avalanche from the load's trigger site in dt steps until no site is active, and return its
        Event."""
        sigma, eps, active, thr_arr = state["sigma"], state["eps"], state["active"], state["threshold"]
        # thresholds are read from the state at every avalanche; when they are all equal and the law
        # never writes them, the loop compares with that value (one memory stream less, same results)
        thr = thr_arr
        if rule.keeps_thresholds and rule.thresholds_uniform(state):
            thr = thr_arr.dtype.type(thr_arr[0])
        k = load.trigger
        ints, acc, alist, deps = self.ints, self.acc, self.alist, self.deps
        p = rule.params
        active[k] = 1  # the weakest site is activated at once, no stochastic delay
        alist[0] = k
        self.touched[0] = k
        self.tflag[k] = 1
        ints[:] = (1, 1, 0, 0, 0, 0)
        acc[0] = 0.0
        entry = 0
        loop = rule.loop.avalanche
        while True:
            status = loop(sigma, thr, thr_arr, active, eps, deps, alist, self.aold, self.amt, self.cand, self.touched,
                          self.tflag, self.kick_i, self.kick_a, op.greal3, self.dt, p["onset"], p["offset"],
                          p["relax"], p["renew"], rule.rng, self.fft_threshold, self.max_steps, entry, ints, acc)
            if status != NEED_FFT:
                break
            sites = alist[: ints[0]]
            op.apply_fft(sigma, deps)
            amounts = deps[sites]
            eps[sites] += amounts
            acc[0] += float(amounts.sum(dtype=np.float64))
            deps[sites] = 0.0
            entry = 1
        self.columns += int(ints[4])
        self.fft_steps += int(ints[5])
        nt = int(ints[1])
        self.tflag[self.touched[:nt]] = 0
        steps = int(ints[2])
        n_av = int(state.counters["avalanches"])
        if status == TOO_MANY_STEPS:
            raise RunError(
                f"avalanche {n_av} did not stop within numerics.max_steps = {self.max_steps} steps "
                f"({int(ints[0])} sites still active); "
                + ("with κ = 0 stress is conserved and avalanches need not end — raise numerics.max_steps "
                   "or use κ > 0" if op.kappa <= 0.0 else
                   f"κ = {op.kappa:g}: raise numerics.max_steps if avalanches this long are expected")
            )
        size = float(acc[0])
        if not math.isfinite(size):
            raise RunError(f"avalanche {n_av}: non-finite stress (avalanche size {size})")
        return Event(size=size, steps=steps, duration=steps * self.dt, n_sites=nt)


class ExactScheme(Scheme):
    """Exact continuous-time scheme of the time-stepped family: no time step, the dt → 0 limit of
    :class:`PicardScheme` (``numerics.scheme: exact``; how and why: docs/architecture.md, The exact scheme).

    It integrates the onset, relaxation and offset itself, so it runs the laws whose onset is
    ``delayed`` (rate 1/τon above threshold), relaxation ``continuous`` (``ε̇ = Σ``) and offset
    ``stops_at_rate`` (rate 1/τoff), with any renewal (thresholds redrawn, kicks); other laws are refused
    in one line. Event: ``steps`` = its events (switches and stress syncs), ``duration`` = physical time.
    """

    name = "exact"
    family = "time_stepped"
    template = "epframework.engine.schemes.exact_template"
    arrays = ("active",)
    integrated = ("onset", "offset", "relax")  # slots the scheme solves itself (never called)

    @staticmethod
    def rates(rule_name: str, pieces: Mapping[str, Piece]) -> tuple[float, float]:
        """Return (τon, τoff) of a law the scheme can integrate, or raise SceneError naming the piece."""
        from . import laws

        want = {"onset": laws.delayed_onset, "offset": laws.rate_offset, "relax": laws.linear_relax}
        for slot, fn in want.items():
            p = pieces[slot]
            if p.fn is not fn or (slot != "relax" and not p.rate > 0.0):
                raise SceneError(f"numerics.scheme: exact integrates only delayed onset, continuous relaxation and "
                                 f"rate offset; rule.{rule_name} has {slot} {p.name!r} (use scheme euler)")
        return 1.0 / pieces["onset"].rate, 1.0 / pieces["offset"].rate

    def setup(self, rule, ctx):
        """Build the avalanche's buffers for the rule's law and add the ``active`` state array."""
        from .exact import ExactAvalanche

        tau_on, tau_off = self.rates(rule.plugin_name(), rule.pieces)
        self.fft_threshold = resolve_fft_threshold(ctx, rule.op)
        self.max_steps = ctx.numerics.max_steps
        # the strain budget between syncs sets only how many syncs and candidates there are, not the
        # result; it scales with the stress (strain accrues at a rate ~ Σ), so that a scene in other
        # stress units (σ_th = 1e18) costs as many events as one with σ_th = 1
        st = ctx.state
        scale = max([1.0] + [float(np.max(np.abs(a), where=np.isfinite(a), initial=0.0))
                             for a in (st["threshold"], st["sigma"])])
        self.av = ExactAvalanche(rule.op, tau_on, tau_off, rule.rng, self.fft_threshold, self.max_steps,
                                 loop=rule.loop, p_renew=rule.params["renew"], budget=2.0 * scale)
        ctx.state.add("active", np.zeros(ctx.n_sites, dtype=np.uint8))

    @property
    def columns(self) -> int:
        """Kernel columns added (σ and the squared-kernel sums) so far."""
        return self.av.counts["columns"]

    def stats(self):
        """The scheme's counters (numbers only: a run resumed in several sessions sums them)."""
        return {"fft_threshold": self.fft_threshold, **self.av.counts}

    def run(self, rule, state, op, load):
        """Relax one avalanche exactly, from the load's trigger site to a stable state."""
        thr_arr = state["threshold"]
        thr = thr_arr
        if rule.keeps_thresholds and rule.thresholds_uniform(state):
            thr = thr_arr.dtype.type(thr_arr[0])
        status, size, events, duration, nt = self.av.run(state["sigma"], thr, state["active"], state["eps"],
                                                         int(load.trigger), thr_arr)
        n_av = int(state.counters["avalanches"])
        if status != DONE:
            raise RunError(f"avalanche {n_av} did not stop within numerics.max_steps = {self.max_steps} events; "
                           + ("with κ = 0 stress is conserved and avalanches need not end — raise numerics.max_steps "
                              "or use κ > 0" if op.kappa <= 0.0 else
                              f"κ = {op.kappa:g}: raise numerics.max_steps if avalanches this long are expected"))
        if not math.isfinite(size):
            raise RunError(f"avalanche {n_av}: non-finite stress (avalanche size {size})")
        return Event(size=size, steps=events, duration=duration, n_sites=nt)


class LocalScheme(ExactScheme):
    """The local exact scheme of the time-stepped family (``numerics.scheme: local``): the exact
    scheme's dynamics (the dt → 0 limit of :class:`PicardScheme`, same laws) with work per event that
    does not grow with the lattice (how and why: docs/architecture.md, The local scheme). Quasistatic
    avalanches only (time-driven drivers run ``exact``). Event: as :class:`ExactScheme`'s."""

    name = "local"
    template = "epframework.engine.schemes.local_template"

    def setup(self, rule, ctx):
        """Build the avalanche's work bundle for the rule's law and add the ``active`` state array."""
        from .local import LocalAvalanche

        tau_on, tau_off = self.rates(rule.plugin_name(), rule.pieces)
        self.fft_threshold = resolve_fft_threshold(ctx, rule.op)
        self.max_steps = ctx.numerics.max_steps
        st = ctx.state  # the strain budget scales with the stress, as the exact scheme's
        scale = max([1.0] + [float(np.max(np.abs(a), where=np.isfinite(a), initial=0.0))
                             for a in (st["threshold"], st["sigma"])])
        self.av = LocalAvalanche(rule.op, tau_on, tau_off, rule.rng, self.fft_threshold, self.max_steps,
                                 loop=rule.loop, p_renew=rule.params["renew"], budget=0.5 * scale)
        ctx.state.add("active", np.zeros(ctx.n_sites, dtype=np.uint8))


EVENT_ORDERS = {"random": 0, "extremal": 1, "synchronous": 2}


class EventScheme(Scheme):
    """One-failure-at-a-time scheme of the event-driven family, in one of three orders.

    ``random``: one unstable site chosen uniformly; ``extremal``: the most unstable first;
    ``synchronous``: every unstable site at once. Counter ``failures``. Event: ``size`` = failures,
    ``n_sites`` = distinct sites that failed, ``steps`` = failures (random, extremal) or sweeps
    (synchronous), ``duration`` = steps, ``extra["plastic_strain"]`` = Σ dσ.
    """

    name = "event"
    family = "event_driven"
    template = "epframework.engine.schemes.event_template"
    counters = ("failures",)

    def __init__(self, order: str = "random"):
        if order not in EVENT_ORDERS:
            raise SceneError(f"scheme event: order must be one of {sorted(EVENT_ORDERS)}, got {order!r}")
        self.order = EVENT_ORDERS[order]

    def setup(self, rule, ctx):
        """Allocate the scheme's work buffers, add the counter ``failures`` and take the law's parameters."""
        n, dtype = ctx.n_sites, ctx.dtype
        self.max_steps = ctx.numerics.max_steps
        self.cand = np.zeros(n, dtype=np.int64)
        self.amt = np.zeros(n, dtype=dtype)
        self.touched = np.zeros(n, dtype=np.int64)
        self.tflag = np.zeros(n, dtype=np.uint8)
        self.ints = np.zeros(3, dtype=np.int64)
        self.acc = np.zeros(1, dtype=np.float64)
        ctx.state.counters.setdefault("failures", 0)
        p = rule.params
        self.p = (p["unstable"], p["excess"], p["drop"], p["renew"])

    def run(self, rule, state, op, load):
        """Relax one avalanche by successive failures from the load's trigger site until every site is stable, and
        return its Event."""
        ints, acc, m = self.ints, self.acc, rule.loop
        status = m.avalanche(state["sigma"], state["threshold"], state["eps"], op.greal3, self.cand, self.amt,
                             self.touched, self.tflag, rule.rng, self.order, int(load.trigger), *self.p,
                             self.max_steps, ints, acc)
        failures, nt, steps = int(ints[0]), int(ints[1]), int(ints[2])
        m.clear_flags(self.tflag, self.touched, nt)
        state.counters["failures"] += failures
        n_av = int(state.counters["avalanches"])
        if status != DONE:
            raise RunError(
                f"avalanche {n_av} did not stop within numerics.max_steps = {self.max_steps} steps; under "
                "imposed stress (mode: stress) the loading cannot pass the flow stress"
            )
        s = float(acc[0])
        if not math.isfinite(s):
            raise RunError(f"avalanche {n_av}: non-finite stress (plastic strain {s})")
        return Event(size=float(failures), steps=steps, duration=float(steps), n_sites=nt,
                     extra={"plastic_strain": s})


def check_law(rule_name: str, scheme: type[Scheme] | Scheme, pieces: Mapping[str, Piece], family: str) -> None:
    """Refuse, in one line naming the parts, a law that does not fit the scheme."""
    cls = scheme if isinstance(scheme, type) else type(scheme)
    if family != cls.family:
        raise SceneError(f"rule.{rule_name}: a {family} law cannot run under the {cls.name} scheme "
                         f"(it runs {cls.family} laws)")
    need = (set(cls.slots()) | set(getattr(cls, "integrated", ()))) - {"initial"}
    have = set(pieces) - {"initial"}
    if need - have or have - need:
        raise SceneError(f"rule.{rule_name}: scheme {cls.name} needs law pieces {sorted(need)}, got {sorted(have)}")
    for slot, p in pieces.items():
        if not isinstance(p, Piece):
            raise SceneError(f"rule.{rule_name}: law piece {slot!r} is not a Piece ({type(p).__name__})")


class LatticeRule(ActivationRule):
    """An activation rule made of a local law and a scheme; the engine does the rest.

    Subclasses give ``family`` (the law family, ``time_stepped`` or ``event_driven``), ``make_scheme``
    (default: ``Scheme()``) and ``law(ctx)``: slot → :class:`~epframework.engine.laws.Piece`. Optional:
    ``initial_thresholds(ctx)`` (default: the renewal's ``initial`` piece, or the renewal itself, on
    every site, with the compiled stream ``thresholds``). Works on any lattice operator
    (:class:`~epframework.engine.Propagator`).
    """

    family: ClassVar[str] = "time_stepped"
    Scheme: ClassVar[type[Scheme]] = PicardScheme
    ENGINE_ARRAYS: ClassVar[tuple[str, ...]] = ("sigma", "sigma0", "threshold", "eps")
    pins_sites: ClassVar[bool] = True  # lattice.pinned: threshold +∞ on those sites
    provides: ClassVar[tuple[str, ...]] = ENGINE_ARRAYS + PicardScheme.arrays

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        if "provides" not in cls.__dict__:  # declared state: the engine's arrays and the scheme's
            cls.provides = cls.ENGINE_ARRAYS + tuple(cls.Scheme.arrays)
        if "counters" not in cls.__dict__:  # and the scheme's counters (e.g. failures)
            cls.counters = tuple(cls.Scheme.counters)
        if "euler_dt" not in cls.__dict__:  # the time-stepped scheme integrates by forward Euler with dt
            cls.euler_dt = cls.Scheme.family == "time_stepped"
        if "schemes" not in cls.__dict__:  # numerics.scheme values: the exact scheme runs time-stepped laws
            cls.schemes = ("euler", "exact", "local") if cls.family == "time_stepped" else ("euler",)

    def auto_scheme(self, ctx: Any) -> str:
        """``exact`` when the scheme family is time-stepped and the law is one the exact scheme integrates
        (delayed onset, rate offset, continuous relaxation), ``euler`` otherwise."""
        if "exact" not in self.schemes or type(self.make_scheme()) is not PicardScheme:
            return "euler"  # an event family, or a scheme of the rule's own that exact would replace
        pieces = dict(self.law(ctx))
        if any(slot not in pieces for slot in ExactScheme.integrated):
            return "euler"
        try:
            ExactScheme.rates(self.plugin_name(), pieces)
        except SceneError:
            return "euler"
        return "exact"

    def make_scheme(self) -> Scheme:
        """The scheme instance of this run (override to pass options, e.g. an order)."""
        return self.Scheme()

    def law(self, ctx: Any) -> dict[str, Piece]:
        """The law's pieces, slot → Piece (parameters may depend on ``ctx.numerics.dt``)."""
        raise NotImplementedError

    def initial_thresholds(self, ctx: Any) -> np.ndarray | None:
        """Initial thresholds (flat, any float dtype), or None to let the law's initial piece draw them."""
        return None

    # ------------------------------------------------------------------ engine
    def setup(self, ctx, op):
        """Check that the kernel is a lattice Propagator, build the law's compiled loop, the scheme and the state
        arrays."""
        if not isinstance(op, Propagator):
            raise RunError(f"rule.{self.plugin_name()} needs a lattice kernel (a FourierKernel), "
                           f"got {type(op).__name__}")
        self.op = op
        n, dtype = ctx.n_sites, ctx.dtype
        self.scheme = self.make_scheme()
        chosen = getattr(ctx.numerics, "scheme", "euler")
        if chosen in ("exact", "local"):
            if self.family != ExactScheme.family:
                raise SceneError(f"numerics.scheme: {chosen} runs time-stepped laws; rule.{self.plugin_name()} is "
                                 f"{self.family}")
            self.scheme = ExactScheme() if chosen == "exact" else LocalScheme()
        pieces = dict(self.law(ctx))
        check_law(self.plugin_name(), self.scheme, pieces, self.family)
        renew = pieces.get("renew")
        pieces.setdefault("initial", (renew.initial or renew) if renew is not None else None)
        self.pieces = pieces
        self.loop = specialize(self.scheme.template, pieces)
        self.keeps_thresholds = not (renew is not None and renew.changes_threshold)
        self.params = {slot: p.array() for slot, p in pieces.items()}
        lat = ctx.lattice
        s0 = initial_stress(lat.initial_stress, lat.initial_std, op, n, ctx.streams.numpy("initial"), dtype)
        st = ctx.state
        st.add("sigma0", s0.copy())
        st.add("sigma", s0)
        thr = self.initial_thresholds(ctx)
        if thr is None:
            thr = np.zeros(n, dtype=dtype)
            self.loop.initial_thresholds(self.params["initial"], ctx.streams.compiled("thresholds"), s0, thr)
        else:
            thr = np.ascontiguousarray(thr, dtype=dtype).reshape(n)
        pinned = pinned_sites(ctx.shape, lat.pinned)
        if pinned.size:  # kept from yielding: no load, kick or activation takes them past +∞
            thr[pinned] = np.inf
            st.infinite_ok["threshold"] = pinned
        st.add("threshold", thr)
        # plastic strain in float64 whatever the stress dtype: Σ is recomputed exactly from it (resync)
        st.add("eps", np.zeros(n, dtype=np.float64))
        self.rng = ctx.streams.compiled("rule")
        self.scheme.setup(self, ctx)

    def relax(self, state, op, load: Load) -> Event:
        """Run one avalanche with the scheme (a segment of physical time with the timed scheme)."""
        if getattr(load, "timed", False):  # a segment of physical time (engine/timed.py)
            return self.timed.run(self, state, op, load)
        return self.scheme.run(self, state, op, load)

    def distances(self, state):
        """``x_i = thr_i − Σ_i``; the same pass notes whether all thresholds are equal (see
        :meth:`thresholds_uniform`)."""
        thr = state["threshold"]
        x = np.empty_like(thr)
        self._uniform_at = (state.counters["avalanches"], thr.ctypes.data, distances_uniform(thr, state["sigma"], x))
        return x

    def thresholds_uniform(self, state) -> bool:
        """Whether every site has the same threshold now: from the last :meth:`distances` of this
        avalanche (the driver computes them for the load), else by a scan. A driver that changes
        thresholds must do so before it asks for the distances."""
        u = getattr(self, "_uniform_at", None)
        if u is not None and u[0] == state.counters["avalanches"] and u[1] == state["threshold"].ctypes.data:
            return u[2]
        return bool(is_uniform(state["threshold"]))

    # ------------------------------------------------------------------ time-driven protocols
    #: a law that only makes sense with a clock (thermal activation): refused by avalanche drivers
    needs_clock: ClassVar[bool] = False
    timed: Any = None

    def rate_piece(self, ctx: Any) -> Piece:
        """The failure rate of a site (slot ``rate``) for the kinetic Monte Carlo scheme of the
        event-driven family; default: rate 1 when the site is unstable, 0 otherwise."""
        from .laws import athermal

        return athermal(1.0)

    def prepare_timed(self, ctx: Any, mode: str, driver: str) -> None:
        """Build the timed scheme of this rule's family for ``mode`` (``rate`` or ``stress``); called
        by time-driven drivers at setup; refuses, in one line, a family that cannot run ``mode``."""
        from .timed import EXACT_TIMED_SCHEMES, TIMED_SCHEMES

        if getattr(ctx.numerics, "scheme", "euler") == "local":
            raise SceneError(f"numerics.scheme: local runs quasistatic avalanches only; driver.{driver} is "
                             "time-driven (use scheme exact)")
        exact = getattr(ctx.numerics, "scheme", "euler") == "exact"  # setup has made the exact scheme the rule's
        cls = (EXACT_TIMED_SCHEMES if exact else TIMED_SCHEMES).get(self.family)
        if cls is None:
            raise SceneError(f"driver.{driver}: rule.{self.plugin_name()} ({self.family} family) has no "
                             "time-driven scheme")
        self.timed = cls()
        self.timed.prepare(self, ctx, mode, driver)

    def resync(self, state, op, apply=True):
        """``Σ = Σ(0) + γ + G ∗ ε`` in float64 (γ: the loaded strain); returns max |Σ_exact − Σ|."""
        exact = state["sigma0"].astype(np.float64) + float(state.counters["strain"]) + op.convolve_exact(state["eps"])
        sigma = state["sigma"]
        drift = float(np.max(np.abs(exact - sigma)))
        if apply:
            sigma[:] = exact
        return drift

    def stats(self):
        """The scheme's counters (written as attributes of ``/numerics``)."""
        return self.scheme.stats()

    # the time-stepped scheme's counters, read by tests and benchmarks
    @property
    def columns(self) -> int:
        """Kernel columns added in real space so far (time-stepped scheme; 0 otherwise)."""
        return getattr(self.scheme, "columns", 0)

    @property
    def fft_steps(self) -> int:
        """Integration steps propagated by FFT so far (time-stepped scheme; 0 otherwise)."""
        return getattr(self.scheme, "fft_steps", 0)

    @property
    def fft_threshold(self) -> int | None:
        """The active-site count above which a step uses the FFT (time-stepped scheme; None otherwise)."""
        return getattr(self.scheme, "fft_threshold", None)


class EventDrivenRule(LatticeRule):
    """A lattice rule of the event-driven family, run by :class:`EventScheme` in the order
    ``config.order`` (``random`` when the config has none)."""

    family = "event_driven"
    Scheme = EventScheme

    def make_scheme(self) -> EventScheme:
        """The event scheme in the config's order."""
        return EventScheme(getattr(self.config, "order", "random"))
