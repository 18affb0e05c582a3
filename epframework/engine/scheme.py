"""What every scheme of the lattice engine shares: the :class:`Scheme` base class, the status codes of
the compiled loops, the FFT hand-off and the threshold a loop compares with.

A scheme integrates one avalanche (or, a timed scheme, one segment of physical time) for every law of
one *law family* (``time_stepped``, ``event_driven``). Its compiled loop lives in a template module
(:mod:`epframework.engine.schemes`), specialized for the law by :mod:`epframework.engine.codegen`;
the loop returns a status code (``NEED_FFT``: the caller propagates by FFT and re-enters, see
:func:`run_with_fft`). Which scheme runs a scene is decided in one place,
:func:`epframework.engine.resolve.resolve_scheme`.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable, ClassVar, Mapping

import numpy as np

from ..errors import AvalancheStopped, SceneError  # noqa: F401 (re-exported for the schemes)
from ..interfaces import Event, Load
from .codegen import template_slots
from .laws import Piece

if TYPE_CHECKING:  # pragma: no cover
    from .lattice import LatticeRule
    from .propagator import Propagator

# status codes of the compiled loops
DONE, NEED_FFT, TOO_MANY_STEPS = 0, 1, 2


class Scheme:
    """How one avalanche is integrated, for every law of one law family.

    A subclass gives ``name``, ``law_family`` (which laws fit), ``template`` (the module of its
    compiled loop), ``arrays``/``counters`` (state it adds) and implements ``setup(rule, ctx)`` (work
    buffers) and ``run(rule, state, op, load) → Event``. ``run`` gets the rule, whose ``loop`` is the
    template specialized for the law, ``params[slot]`` the pieces' float64 parameter arrays and
    ``rng`` the compiled stream."""

    name: ClassVar[str] = ""
    law_family: ClassVar[str] = ""  # laws declare the law family they belong to
    template: ClassVar[str] = ""  # module of the compiled loop template
    arrays: ClassVar[tuple[str, ...]] = ()  # state arrays the scheme adds (beyond the engine's)
    counters: ClassVar[tuple[str, ...]] = ()  # state counters the scheme keeps
    integrated: ClassVar[tuple[str, ...]] = ()  # law slots the scheme solves itself (never called)

    @classmethod
    def slots(cls) -> list[str]:
        """The law slots the template calls."""
        return template_slots(cls.template)[0]

    @classmethod
    def fits(cls, rule_name: str, pieces: Mapping[str, Piece]) -> None:
        """Refuse, with a one-line SceneError, a law whose pieces this scheme cannot run (beyond the
        slots and the law family, which :func:`check_law` checks); default: every law fits."""

    def setup(self, rule: LatticeRule, ctx: Any) -> None:
        """Allocate work buffers (zero between avalanches, so not part of the state)."""

    def run(self, rule: LatticeRule, state: Any, op: Propagator, load: Load) -> Event:
        """Run one avalanche to its end."""
        raise NotImplementedError

    def stats(self) -> dict[str, float]:
        """Counters of the scheme for ``/numerics`` (e.g. kernel columns, FFT steps)."""
        return {}

    # a scheme that keeps work pending between avalanches (the local scheme's deferred far field) answers these;
    # the rule asks them before it reads the stress (LatticeRule.settle, weakest, mean_stress)
    def settle(self, rule: LatticeRule, state: Any) -> None:
        """Bring ``state["sigma"]`` up to date; default: nothing is ever pending."""

    def weakest(self, rule: LatticeRule, state: Any) -> tuple[int, float] | None:
        """``(k, x_k)`` of the site closest to its threshold, counting what is pending; None: nothing is pending
        (the rule's own pass over the distances)."""
        return None

    def pending_mean(self, rule: LatticeRule, state: Any) -> float:
        """What the pending work adds to the mean stress (0.0: nothing pending)."""
        return 0.0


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


def compared_threshold(rule: LatticeRule, state: Any) -> Any:
    """What the loop compares the stresses with: the threshold array, or its one value when every site
    has the same threshold and the law never writes thresholds (one memory stream less in the column
    passes, the same comparisons). Read from the state at every avalanche or segment."""
    thr = state["threshold"]
    if rule.keeps_thresholds and rule.thresholds_uniform(state):
        return thr.dtype.type(thr[0])
    return thr


def run_with_fft(call: Callable[[int], int], op: Propagator, sigma: np.ndarray, deps: np.ndarray,
                 pending: Callable[[], np.ndarray], credit: Callable[[np.ndarray], None] | None = None,
                 entry: int = 0) -> int:
    """Run a compiled loop to its end, doing its FFT steps: ``call(entry)`` returns a status; while it
    is ``NEED_FFT`` the loop has left the amounts of the sites ``pending()`` in ``deps``: Σ += G ∗ deps
    by FFT, ``credit(sites)`` books what the scheme books for them (e.g. the plastic strain), ``deps``
    is zeroed on those sites and the loop is re-entered with entry 1. Returns the last status."""
    while True:
        status = call(entry)
        if status != NEED_FFT:
            return status
        sites = pending()
        op.apply_fft(sigma, deps)
        if credit is not None:
            credit(sites)
        deps[sites] = 0.0
        entry = 1


def check_law(rule_name: str, scheme: type[Scheme] | Scheme, pieces: Mapping[str, Piece], law_family: str) -> None:
    """Refuse, in one line naming the parts, a law that does not fit the scheme."""
    cls = scheme if isinstance(scheme, type) else type(scheme)
    if law_family != cls.law_family:
        raise SceneError(f"rule.{rule_name}: a {law_family} law cannot run under the {cls.name} scheme "
                         f"(it runs {cls.law_family} laws)")
    need = (set(cls.slots()) | set(cls.integrated)) - {"initial"}
    have = set(pieces) - {"initial"}
    if need - have or have - need:
        raise SceneError(f"rule.{rule_name}: scheme {cls.name} needs law pieces {sorted(need)}, got {sorted(have)}")
    for slot, p in pieces.items():
        if not isinstance(p, Piece):
            raise SceneError(f"rule.{rule_name}: law piece {slot!r} is not a Piece ({type(p).__name__})")
