"""The four plugin interfaces: :class:`Kernel`, :class:`ActivationRule`, :class:`Driver`, :class:`Observable`.

Each plugin is a class with a nested pydantic ``Config`` (a :class:`PluginConfig` whose ``name`` is a
``Literal``) and is built once per run from its validated config: ``Plugin(config)``. The run calls
only the plugins its scene names, in the order documented in :class:`epframework.simulation.Simulation`.

State is not owned by plugins: every array and counter lives in the run's :class:`~epframework.state.State`
(so that a checkpoint is one dump of it), every random stream in its :class:`~epframework.state.Streams`.
Each plugin declares the state arrays it ``provides`` and ``needs``; a scene whose parts do not fit is
refused at validation (:func:`epframework.state.check_fit`).

One verb per family:

=================  ===============================================  ==================================
family             abstract method                                   what it does
=================  ===============================================  ==================================
Kernel             ``operator(ctx)``                                 build the interaction once per run
ActivationRule     ``relax(state, op, load)``                        run one avalanche/event to its end
Driver             ``load(state, rule)``                             drive the system to the next event
Observable         ``after_avalanche(state, load, event)`` + hooks   read the state, record results
=================  ===============================================  ==================================
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict

from .errors import SceneError

if TYPE_CHECKING:  # pragma: no cover
    from .state import Context, State
    from .storage import Recorder


class PluginConfig(BaseModel):
    """Base of every plugin's parameters. Unknown keys are rejected and configs are immutable.

    Subclasses must declare ``name: Literal["..."] = "..."``; that literal is the plugin's name in scenes.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)


class Plugin:
    """Common base: a plugin is built from its validated config."""

    family: ClassVar[str] = ""
    Config: ClassVar[type[PluginConfig]]
    #: state arrays the plugin adds to the run's State (checked after setup)
    provides: ClassVar[tuple[str, ...]] = ()
    #: state arrays the plugin reads and another part of the scene must provide (checked at validation)
    needs: ClassVar[tuple[str, ...]] = ()
    #: config fields that set a quantity the core's sweep tables and figures know, each with its role
    #: (:data:`CONTROL_ROLES`) and units: ``{"rate": (CONTROL_STRAIN_RATE, "1/tau")}``. A sweep over
    #: ``driver.rate`` is then a flow curve (``ep plot DIR``, ``ep table DIR``)
    controls: ClassVar[dict[str, tuple[str, str]]] = {}

    def __init__(self, config: PluginConfig | None = None, **kwargs: Any):
        if config is None:
            config = self.Config(**kwargs)
        elif kwargs:
            raise TypeError("give either a config or keyword parameters, not both")
        self.config = config

    @classmethod
    def plugin_name(cls) -> str:
        """The name scenes use for this plugin (its config's ``name`` literal)."""
        field_ = cls.Config.model_fields.get("name")
        if field_ is None or not isinstance(field_.default, str):
            raise TypeError(f"{cls.__qualname__}.Config needs `name: Literal[...] = ...`")
        return field_.default

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.config!r})"


# --------------------------------------------------------------------------- events
@dataclass
class Load:
    """What a driver did before an event: the loading amount (for the quasistatic driver the
    ``x_min`` it added, ``Δγ = x_min``), the index of the site it triggered (or -1), and whether the
    event that follows belongs to the steady state (is measured)."""

    amount: float
    trigger: int
    steady: bool
    x_min: float = float("nan")


@dataclass
class Event:
    """What an activation rule reports of one avalanche (or one event of a walker system).

    ``size`` is the plastic strain summed over sites ``S = Σ_i ε_i`` accumulated during the event,
    ``steps`` the integration steps, ``duration`` the time (steps × dt), ``n_sites`` the number of
    distinct sites that yielded. ``extra`` holds rule-specific numbers (recorded by observables that ask).
    """

    size: float
    steps: int = 0
    duration: float = 0.0
    n_sites: int = 0
    extra: dict[str, float] = field(default_factory=dict)


