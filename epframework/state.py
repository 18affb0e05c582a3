"""The run state: named arrays, counters and random streams — everything a checkpoint must hold.

Plugins never keep mutable run data on themselves; they put it here, so that one dump of
:class:`State` plus :class:`Streams` plus the observables' ``state_dict`` restores a run exactly.
A walker scene only holds the arrays its plugins add: there is no lattice unless a kernel builds one.
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from .config import NumericsConfig


class State:
    """Named arrays (``state["sigma"]``) and scalar counters (``state.counters["strain"]``).

    Which arrays exist is declared by the plugins (``provides`` / ``needs``, see :func:`check_fit`).
    """

    def __init__(self) -> None:
        self.arrays: dict[str, np.ndarray] = {}
        self.meta: dict[str, tuple[str, str]] = {}  # name -> (units, description) for the run file
        self.counters: dict[str, float] = {
            "avalanches": 0,  # events run, transient included
            "measured": 0,  # events measured (steady state)
            "steps": 0,  # integration steps in all
            "strain": 0.0,  # loaded strain Σ Δγ
        }
        # name -> flat indices where the array may hold +inf (the thresholds of pinned sites); any other
        # non-finite value stops the run before it is checkpointed
        self.infinite_ok: dict[str, np.ndarray] = {}

    def add(self, name: str, array: np.ndarray, units: str | None = None, description: str | None = None) -> np.ndarray:
        """Register the state array ``name`` (checkpointed; ``units`` and ``description`` label it in the
        run file, see ``docs/output.md``) and return it."""
        if name in self.arrays:
            raise KeyError(f"state array {name!r} exists already")
        self.arrays[name] = array
        if units is not None or description is not None:
            self.meta[name] = (units or "unknown", description or f"state array {name}")
        return array

    def __getitem__(self, name: str) -> np.ndarray:
        return self.arrays[name]

    def __contains__(self, name: str) -> bool:
        return name in self.arrays


def check_fit(parts: list[tuple[str, Any]]) -> None:
    """Refuse, in one line naming the parts, a scene where a plugin needs a state array no other part provides.

    ``parts``: (``family.name``, plugin class) for the kernel, rule, driver and observables.
    """
    provided: dict[str, str] = {}
    for label, cls in parts:
        for name in getattr(cls, "provides", ()):
            provided.setdefault(name, label)
    for label, cls in parts:
        missing = [n for n in getattr(cls, "needs", ()) if n not in provided]
        if missing:
            others = "; ".join(f"{lb} provides {', '.join(getattr(c, 'provides', ())) or 'nothing'}"
                               for lb, c in parts if lb != label and not lb.startswith("observable"))
            raise ValueError(f"{label}: needs state {', '.join(map(repr, missing))}, which no other part of the "
                             f"scene provides ({others})")


def check_provided(state: "State", parts: list[tuple[str, Any]]) -> None:
    """After setup: every plugin added the state arrays it declares (a wrong declaration is a plugin bug)."""
    from .errors import PluginError

    for label, plugin in parts:
        missing = [n for n in getattr(plugin, "provides", ()) if n not in state]
        if missing:
            raise PluginError(f"{label}: declares it provides state {', '.join(map(repr, missing))} "
                              "but its setup did not add it")


def _stream_key(name: str) -> int:
    return zlib.crc32(name.encode())


class Streams:
    """Independent, named, restorable random streams derived from the run's seed.

    ``numpy(name)`` gives a :class:`numpy.random.Generator` (PCG64); ``compiled(name)`` gives the
    4-word state of the engine's xoshiro256** generator, used inside numba code. The stream of a
    given name depends only on the seed and the name, so adding a plugin does not shift the others.
    """

    def __init__(self, seed: int):
        self.seed = int(seed)
        self._numpy: dict[str, np.random.Generator] = {}
        self._compiled: dict[str, np.ndarray] = {}

    def _seq(self, name: str) -> np.random.SeedSequence:
        return np.random.SeedSequence([self.seed, _stream_key(name)])

    def numpy(self, name: str) -> np.random.Generator:
        """The numpy generator of the stream ``name`` (derived from the seed and the name)."""
        if name not in self._numpy:
            self._numpy[name] = np.random.Generator(np.random.PCG64(self._seq(name)))
        return self._numpy[name]

    def compiled(self, name: str) -> np.ndarray:
        """The 4-word state of the compiled xoshiro256** stream ``name`` (shared with compiled code)."""
        if name not in self._compiled:
            s = self._seq("compiled:" + name).generate_state(4, np.uint64)
            if not s.any():  # xoshiro's one forbidden state
                s[0] = 1
            self._compiled[name] = s
        return self._compiled[name]

    def state_dict(self) -> dict[str, Any]:
        """Every stream's state, for checkpoints."""
        return {
            "numpy": {k: g.bit_generator.state for k, g in self._numpy.items()},
            "compiled": {k: v.copy() for k, v in self._compiled.items()},
        }

    def load_state_dict(self, d: dict[str, Any]) -> None:
        """Put back every stream's state from :meth:`state_dict`."""
        for k, st in d.get("numpy", {}).items():
            self.numpy(k).bit_generator.state = st
        for k, v in d.get("compiled", {}).items():
            self.compiled(k)[:] = v


@dataclass
class Context:
    """What plugins get when a run is built."""

    shape: tuple[int, ...]
    dtype: np.dtype
    numerics: NumericsConfig
    streams: Streams
    state: State
    scene: Any = None
    lattice: Any = None
    rule: Any = None  # set by the Simulation before observables start
    driver: Any = None  # idem (the rule's setup reads whether it is time-driven)
    op: Any = None  # the kernel's operator, idem
    #: numerics.fft_threshold resolved once per run (auto / measured / a number) before the rule's
    #: setup, and stored with the run so a resume uses the same value; None: no FFT path
    fft_threshold: int | None = None
    #: called by a scheme that pauses inside a long avalanche (the exact scheme), ``watch(events,
    #: active_sites)``; True asks it to give the avalanche up (the run is being stopped). None: not watched
    watch: Any = None

    @property
    def n_sites(self) -> int:
        """Number of sites (the product of ``shape``)."""
        return int(np.prod(self.shape))
