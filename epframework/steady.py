"""Is a run in its steady state? Checks from what a run file (or a sweep's table) holds, and the one
line that ``ep show``, ``ep fss``, :meth:`Result.summary` and the FSS figures print when it is not.

Per run (docs/statistics.md, Steady state checked):

- ``never_yielded``: the fraction of sites whose plastic strain has not changed since the start, or since
  the end of the preparation when the run has one (``driver.quasistatic.prepare``: the state array
  ``eps_prepared``): those sites still hold the stress they started from (the cold start's bands leave
  most of a large lattice untouched for a strain of about 0.17 L in 2D). Warns when > 0 (pinned sites,
  which never yield by construction, are not counted);
- ``xmin_halves_z`` and ``stress_halves_z``: the difference between the means of the two halves of the
  measured ``x_min`` series (and of the mean stress after each measured avalanche, observable ``stress``)
  in units of its error, ``|m₂ − m₁| / √(e₁² + e₂²)`` with block-averaged errors (20 blocks per half).
  Warns when > ``Z_DRIFT`` (3: a drift beyond chance at the 0.3 % level if the errors are right);

per sweep size, besides the runs' own: the seeds' ``<x_min>`` (reduced χ² ``xmin_seed_chi2`` of
:mod:`epframework.fss`) disagreeing with p < ``P_SEEDS`` (0.01).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np


class SteadyStateWarning(UserWarning):
    """A run or a sweep size that is not in its steady state (:meth:`Result.summary`, :func:`ep.fss`)."""


#: a drift between the halves of the measurement beyond this many combined errors is a warning
Z_DRIFT = 3.0
#: seeds whose <x_min> disagree with a χ² p-value below this are a warning
P_SEEDS = 0.01
#: blocks per half of a series for its error
BLOCKS = 20


def halves_z(x: np.ndarray) -> float:
    """``|m₂ − m₁| / √(e₁² + e₂²)`` for the two halves of the series ``x`` (block-averaged errors, ``BLOCKS``
    blocks per half); NaN for fewer than ``2 × BLOCKS`` values or a constant series."""
    x = np.asarray(x, dtype=np.float64)
    n = x.size // (2 * BLOCKS) * BLOCKS
    if n < BLOCKS:
        return float("nan")
    a = x[:n].reshape(BLOCKS, -1).mean(axis=1)
    b = x[x.size - n:].reshape(BLOCKS, -1).mean(axis=1)
    err = math.sqrt((a.var(ddof=1) + b.var(ddof=1)) / BLOCKS)
    if not err > 0.0:
        return float("nan")
    return abs(float(b.mean() - a.mean())) / err


def never_yielded(eps: np.ndarray, eps_prepared: np.ndarray | None = None, pinned: int = 0) -> float:
    """Fraction of the free sites whose plastic strain equals its value at the start (0) or at the end of the
    preparation (``eps_prepared``)."""
    eps = np.asarray(eps)
    ref = 0.0 if eps_prepared is None else np.asarray(eps_prepared)
    same = int(np.count_nonzero(eps == ref)) - int(pinned)
    return max(same, 0) / max(eps.size - int(pinned), 1)


def run_checks(f: Any, inputs: dict[str, Any] | None = None) -> dict[str, Any]:
    """The steady-state checks of one open run file (h5py.File): ``never_yielded`` (with ``since``:
    ``start`` or ``preparation``), ``xmin_halves_z``, ``stress_halves_z`` (NaN where the run lacks the
    series) and ``warning`` (one line, or None). ``inputs``: what the run's observables give by role
    (``epframework.fss.fss_inputs``: the ``x_min`` series ``FSS_XMIN`` and the measured stresses
    ``FSS_STRESS``); the core reads no observable's datasets itself."""
    import json

    from .interfaces import FSS_STRESS, FSS_XMIN

    inputs = inputs or {}

    out: dict[str, Any] = {"never_yielded": float("nan"), "since": "start", "xmin_halves_z": float("nan"),
                           "stress_halves_z": float("nan")}
    st = f["checkpoint/state"] if "checkpoint/state" in f else None
    if st is not None and "eps" in st:
        prepared = st["eps_prepared"][()] if "eps_prepared" in st else None
        pinned = 0
        if "threshold" in st:
            pinned = int(np.count_nonzero(np.isposinf(st["threshold"][()])))
        out["never_yielded"] = never_yielded(st["eps"][()], prepared, pinned)
        out["since"] = "preparation" if prepared is not None else "start"
    if FSS_XMIN in inputs:
        out["xmin_halves_z"] = halves_z(np.asarray(inputs[FSS_XMIN], dtype=np.float64))
    if FSS_STRESS in inputs:
        out["stress_halves_z"] = halves_z(np.asarray(inputs[FSS_STRESS], dtype=np.float64))
    try:
        driver = json.loads(f.attrs["scene"])["driver"]["name"]
    except (KeyError, ValueError):
        driver = ""
    out["warning"] = warning_line(out) if driver in ("quasistatic", "extremal") else None
    return out