# --------------------------------------------------------------------------- interfaces
class Kernel(Plugin, ABC):
    """The interaction: how the plastic activity of one site changes the stress of the others.

    ``operator(ctx)`` is called once per run and returns the object the activation rule uses to
    redistribute stress. Lattice kernels derive from :class:`FourierKernel` and only give ``G_q``;
    a walker system's "kernel" returns a kick sampler instead. A rule checks in its ``setup`` that the
    operator it gets is of the kind it needs.
    """

    family = "kernel"
    #: about how many bytes per lattice site the operator takes (0: not known); see ActivationRule's
    bytes_per_site: ClassVar[int] = 0

    @abstractmethod
    def operator(self, ctx: Context) -> Any:
        """Build the interaction operator for this run (called once)."""


class FourierKernel(Kernel):
    """A translation-invariant lattice kernel given by its Fourier transform ``G_q``.

    Subclasses implement :meth:`fourier`; the engine derives the real-space kernel, the FFT
    multipliers and the checks (``G_q ≤ 0``, ``G_{-q} = G_q``, finiteness) from it.
    """

    @abstractmethod
    def fourier(self, shape: tuple[int, ...], rng: np.random.Generator) -> np.ndarray:
        """Return real ``G_q`` on the full FFT grid of ``shape`` (index ``m`` ↔ ``q = 2πm/L``)."""

    #: G_q, the real-space kernel in float64 and the run's dtype, the FFT buffers (measured: about 40)
    bytes_per_site: ClassVar[int] = 48

    def operator(self, ctx: Context) -> Any:
        """Build the engine's propagator from :meth:`fourier` (checks stability and symmetry)."""
        from .engine.propagator import Propagator  # compiled engine only when a scene needs it

        gq = np.asarray(self.fourier(ctx.shape, ctx.streams.numpy("kernel")), dtype=np.float64)
        return Propagator(gq, dtype=ctx.dtype, backend=ctx.numerics.fft_backend, name=self.plugin_name())


