"""The bundles the compiled loops of the schemes take: one namedtuple of arrays per scheme.

A loop gets its state and work arrays as one bundle (``*Work``: the state arrays, the kernel, the
work buffers and its counters) and the law's parameters as another (``*Law``: one float64 array per
slot), instead of some thirty positional arguments kept in step by hand with their callers. A
counter is a one-element array with a name (``w.n_active[0]``), never a numbered slot of a shared
array: the loop reads and writes it in place, so that the caller can leave for an FFT step and re-enter.

numba types a namedtuple by its class and its fields' types, and caches a function taking one across
processes like any other (``tests/test_laws.py`` counts compilations in two fresh processes). The
classes live here, at module level, so that their pickled form names an importable module. A
scheme of its own (a template outside the engine) defines its bundles the same way in its own module.
"""
from __future__ import annotations

from collections import namedtuple

import numpy as np

#: the Euler scheme (``euler_template.avalanche`` and ``drive``): state, kernel, work buffers, counters
EulerWork = namedtuple("EulerWork", [
    "sigma", "thr", "thr_arr", "active", "eps", "greal3",  # state (thr: the array or its uniform value), kernel
    "deps", "alist", "aold", "amt", "cand", "touched", "tflag", "kick_i", "kick_a",  # work buffers
    "n_active", "n_touched", "steps", "n_cand", "columns", "fft_steps", "size",  # counters of an avalanche
    "done", "call_steps", "loaded",  # counters of a segment (drive): steps done, steps of the current call, γ̇ t
])
EULER_COUNTERS = ("n_active", "n_touched", "steps", "n_cand", "columns", "fft_steps", "done", "call_steps")
EULER_SUMS = ("size", "loaded")
#: the law's parameters, one array per slot the Euler loop calls
EulerLaw = namedtuple("EulerLaw", ["onset", "offset", "relax", "renew"])

#: the event scheme (``event_template.avalanche``)
EventWork = namedtuple("EventWork", [
    "sigma", "thr", "eps", "greal3",  # state, kernel
    "cand", "amt", "touched", "tflag",  # work buffers
    "failures", "n_touched", "steps", "size",  # counters
])
EVENT_COUNTERS = ("failures", "n_touched", "steps")
EVENT_SUMS = ("size",)
EventLaw = namedtuple("EventLaw", ["unstable", "excess", "drop", "renew"])

#: the kinetic Monte Carlo scheme (``kmc_template.run``)
KmcWork = namedtuple("KmcWork", [
    "sigma", "thr", "eps", "greal3",  # state, kernel
    "rate", "rowsum", "touched", "tflag",  # work buffers: the sites' rates and their row sums
    "failures", "n_touched", "time", "size",  # counters: failures, touched sites, the clock, Σ dσ
])
KMC_COUNTERS = ("failures", "n_touched")
KMC_SUMS = ("time", "size")
KmcLaw = namedtuple("KmcLaw", ["rate", "drop", "renew"])


def counters(ints: tuple[str, ...], sums: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Fresh named counters: a one-element int64 array per name of ``ints``, float64 per name of ``sums``."""
    out = {k: np.zeros(1, np.int64) for k in ints}
    out.update({k: np.zeros(1, np.float64) for k in sums})
    return out


def law_bundle(cls, params: dict[str, np.ndarray]):
    """The law bundle ``cls`` (e.g. :data:`EulerLaw`) of a rule's ``params`` (slot → parameter array)."""
    return cls(*(params[k] for k in cls._fields))


#: the exact scheme (``exact_template.avalanche``; the method: :mod:`epframework.engine.exact`)
ExactWork = namedtuple("ExactWork", [
    "sigma", "thr", "thr_arr", "active", "eps", "greal3",  # state, kernel (run dtype)
    "g64", "g2_3", "q",  # the kernel in float64, G² with its self term 0, q_i = Σ_{j∈K, j≠i} G_ij²
    "alist", "sa", "klist", "kpos", "kc", "P", "cand", "cpos", "touched", "tflag", "amt", "deps",  # work buffers
    "m", "nk", "nc", "nt",  # sizes: active sites A, K, candidates, touched sites
    "events", "proposals", "activations", "deactivations", "syncs", "budget_syncs", "fft_syncs", "columns",
    "t", "size", "pnorm", "t_last_sync", "loaded",  # time, plastic strain, ‖P_K‖₂, last sync, γ̇ t loaded
])
EXACT_COUNTERS = ("m", "nk", "nc", "nt", "events", "proposals", "activations", "deactivations", "syncs",
                  "budget_syncs", "fft_syncs", "columns")
EXACT_SUMS = ("t", "size", "pnorm", "t_last_sync", "loaded")
#: the rates the exact scheme integrates and the renewal's parameters
ExactLaw = namedtuple("ExactLaw", ["tau_on", "tau_off", "renew"])