#: what to do about a run that is not in its steady state: the preparation by flow shortens the 2D transient, not
#: the 3D one (docs/paper_results.md, The prepared steady state)
HINT = (" (lengthen driver.transient_strain or set driver.transient_all_yielded; in 2D, driver.prepare shortens "
        "the transient; docs/statistics.md)")


def warning_line(c: dict[str, Any], where: str = "") -> str | None:
    """One line naming every failed check of ``c`` (keys as :func:`run_checks` and, for a sweep size,
    ``xmin_seed_chi2`` with ``seeds``), or None when every check passes."""
    bad = []
    ny = c.get("never_yielded", float("nan"))
    if isinstance(ny, float) and ny > 0.0:
        bad.append(f"{100 * ny:.3g}% of the sites never yielded" +
                   (" since the preparation" if c.get("since") == "preparation" else ""))
    for key, what in (("xmin_halves_z", "<x_min>"), ("stress_halves_z", "the stress")):
        z = c.get(key, float("nan"))
        if isinstance(z, float) and z > Z_DRIFT:
            bad.append(f"{what} drifts between the halves of the measurement by {z:.1f} errors")
    chi2, seeds = c.get("xmin_seed_chi2", float("nan")), int(c.get("seeds", 0))
    if seeds >= 2 and isinstance(chi2, float) and math.isfinite(chi2):
        from scipy.stats import chi2 as chi2_dist

        p = float(chi2_dist.sf(chi2 * (seeds - 1), seeds - 1))
        if p < P_SEEDS:
            bad.append(f"the seeds' <x_min> disagree (χ²/dof = {chi2:.3g}, p = {p:.2g})")
    if not bad:
        return None
    return f"warning: {where}not in its steady state: " + "; ".join(bad) + \
        HINT


def table_warning(table: dict[str, Any]) -> str | None:
    """One line for a sweep table (:func:`epframework.fss.sweep_table`): the sizes that fail a check, each with
    what fails (the largest never-yielded fraction and drifts of ``<x_min>`` and of the stress between the halves
    of a seed's measurement over its seeds, the seeds' χ²)."""
    parts = []
    for s in table.get("sizes", []):
        line = warning_line({"never_yielded": s.get("never_yielded_max", float("nan")),
                             "since": s.get("never_yielded_since", "start"),
                             "xmin_halves_z": s.get("xmin_halves_z_max", float("nan")),
                             "stress_halves_z": s.get("stress_halves_z_max", float("nan")),
                             "xmin_seed_chi2": s.get("xmin_seed_chi2", float("nan")), "seeds": s.get("seeds", 0)})
        if line:
            what = line.split("steady state: ", 1)[1].split(" (lengthen", 1)[0]
            parts.append(f"{'x'.join(map(str, s['shape']))} ({what})")
    if not parts:
        return None
    return ("warning: not in the steady state at " + ", ".join(parts) +
            HINT)
