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

The schemes themselves: :mod:`epframework.engine.scheme` (the base class and what every scheme shares),
:mod:`epframework.engine.avalanche` (quasistatic drivers), :mod:`epframework.engine.timed` (time-driven
drivers); which one runs a scene: :mod:`epframework.engine.resolve` (a table, one row per scheme).
"""
from __future__ import annotations

from types import SimpleNamespace
from typing import Any, ClassVar

import numpy as np

from ..errors import RunError, SceneError
from ..interfaces import ActivationRule, Event, Load
from ..lattice import pinned_sites
from .avalanche import EulerScheme, EventScheme, ExactScheme  # noqa: F401  (re-exported)
from .codegen import specialize
from .laws import Piece, probe_law
from .propagator import Propagator, distances_uniform, initial_stress, is_uniform
from .resolve import resolve_scheme, scheme_names
from .scheme import DONE, NEED_FFT, TOO_MANY_STEPS, Scheme, check_law, resolve_fft_threshold  # noqa: F401
from .scheme import Scheme as BaseScheme


class LatticeRule(ActivationRule):
    """An activation rule made of a local law and a scheme; the engine does the rest.

    Subclasses give ``law_family`` (``time_stepped`` or ``event_driven``; a rule whose law family
    depends on its config overrides :meth:`law_family_of`), ``make_scheme`` (default: ``Scheme()``) and
    ``law(ctx)``: slot → :class:`~epframework.engine.laws.Piece`. Optional: ``initial_thresholds(ctx)``
    (default: the renewal's ``initial`` piece, or the renewal itself, on every site, with the compiled
    stream ``thresholds``). Works on any lattice operator (:class:`~epframework.engine.Propagator`).
    Which scheme runs it (``numerics.scheme``, the driver): :func:`~epframework.engine.resolve.resolve_scheme`.
    """

    law_family: str = "time_stepped"  # per class; per instance where law_family_of reads the config
    Scheme: ClassVar[type[BaseScheme]] = EulerScheme
    ENGINE_ARRAYS: ClassVar[tuple[str, ...]] = ("sigma", "sigma0", "threshold", "eps")
    pins_sites: ClassVar[bool] = True  # lattice.pinned: threshold +∞ on those sites
    two_sided: bool = False  # set by setup: the law yields below −Σth⁻ too (state array threshold_minus)
    #: state and scheme buffers (measured with the kernel's: ~170 bytes per site for a 2D exact run at L = 1024)
    bytes_per_site: ClassVar[int] = 160
    provides: ClassVar[tuple[str, ...]] = ENGINE_ARRAYS + EulerScheme.arrays

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        if "provides" not in cls.__dict__:  # declared state: the engine's arrays and the scheme's
            cls.provides = cls.ENGINE_ARRAYS + tuple(cls.Scheme.arrays)
        if "counters" not in cls.__dict__:  # and the scheme's counters (e.g. failures)
            cls.counters = tuple(cls.Scheme.counters)
        if "euler_dt" not in cls.__dict__:  # the time-stepped scheme integrates by forward Euler with dt
            cls.euler_dt = cls.Scheme.law_family == "time_stepped"
        if "schemes" not in cls.__dict__:  # numerics.scheme values of the law family (engine/resolve.py)
            cls.schemes = scheme_names(cls.law_family)

    def __init__(self, config: Any = None, **kw: Any):
        super().__init__(config, **kw)
        self.law_family = self.law_family_of(self.config)

    @classmethod
    def law_family_of(cls, config: Any) -> str:
        """The law family of a rule with this config (default: the class's ``law_family``)."""
        return cls.law_family

    @classmethod
    def two_sided_of(cls, config: Any) -> bool:
        """Whether a rule with this config yields in both directions (its config's ``two_sided``; default:
        no). Its law's onset piece must then say ``two_sided=True``: the scheme lists a site as unstable
        when ``Σ_i > Σth⁺_i`` or ``Σ_i < −Σth⁻_i`` (state arrays ``threshold`` and ``threshold_minus``)."""
        return bool(getattr(config, "two_sided", False))

    @classmethod
    def check_scheme(cls, scene: Any, driver_cls: type) -> str:
        """Validation of a scene: refuse, in one line naming the field, a ``numerics.scheme``, law family
        and driver that cannot run together (:func:`~epframework.engine.resolve.resolve_scheme`);
        return the scheme ``auto`` would resolve to when the law is not known yet."""
        timed = bool(getattr(driver_cls, "timed", False))
        kw = dict(mode=getattr(driver_cls, "timed_mode", None) or None, timed=timed, driver_name=scene.driver.name,
                  two_sided=cls.two_sided_of(scene.rule), reverses=bool(getattr(driver_cls, "reverses", False)))
        law_family, name = cls.law_family_of(scene.rule), scene.rule.name
        choice = resolve_scheme(scene.numerics.scheme, law_family, name, **kw)
        if choice.avalanche is not None:  # a scheme of its own for some laws only: check the law's pieces
            pieces = cls._law_of_scene(scene)
            if pieces is not None:
                choice = resolve_scheme(scene.numerics.scheme, law_family, name, pieces=pieces, **kw)
        return choice.name

    @classmethod
    def _law_of_scene(cls, scene: Any) -> dict[str, Piece] | None:
        """The law's pieces built from the scene alone (``law(ctx)`` with a context that has the
        scene, its numerics and lattice), or None where the law needs more of the run than that."""
        ctx = SimpleNamespace(scene=scene, numerics=scene.numerics, lattice=scene.lattice,
                              shape=tuple(scene.lattice.shape))
        try:
            pieces = dict(cls(scene.rule).law(ctx))
        except SceneError:
            raise
        except Exception:  # the law needs the built run: the build checks it
            return None
        return pieces if all(isinstance(p, Piece) for p in pieces.values()) else None

    def _resolve(self, ctx: Any, pieces: Any = None, mode: str | None = None, driver: str = "") -> Any:
        timed = bool(mode) or bool(getattr(getattr(ctx, "driver", None), "timed", False))
        return resolve_scheme(getattr(ctx.numerics, "scheme", "euler"), self.law_family, self.plugin_name(),
                              mode=mode, timed=timed, driver_name=driver, own=type(self.make_scheme()),
                              pieces=pieces, two_sided=self.two_sided_of(self.config))

    def auto_scheme(self, ctx: Any) -> str:
        """What ``numerics.scheme: auto`` runs (engine/resolve.py): ``exact`` under a quasistatic driver
        when the rule runs the family's default scheme and the exact scheme integrates its law (delayed
        onset, rate offset, continuous relaxation), ``euler`` otherwise."""
        return self._resolve(ctx, pieces=dict(self.law(ctx))).name

    def make_scheme(self) -> BaseScheme:
        """The scheme instance of this run (override to pass options, e.g. an order)."""
        return self.Scheme()

    def law(self, ctx: Any) -> dict[str, Piece]:
        """The law's pieces, slot → Piece (parameters may depend on ``ctx.numerics.dt``)."""
        raise NotImplementedError

    def initial_thresholds(self, ctx: Any) -> np.ndarray | None:
        """Initial thresholds (flat, any float dtype), or None to let the law's initial piece draw them."""
        return None

    def initial_thresholds_minus(self, ctx: Any) -> np.ndarray | None:
        """Initial negative thresholds Σth⁻ (positive numbers, flat) of a two-sided rule, or None to let the
        law's initial piece draw them (after the positive ones, from the same stream ``thresholds``)."""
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
        pieces = dict(self.law(ctx))
        two_sided = self.two_sided_of(self.config)
        onset = pieces.get("onset")
        if two_sided != bool(getattr(onset, "two_sided", False)):
            raise RunError(f"rule.{self.plugin_name()}: two_sided is {two_sided} but its onset piece says "
                           f"two_sided={not two_sided} (a rule's law must build its onset with the config's two_sided)")
        self.two_sided = two_sided
        choice = resolve_scheme(getattr(ctx.numerics, "scheme", "euler"), self.law_family, self.plugin_name(),
                                own=type(self.make_scheme()), two_sided=two_sided)
        self.scheme = choice.avalanche() if choice.avalanche is not None else self.make_scheme()
        check_law(self.plugin_name(), self.scheme, pieces, self.law_family)
        renew = pieces.get("renew")
        pieces.setdefault("initial", (renew.initial or renew) if renew is not None else None)
        probe_law(self.plugin_name(), pieces, dtype)  # what each piece writes and returns, before any loop compiles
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
        if two_sided:  # the negative thresholds Σth⁻ (positive numbers): unstable when Σ_i < −Σth⁻_i
            lo = self.initial_thresholds_minus(ctx)
            if lo is None:
                lo = np.zeros(n, dtype=dtype)
                self.loop.initial_thresholds(self.params["initial"], ctx.streams.compiled("thresholds"), s0, lo)
            else:
                lo = np.ascontiguousarray(lo, dtype=dtype).reshape(n)
            if pinned.size:
                lo[pinned] = np.inf
                st.infinite_ok["threshold_minus"] = pinned
            st.add("threshold_minus", lo, units="mu", description="negative yield threshold Σth⁻ of each site "
                   "(positive; the site yields when Σ < −Σth⁻)")
        # plastic strain in float64 whatever the stress dtype: Σ is recomputed exactly from it (resync)
        st.add("eps", np.zeros(n, dtype=np.float64))
        self.rng = ctx.streams.compiled("rule")
        self.scheme.setup(self, ctx)

    def relax(self, state, op, load: Load) -> Event:
        """Run one avalanche with the scheme (a segment of physical time with the timed scheme)."""
        if getattr(load, "timed", False):  # a segment of physical time (engine/timed.py)
            return self.timed.run(self, state, op, load)
        return self.scheme.run(self, state, op, load)

    def settle(self, state):
        """Have the scheme bring the stress up to date (its pending far field, ``numerics.far_patch``)."""
        scheme = getattr(self, "scheme", None)  # None: a rule not set up (tests call its methods on bare arrays)
        if scheme is not None:
            scheme.settle(self, state)

    def mean_stress(self, state):
        """``<Σ_i>``, counting what the scheme keeps pending (exactly, without settling it)."""
        scheme = getattr(self, "scheme", None)
        return super().mean_stress(state) + (scheme.pending_mean(self, state) if scheme is not None else 0.0)

    def distances(self, state):
        """``x_i = thr_i − Σ_i``; the same pass notes whether all thresholds are equal (see
        :meth:`thresholds_uniform`). The scheme settles first."""
        self.settle(state)
        thr = state["threshold"]
        x = np.empty_like(thr)
        self._uniform_at = (state.counters["avalanches"], thr, distances_uniform(thr, state["sigma"], x))
        return x

    def weakest(self, state):
        """``(k, x_k)``, the site closest to its threshold: the distances written into a buffer the rule keeps (no
        array made per call; about 4 % of the pass at L = 1024) in the compiled pass of :meth:`distances`, which
        notes whether all thresholds are equal, then numpy's argmin (SIMD; a compiled argmin fused into one scalar
        loop was 1.3× slower than the two at L = 1024: ``python benchmarks/probe_local.py weakest``). A subclass that redefines
        :meth:`distances` gets the argmin of its distances."""
        scheme = getattr(self, "scheme", None)  # the scheme's own search while it keeps the far field pending
        found = scheme.weakest(self, state) if scheme is not None else None
        if found is not None:
            return found
        if type(self).distances is not LatticeRule.distances:
            return super().weakest(state)
        thr = state["threshold"]
        x = self._xbuf
        if x is None or x.shape != thr.shape or x.dtype != thr.dtype:
            x = self._xbuf = np.empty_like(thr)
        self._uniform_at = (state.counters["avalanches"], thr, distances_uniform(thr, state["sigma"], x))
        k = int(x.argmin())
        return k, float(x[k])

    def thresholds_uniform(self, state) -> bool:
        """Whether every site has the same threshold now: from the last :meth:`distances` of this
        avalanche (the driver computes them for the load), else by a scan. A driver that changes
        thresholds must do so before it asks for the distances."""
        u = getattr(self, "_uniform_at", None)
        if u is not None and u[0] == state.counters["avalanches"] and u[1] is state["threshold"]:  # the same array
            return u[2]
        return bool(is_uniform(state["threshold"]))

    # ------------------------------------------------------------------ time-driven protocols
    #: a law that only makes sense with a clock (thermal activation): refused by avalanche drivers
    needs_clock: ClassVar[bool] = False
    timed: Any = None  # the timed scheme (a TimedScheme), built by prepare_timed
    _xbuf: np.ndarray | None = None  # the distances of weakest() (not state: rewritten at every call)

    def rate_piece(self, ctx: Any) -> Piece:
        """The failure rate of a site (slot ``rate``) for the kinetic Monte Carlo scheme of the
        event-driven family; default: rate 1 when the site is unstable, 0 otherwise."""
        from .laws import athermal

        return athermal(1.0)

    def prepare_timed(self, ctx: Any, mode: str, driver: str) -> None:
        """Build the timed scheme of this rule's family for ``mode`` (``rate`` or ``stress``); called
        by time-driven drivers at setup; refuses, in one line, a family that cannot run ``mode``."""
        timed = self._resolve(ctx, mode=mode, driver=driver).timed
        assert timed is not None  # resolve_scheme refused the rest
        self.timed = timed()
        self.timed.prepare(self, ctx, mode, driver)

    def resync(self, state, op, apply=True):
        """``Σ = Σ(0) + γ + G ∗ ε`` in float64 (γ: the loaded strain); returns max |Σ_exact − Σ|. The scheme
        settles first."""
        self.settle(state)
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

    law_family = "event_driven"
    Scheme = EventScheme

    def make_scheme(self) -> EventScheme:
        """The event scheme in the config's order."""
        return EventScheme(getattr(self.config, "order", "random"))