class ActivationRule(Plugin, ABC):
    """How sites yield and relax. ``relax`` runs one avalanche (or one event) to its end.

    ``setup`` allocates what the rule needs in the state (stresses, thresholds, activity flags...),
    ``distances`` returns the distance to threshold ``x_i`` of every site, which drivers and
    observables use.
    """

    family = "rule"
    #: counters the rule adds to ``state.counters`` in ``setup`` and keeps up to date (e.g. ``("failures",)``);
    #: a scene whose driver needs a counter the rule does not keep is refused at validation
    counters: ClassVar[tuple[str, ...]] = ()
    #: True if ``relax`` integrates the stress by forward Euler with ``numerics.dt`` (``Σ_q ← (1 + dt G_q) Σ_q``
    #: when every site is active): the run is then refused unless ``dt·max|G_q| < 2``
    euler_dt: ClassVar[bool] = False
    #: the values of ``numerics.scheme`` the rule accepts (a scene asking for another is refused;
    #: ``auto`` is always accepted and resolved by :meth:`auto_scheme`)
    schemes: ClassVar[tuple[str, ...]] = ("euler",)
    #: True if the rule keeps the sites of ``lattice.pinned`` from ever yielding (a scene that pins sites
    #: under a rule that does not is refused at validation)
    pins_sites: ClassVar[bool] = False
    #: about how many bytes per lattice site the rule's state and work buffers take (0: not known, not
    #: checked); with the kernel's, checked against the memory available before anything is allocated
    bytes_per_site: ClassVar[int] = 0

    @classmethod
    def check_scheme(cls, scene: Any, driver_cls: type) -> str:
        """Validation of a scene: raise, in one line naming the field, if ``numerics.scheme`` cannot run
        with this rule (and driver); return the scheme's name. Default: ``numerics.scheme`` must be
        ``auto`` or one of :attr:`schemes`. Lattice rules decide in ``engine/resolve.py``."""
        have = cls.schemes
        if scene.numerics.scheme != "auto" and scene.numerics.scheme not in have:
            raise SceneError(f"numerics.scheme: {scene.numerics.scheme!r} is not available for rule "
                             f"{scene.rule.name!r} (it has: {', '.join(have)})")
        return scene.numerics.scheme

    def auto_scheme(self, ctx: Context) -> str:
        """The scheme that ``numerics.scheme: auto`` runs with this rule (called before ``setup``;
        ``ctx.driver`` is the run's driver); default: ``euler``."""
        return "euler" if "euler" in self.schemes else self.schemes[0]

    def setup(self, ctx: Context, op: Any) -> None:
        """Allocate the rule's arrays in ``ctx.state`` (called once, before the driver's setup)."""

    def distances(self, state: State) -> np.ndarray:
        """Distance to threshold ``x_i = Σth_i − Σ_i`` of every site."""
        return state["threshold"] - state["sigma"]

    def weakest(self, state: State) -> tuple[int, float]:
        """The site closest to its threshold and its distance: ``(k, x_k)`` with ``k = argmin_i x_i`` (the first
        minimum, as numpy's ``argmin`` of :meth:`distances`). Lattice rules do it in one pass without making
        the distances' array."""
        x = self.distances(state)
        k = int(np.argmin(x))
        return k, float(x[k])

    def settle(self, state: State) -> None:
        """Bring every state array up to date. A rule whose engine keeps work pending between avalanches (the
        local scheme's deferred far field: ``numerics.far_patch``) does it here; the rule's own methods
        (:meth:`distances`, :meth:`weakest`, :meth:`mean_stress`, :meth:`resync`) account for what is pending,
        and the simulation calls this before a driver or an observable that reads the state arrays itself
        (``reads_stress``). Default: nothing is ever pending."""

    def mean_stress(self, state: State) -> float:
        """Mean stress ``<Σ_i>`` (read by the ``stress`` observable). Rules without a ``sigma`` array
        (walker systems) override it."""
        s = state["sigma"]
        return float(np.add.reduce(s, dtype=np.float64)) / s.size  # np.mean's value, without its Python layers

    @abstractmethod
    def relax(self, state: State, op: Any, load: Load) -> Event:
        """Run the event started by ``load`` until the system is stable again."""

    def resync(self, state: State, op: Any, apply: bool = True) -> float | None:
        """Recompute, exactly, what the rule integrates incrementally (the Picard rule: the stress
        from the plastic strain, ``Σ = Σ(0) + γ + G ∗ ε``); return the largest absolute correction
        (the drift), and replace the state's values if ``apply``. ``None``: nothing to recompute.
        Called every ``numerics.recompute_every`` events and, with ``apply=False``, at the end."""
        return None

    def stats(self) -> dict[str, float]:
        """Engine statistics of the run so far (written as attributes of ``/numerics``)."""
        return {}


class Driver(Plugin, ABC):
    """The protocol: brings the system to the next event and decides what is measured.

    The config of every driver has ``avalanches`` (number of measured events). ``finished`` and
    ``steady`` read the counters of the state; ``load`` is the one verb. A config may name, as
    ``progress_counter``, the counter that ``ep run``'s progress bar counts up to ``avalanches``
    (default ``measured``; ``cyclic``: ``cycle``).
    """

    family = "driver"
    #: the driver's events are segments of physical time that end on their own (a time-driven
    #: protocol), not avalanches: the run's checks for avalanches that need not end do not apply
    timed: ClassVar[bool] = False
    #: the driver's own ``Config`` instance (a subclass of PluginConfig that has ``avalanches``)
    config: Any
    #: a time-driven driver's mode, ``rate`` (finite strain rate) or ``stress`` (imposed stress), so that
    #: validation refuses a rule that cannot run it; empty: not declared (the rule's setup checks it)
    timed_mode: ClassVar[str] = ""
    #: the driver reads or writes the state arrays other than through the rule's methods (``weakest``,
    #: ``distances``) and a uniform addition to the stress: the simulation settles the rule before each load
    #: (:meth:`ActivationRule.settle`). True unless a driver says otherwise.
    reads_stress: ClassVar[bool] = True

    def setup(self, ctx: Context, rule: ActivationRule, op: Any) -> None:
        """Prepare the initial configuration (called once, after the rule's setup)."""

    @abstractmethod
    def load(self, state: State, rule: ActivationRule) -> Load:
        """Drive the system until the next event starts; return what was done."""

    @classmethod
    def required_counters(cls, config: PluginConfig) -> dict[str, str]:
        """Rule counters this driver's ``config`` needs to reach its steady state, each with the config
        field that needs it (``{"failures": "transient_failures_per_site"}``); default: none."""
        return {}

    def steady(self, state: State) -> bool:
        """Whether the next event is measured (default: always)."""
        return True

    def finished(self, state: State) -> bool:
        """Whether the run is over (for example: enough measured events)."""
        return state.counters["measured"] >= self.config.avalanches

    def phase(self, state: State) -> str:
        """Where the protocol stands, in a few words, for the progress lines of logs (``ep run`` without a
        terminal, ``ep sweep``): default ``steady`` once an event has been measured, else ``transient``.
        Drivers with a longer transient say what it waits for."""
        return "steady" if state.counters["measured"] else "transient"

    def loading_direction(self, state: State) -> int:
        """The direction of the next load: +1 when it raises the strain, −1 when it lowers it (default +1:
        drivers that reverse the load override it). Observables of distances to threshold under a two-sided rule read it: the distance
        that matters is the one to the threshold the load is moving the stresses toward."""
        return 1


class Observable(Plugin):
    """Reads the state at documented moments and records results; never changes the state.

    Lifecycle hooks (no-op defaults): ``start`` once, ``after_load`` and ``after_avalanche`` for each
    measured event (for every event if ``steady_only`` is False), ``finish`` once. Results go through
    the :class:`~epframework.storage.Recorder` given to ``start``: ``rec.append(name, value)`` for
    one value per event (resizable datasets), ``rec.write(name, array)`` for accumulated arrays.

    ``summarize(group)`` (a classmethod on the stored HDF5 group) gives the numbers ``ep show`` prints;
    ``merge(groups)`` combines realizations (per-event series concatenate, histogram counts add);
    ``fss_inputs(data)`` says what the finite-size-scaling analysis (``ep fss``, the figures, the
    P(x) line of ``ep show``) takes from the observable, and ``pooled`` which datasets it pools
    over seeds. The core reads an observable's group only through these methods.

    The group of an observable is ``/observables/<label>``: the scene entry's ``label``, by default
    the plugin's name (two entries of one plugin need distinct labels).
    """

    family = "observable"
    steady_only: ClassVar[bool] = True
    #: the observable reads the state arrays itself (not only through the rule's ``distances``, ``weakest`` and
    #: ``mean_stress``, the load and the event): the simulation settles the rule before calling it
    #: (:meth:`ActivationRule.settle`; a scheme may keep the far field pending between avalanches). True unless
    #: an observable says otherwise.
    reads_stress: ClassVar[bool] = True
    #: the datasets of the group that the finite-size-scaling analysis pools over the seeds of a
    #: lattice size through :meth:`merge`; run records (``epframework.fss.run_record``) keep them
    pooled: ClassVar[tuple[str, ...]] = ()
    #: stored dataset name -> the name the views give it (``Result.observables``, ``Result.to_xarray``,
    #: ``ep show``'s units), for a dataset whose name on disk predates the one-name-per-quantity scheme
    #: (docs/output.md, Names); the file keeps its name, so older files read and resume unchanged
    view_names: ClassVar[dict[str, str]] = {}
    #: how ``ep show`` writes the numbers of :meth:`summarize`: summary key (``"mean"`` for the bare mean,
    #: ``"size"`` for ``size_mean``/``size_sem``) -> ``(symbol, units)``, units as the datasets give them
    #: (``"mu"``, ``"1/tau"``, ``"1"``); keys not listed are written by their key, in their dataset's units
    summary_labels: ClassVar[dict[str, tuple[str, str]]] = {}

    def start(self, ctx: Context, rec: Recorder) -> None:
        """Keep the recorder (``self.rec``); declare units and descriptions with ``rec.describe``."""
        self.rec = rec

    def after_load(self, state: State, load: Load) -> None:
        """Called after the load, before the avalanche (measured events unless ``steady_only`` is False)."""
        pass

    def after_avalanche(self, state: State, load: Load, event: Event) -> None:
        """Called once the avalanche has stopped, on the stable configuration."""
        pass

    def finish(self, state: State) -> None:
        """Called once at the end of the run (write accumulated arrays here)."""
        pass

    def state_dict(self) -> dict[str, np.ndarray]:
        """Accumulators to checkpoint (per-event data live in the recorder): everything the observable
        changes after ``start``, or a resumed run is not bit-identical. Values are numpy arrays (nested
        dicts allowed); ``load_state_dict`` gets them back after ``start`` on resume. Do not keep h5py
        objects across calls: the run file is reopened at every checkpoint (use ``self.rec.group``)."""
        return {}

    def load_state_dict(self, d: dict[str, np.ndarray]) -> None:
        """Put back what :meth:`state_dict` returned (on resume, after ``start``)."""
        pass

    @classmethod
    def summarize(cls, group: Any) -> dict[str, Any]:
        """The numbers ``ep show`` prints, computed from the stored HDF5 group."""
        return {}

    @classmethod
    def fss_inputs(cls, data: Any) -> dict[str, Any]:
        """What the finite-size-scaling analysis takes from this observable, by role (:data:`FSS_ROLES`):
        ``FSS_XMIN``: the 1-d series of ``x_min`` before each measured load; ``FSS_HISTOGRAM``:
        ``(edges, counts, samples)``, the distances ``x_i`` counted on log-spaced bins and the number of
        values counted; ``FSS_SIZES``: the 1-d avalanche sizes; ``FSS_STRESS``: the 1-d mean stress after
        each measured avalanche (the flow stress of a run record). ``data`` is the stored group, a run
        record's copy of the :attr:`pooled` datasets, or what :meth:`merge` made of several; a role
        whose datasets are absent is left out. Default: none."""
        return {}

    @classmethod
    def xarray_variables(cls, group: Any) -> dict[str, Any]:
        """What ``Result.to_xarray`` shows of the stored group beyond (or instead of) its datasets:
        ``xarray.DataArray`` objects by name; a dataset's name given here replaces that dataset, and
        ``None`` leaves it out (a coordinate the observable attaches itself). The other datasets are
        shown as they are (per-event series on the ``avalanche`` dimension). Default: none."""
        return {}

    @classmethod
    def plots(cls, group: Any) -> list[PlotSpec]:
        """The panels ``ep plot RUN`` draws of the stored group (:class:`PlotSpec`: curves with their
        error bars, axis symbols and units, scales, marked values), in the order drawn. The core draws
        them and letters the panels; a group that lacks what a panel needs gives no panel. Default: none."""
        return []

    @classmethod
    def flow_inputs(cls, group: Any) -> dict[str, Any]:
        """What the tables and figures of time-driven sweeps (``ep table``, ``ep plot DIR``) take from
        the stored group, by role (:data:`FLOW_ROLES`): ``FLOW_STRESS`` and ``FLOW_RATE``: ``(mean, sem)``
        of the steady mean stress (``mu``) and plastic strain rate per site (``1/tau``); ``FLOW_ARREST``:
        ``None`` if the run did not arrest, else ``(plastic strain, time)`` at the arrest;
        ``FLOW_CREEP``: ``(time, plastic strain)``, the 1-d series of the whole run. A role the group
        cannot give is left out. Default: none."""
        return {}

    @classmethod
    def merge(cls, groups: list[Any]) -> dict[str, np.ndarray]:
        """Default merge: concatenate every 1-d dataset of the groups (dimension scales left out)."""
        from .layout import is_scale

        out: dict[str, np.ndarray] = {}
        for key in [k for k in groups[0].keys() if not is_scale(groups[0][k])]:
            out[key] = np.concatenate([np.asarray(g[key]) for g in groups])
        return out


#: the roles of :meth:`Observable.fss_inputs`
FSS_XMIN = "xmin_series"
FSS_HISTOGRAM = "x_histogram"
FSS_SIZES = "avalanche_sizes"
FSS_STRESS = "steady_stress_series"  # the mean stress after each measured avalanche (the flow stress's samples)
FSS_ROLES = (FSS_XMIN, FSS_HISTOGRAM, FSS_SIZES, FSS_STRESS)

#: the roles of :meth:`Observable.flow_inputs`
FLOW_STRESS = "steady_mean_stress"
FLOW_RATE = "steady_plastic_rate"
FLOW_ARREST = "arrest_point"
FLOW_CREEP = "creep_curve"
FLOW_ROLES = (FLOW_STRESS, FLOW_RATE, FLOW_ARREST, FLOW_CREEP)

#: the roles a plugin's config field can have in :attr:`Plugin.controls`: the quantity a sweep over that
#: field varies (the x axis of its figure and the first column of its table)
CONTROL_STRAIN_RATE = "imposed_strain_rate"
CONTROL_STRESS = "imposed_stress"
CONTROL_TEMPERATURE = "temperature"
CONTROL_ROLES = (CONTROL_STRAIN_RATE, CONTROL_STRESS, CONTROL_TEMPERATURE)


@dataclass
class Curve:
    """One curve of a :class:`PlotSpec`: ``y`` against ``x`` with an optional symmetric error ``yerr``;
    ``style`` ``"points"`` (markers with error bars), ``"line"`` or ``"steps"`` (a histogram drawn as
    points joined by lines); ``marks``: points drawn over it with ``mark_label`` in the legend (an arrest)."""

    x: Any
    y: Any
    yerr: Any = None
    label: str = ""
    style: str = "points"
    marks: list[tuple[float, float]] = field(default_factory=list)
    mark_label: str = ""


@dataclass
class PlotSpec:
    """One panel of ``ep plot RUN`` (:meth:`Observable.plots`): a title, each axis as a symbol (mathtext
    without the dollars: ``"P(x)"``) with the ``units`` string of the run file's layout (``"mu"``,
    ``"1/mu"``, ``"tau"``, ``"1"``; the core writes them as μ, τ, ...), the scales (``"linear"``,
    ``"log"``), the curves, and ``vlines``: values of x marked by a vertical line with their label
    (``⟨x_min⟩``); ``mark_means``: roles of :meth:`Observable.fss_inputs` (``FSS_XMIN``) whose mean over
    the run the core marks the same way, from whichever observable gives them. ``note`` is added below the
    title (what the error bars are)."""

    title: str
    x: str
    y: str
    curves: list[Curve]
    x_units: str = "1"
    y_units: str = "1"
    xscale: str = "linear"
    yscale: str = "linear"
    vlines: list[tuple[float, str]] = field(default_factory=list)
    mark_means: tuple[str, ...] = ()
    note: str = ""


def kernel_kappa(op: Any) -> float | None:
    """The κ of a lattice operator, −G_(q=0) (the kernel's ``G_q`` at q = 0, so ``G_(q=0) = −κ``); None
    for an operator without ``G_q`` (a walker system's kick sampler)."""
    gq = getattr(op, "gq", None)
    return None if gq is None else -float(np.asarray(gq).flat[0])


FAMILIES: dict[str, type[Plugin]] = {
    "kernel": Kernel,
    "rule": ActivationRule,
    "driver": Driver,
    "observable": Observable,
}
