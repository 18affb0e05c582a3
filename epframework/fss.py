"""Finite-size-scaling analysis of a sweep (the paper's figs. 6–12): ``<x_min>``, the plateau ``P0``,
``P(<x_min>)``, θ, and their scaling with N, with error bars.

Definitions (per run, from the stored histogram and series):

- ``xmin``: mean of ``x_min`` with its block-averaged sem;
- ``P0``: the density of ``x_i`` pooled over ``x ∈ [p0_window[0], p0_window[1]] × <x_min>`` (the plateau
  lies below ``<x_min>``; default 0.05–0.5);
- ``P_xmin``: the density pooled over ``x ∈ [<x_min>/√2, √2 <x_min>]``;
- ``theta``: slope of ``log P`` against ``log x`` over ``theta_range`` (default ``[10 <x_min>, 0.1]``);
- ``never_yielded``: the fraction of sites whose plastic strain is exactly 0 at the end of the run (they
  never yielded: that part of the lattice still holds its initial stress); per size the largest over
  seeds, ``never_yielded_max``; a steady state needs it to be 0;
- ``plane_share``: the largest share over the axes of the final plastic strain's variance carried by its
  means over planes (:func:`epframework.analysis.plane_share`): near 1 when the plastic strain sits in
  bands of whole planes (or lines in 2D), the slip that a kernel's soft modes allow; per size
  ``plane_share_max``. Not a test of the steady state: the plastic strain's components on the soft
  modes feel no restoring stress, so they wander freely and, in a long run of a kernel with soft modes
  (the Eshelby kernels), come to carry most of its variance (0.95 and 0.99 at L = 128 and 256 in 2D); kernels
  without soft modes stay near the ``1/L^(d−1)`` of independent sites;
- ``xmin_drift``: (mean of the last 3 − mean of the first 3 of 10 blocks of ``x_min``) / ``<x_min>``;
  per size ``xmin_drift_max`` and ``xmin_seed_chi2``, the reduced χ² of the seeds' ``<x_min>`` about
  their mean: values ≫ 1 say the seeds disagree beyond their error bars (transient not over);
- ``xmin_halves_z``, ``stress_halves_z``: the difference between the two halves of a run's measurement of
  ``x_min`` and of the stress, in errors (:func:`epframework.steady.halves_z`); per size the largest over
  seeds, ``xmin_halves_z_max`` and ``stress_halves_z_max`` (``ep fss`` warns above 3);
- ``theta_w`` (with ``theta_w_err``, ``theta_w_window``, ``theta_w_x_c``, ``theta_w_chi2`` and the whole
  table ``theta_w_windows``): θ of the seeds' pooled ``P(x)`` (errors ``P_err``) from the widest window above the plateau
  crossover that a straight line fits (:func:`epframework.analysis.theta_windows`); the error of each
  bin is the larger of the spread between the seeds' densities (std/√n, at least 2 seeds) and the
  pooled Poisson error (alone with one seed, which is too small for correlated snapshots);
- runs are pooled only when their stored scenes agree in every value but the seed (and the output
  section and ``driver.avalanches``, the length of the measurement): runs that differ otherwise are
  refused, or tabulated as separate series with ``by``. The scheme counts by the dynamics it runs: ``exact`` and ``local`` (and ``auto`` where it resolves to them)
  are one dynamics, whose runs pool, and the ``numerics.dt`` they ignore does not count;
- per size, values are averaged over seeds; the error is the spread between seeds (std/√n) when there
  are at least 2, else the single run's error (block sem for ``x_min``, Poisson for the densities —
  a lower bound, see docs/statistics.md).
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .analysis import block_means, block_sem, fit_power_law, fit_tau_mle, plane_share
from .interfaces import FSS_HISTOGRAM, FSS_SIZES, FSS_STRESS, FSS_XMIN, Observable
from .steady import halves_z
from .storage import read_run, read_run_checked


def _window(edges: np.ndarray, counts: np.ndarray, samples: float, lo: float, hi: float) -> tuple[float, float]:
    """Pooled density over the bins whose geometric centre lies in [lo, hi], with its Poisson error."""
    centre = np.sqrt(edges[:-1] * edges[1:])
    sel = (centre >= lo) & (centre <= hi)
    if not sel.any():
        return float("nan"), float("nan")
    c = float(counts[sel].sum())
    w = float((edges[1:] - edges[:-1])[sel].sum())
    return c / (samples * w), math.sqrt(max(c, 1.0)) / (samples * w)


RECORD_FORMAT = "epframework-run-record-1"
RECORD_SUFFIX = ".run.json"


def observable_classes(scene: dict[str, Any], labels: Any = (), registry: Any = None) -> dict[str, type[Observable]]:
    """The observable classes of a run by group label, in scene order: the stored scene's (a dict)
    ``observables`` entries, then any of ``labels`` (the groups of a file or record) that no entry
    names, read by the plugin of that name (the default label). Plugins not installed (in ``registry``,
    default the process-wide one) are left out."""
    from .config import observable_label
    from .registry import get_registry

    plugins: dict[str, Any] = (registry or get_registry()).plugins("observable")  # Observable subclasses
    out: dict[str, type[Observable]] = {}
    entries = scene.get("observables") if isinstance(scene, dict) else None
    for entry in entries if isinstance(entries, list) else []:
        if isinstance(entry, dict) and entry.get("name") in plugins:
            out.setdefault(observable_label(entry), plugins[entry["name"]])
    for label in labels:
        if label not in out and label in plugins:
            out[label] = plugins[label]
    return out


def fss_inputs(groups: Any, classes: dict[str, type[Observable]]) -> dict[str, Any]:
    """What the analysis takes from a run's observables (``Observable.fss_inputs``, by role), each role
    from the first observable in scene order that gives it. ``groups``: label → the stored group, a
    record's copy of it, or several runs' merge."""
    out: dict[str, Any] = {}
    for label, cls in classes.items():
        if label in groups:
            for role, value in cls.fss_inputs(groups[label]).items():
                out.setdefault(role, value)
    return out


def run_record(path: str | Path) -> dict[str, Any]:
    """What the table needs of one complete run file, small enough to keep in a repository: the scene, the
    ``x_min`` mean, block sem and drift, the never-yielded fraction and plane share of the final plastic
    strain, the run time, and the datasets the observables pool over seeds (``Observable.pooled``: the
    histogram and the avalanche sizes of the built-in ones). A campaign run over several sessions or
    machines keeps these (:func:`save_records`, one ``*.run.json`` per run) instead of the ``.h5`` files;
    :func:`sweep_table` reads either, and gives the same table from the records as from the run files."""
    with read_run_checked(path) as f:
        scene = str(f.attrs["scene"])
        groups = f["observables"] if "observables" in f else {}
        classes = observable_classes(json.loads(scene), list(groups))
        x = np.asarray(fss_inputs(groups, classes)[FSS_XMIN], dtype=np.float64)
        obs = {}
        for label, cls in classes.items():
            kept = {k: np.asarray(groups[label][k][()]) for k in cls.pooled if label in groups and k in groups[label]}
            if kept:
                obs[label] = kept
        eps = f["checkpoint/state/eps"][()] if "checkpoint/state/eps" in f else None
        # a prepared run (driver.quasistatic.prepare): the sites that have not yielded since the preparation
        prepared = f["checkpoint/state/eps_prepared"][()] if "checkpoint/state/eps_prepared" in f else None
        wall = float(f["checkpoint"].attrs.get("wall_s", np.nan)) if "checkpoint" in f else float("nan")
        counters = json.loads(f["checkpoint"].attrs["counters"]) if "checkpoint" in f else {}
        stress = float("nan"), float("nan")  # the flow stress: mean stress after the measured avalanches
        sig = np.asarray(fss_inputs(groups, classes).get(FSS_STRESS, ()), dtype=np.float64)
        stress_z = float("nan")
        if sig.size:
            stress = float(sig.mean()), block_sem(sig)
            stress_z = halves_z(sig)
    shape = json.loads(scene)["lattice"]["shape"]
    # sites whose plastic strain is still exactly zero at the end: they never yielded, so the run has not
    # forgotten its initial state there (plastic strain that stays in bands of the kernel's soft
    # directions leaves most of a large lattice untouched after a few units of strain)
    never = float(np.mean(eps == (0.0 if prepared is None else prepared))) if eps is not None and eps.size \
        else float("nan")
    planes = plane_share(np.reshape(eps, shape)) if eps is not None and eps.size == int(np.prod(shape)) else float("nan")
    blocks = np.array(block_means(x, 10))
    drift = float((blocks[-3:].mean() - blocks[:3].mean()) / x.mean()) if blocks.size == 10 else float("nan")
    return {"format": RECORD_FORMAT, "source": Path(path).name, "scene": scene, "wall_s": wall,
            "avalanches": int(x.size), "xmin": float(x.mean()), "xmin_err": block_sem(x), "xmin_drift": drift,
            "never_yielded": never, "plane_share": planes, "observables": obs,
            "never_yielded_since": "start" if prepared is None else "preparation", "xmin_halves_z": halves_z(x),
            "stress_mean": stress[0], "stress_err": stress[1], "stress_halves_z": stress_z,
            "eps_cv": float(np.std(eps) / np.mean(eps)) if eps is not None and eps.size and np.mean(eps) > 0
            else float("nan"),
            "strain": float(counters.get("strain", np.nan)), "prepare_strain": counters.get("prepare_strain"),
            "steady_strain": counters.get("steady_strain")}


def _check_inputs(inputs: dict[str, Any]) -> None:
    """Raise ``ValueError`` unless the pooled roles of a record are lists of numbers that fit."""
    if FSS_HISTOGRAM not in inputs:
        raise ValueError("no observable of the record gives the histogram of x")
    edges, counts, samples = (np.asarray(a) for a in inputs[FSS_HISTOGRAM])
    arrays = {"histogram edges": edges, "histogram counts": counts, "histogram samples": samples}
    if FSS_SIZES in inputs:
        arrays["avalanche sizes"] = np.asarray(inputs[FSS_SIZES])
    for k, v in arrays.items():
        if v.dtype.kind not in "iuf" or v.ndim != 1:
            raise ValueError(f"{k} is not a list of numbers")
    if samples.size == 0 or edges.size != counts.size + 1:
        raise ValueError("the histogram needs samples and one more edge than counts")
    if not (np.all(np.isfinite(samples)) and float(samples.reshape(-1)[0]) > 0):
        raise ValueError(f"the histogram's samples {samples.tolist()} is not a positive number")
    if not (np.all(np.isfinite(counts)) and np.all(counts >= 0)):
        raise ValueError("the histogram counts are not finite numbers ≥ 0")
    if not (np.all(np.isfinite(edges)) and np.all(np.diff(edges) > 0)):
        raise ValueError("the histogram edges are not finite and increasing")
    if FSS_SIZES in inputs:
        sizes = np.asarray(inputs[FSS_SIZES], float)
        if not (np.all(np.isfinite(sizes)) and np.all(sizes >= 0)):
            raise ValueError("the avalanche sizes are not finite numbers ≥ 0")


def write_record(record: dict[str, Any], path: str | Path) -> None:
    """Write a run record as strict JSON (``null`` for a missing number), atomically."""
    import os

    from .errors import RunError
    from .storage import describe_oserror

    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(json.dumps(strict_json(record), allow_nan=False))
        os.replace(tmp, path)
    except OSError as e:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        raise RunError(f"{path}: cannot write the run record: {describe_oserror(e)}") from None


def read_record(path: str | Path) -> dict[str, Any]:
    """A run record written by :func:`write_record`, or one ``RunError`` saying what is wrong with it."""
    from .errors import RunError

    try:
        r = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise RunError(f"{path}: not a readable run record ({' '.join(str(e).split())})") from None
    if not isinstance(r, dict) or r.get("format") != RECORD_FORMAT:
        raise RunError(f"{path}: not an epframework run record (format is not {RECORD_FORMAT})")
    try:
        obs = {label: {k: np.asarray(v) for k, v in g.items()} for label, g in r["observables"].items()}
        scene = json.loads(str(r["scene"]))
        _check_inputs(fss_inputs(obs, observable_classes(scene, list(obs))))
        aval = r["avalanches"]
        if type(aval) is not int or not 0 < aval < 2**63:
            raise ValueError(f"avalanches {aval!r} is not a positive integer")
        out = {**r, "observables": obs, "scene": str(r["scene"]), "avalanches": aval}
        for k in ("wall_s", "xmin", "xmin_err", "xmin_drift", "never_yielded", "plane_share"):
            if r[k] is not None and (isinstance(r[k], bool) or not isinstance(r[k], (int, float))):
                raise ValueError(f"{k} {r[k]!r} is not a number")
            out[k] = float("nan") if r[k] is None else float(r[k])
        if not (math.isfinite(out["xmin"]) and out["xmin"] > 0):
            raise ValueError(f"xmin {r['xmin']!r} is not a finite positive number")
        if not (math.isfinite(out["xmin_err"]) and out["xmin_err"] >= 0):
            raise ValueError(f"xmin_err {r['xmin_err']!r} is not a finite number ≥ 0")
        for k in ("xmin_halves_z", "stress_halves_z"):  # records written before these checks lack them
            z = r.get(k)
            if z is not None and (isinstance(z, bool) or not isinstance(z, (int, float))):
                raise ValueError(f"{k} {z!r} is not a number")
            out[k] = float("nan") if z is None else float(z)
        out["never_yielded_since"] = str(r.get("never_yielded_since", "start"))
        shape, seed = scene["lattice"]["shape"], scene["seed"]
        if not (isinstance(shape, list) and shape and all(type(n) is int and n > 0 for n in shape)):
            raise ValueError(f"lattice.shape {shape!r} is not a list of positive integers")
        if type(seed) is not int or seed < 0:
            raise ValueError(f"seed {seed!r} is not an integer ≥ 0")
    except Exception as e:  # noqa: BLE001 - any missing or mistyped field: one line
        raise RunError(f"{path}: malformed run record ({type(e).__name__}: {' '.join(str(e).split())})") from None
    return out


def save_records(directory: str | Path, out: str | Path, skipped: list[str] | None = None) -> list[Path]:
    """Write the record of every complete run file of ``directory`` to ``out`` (``NAME.run.json`` for
    ``NAME.h5``), replacing an older record of the same run; returns the paths written."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for r in collect_runs(directory, [] if skipped is None else skipped):
        if r["record"] is None:
            dest = out / (Path(r["path"]).stem + RECORD_SUFFIX)
            write_record(run_record(r["path"]), dest)
            written.append(dest)
    return written


def run_metrics(run: str | Path | dict[str, Any], p0_window: tuple[float, float] = (0.05, 0.5),
                theta_range: tuple[float, float] | None = None) -> dict[str, Any]:
    """The metrics of one run (definitions in the module docstring): a run file, or its record
    (:func:`run_record`)."""
    rec = run if isinstance(run, dict) else run_record(run)
    scene = json.loads(rec["scene"])
    shape = scene["lattice"]["shape"]
    inputs = fss_inputs(rec["observables"], observable_classes(scene, list(rec["observables"])))
    edges, counts, samples = _histogram(inputs[FSS_HISTOGRAM])
    sizes = np.asarray(inputs[FSS_SIZES], float) if FSS_SIZES in inputs else np.zeros(0)
    xm = rec["xmin"]
    p0, p0e = _window(edges, counts, samples, p0_window[0] * xm, p0_window[1] * xm)
    px, pxe = _window(edges, counts, samples, xm / math.sqrt(2), xm * math.sqrt(2))
    lo, hi = theta_range or (10 * xm, 0.1)
    centre = np.sqrt(edges[:-1] * edges[1:])
    dens = counts / (samples * np.diff(edges))
    sel = (centre >= lo) & (centre <= hi) & (counts > 0)
    theta = theta_err = float("nan")
    if sel.sum() >= 3:
        theta, theta_err = fit_power_law(centre[sel], dens[sel], np.sqrt(counts[sel]) / (samples * np.diff(edges)[sel]))
    return {"path": str(run) if not isinstance(run, dict) else rec["source"], "shape": shape,
            "N": int(np.prod(shape)), "seed": scene["seed"], "xmin_drift": rec["xmin_drift"],
            "never_yielded": rec["never_yielded"], "plane_share": rec["plane_share"],
            "never_yielded_since": rec.get("never_yielded_since", "start"),
            "xmin_halves_z": rec.get("xmin_halves_z", float("nan")),
            "stress_halves_z": rec.get("stress_halves_z", float("nan")), "avalanches": rec["avalanches"], "xmin": xm, "xmin_err": rec["xmin_err"], "P0": p0, "P0_err": p0e,
            "P_xmin": px, "P_xmin_err": pxe, "theta": theta, "theta_err": theta_err,
            "theta_range": [lo, hi], "x": centre.tolist(), "P": dens.tolist(),
            "S_mean": float(sizes.mean()) if sizes.size else float("nan"),
            "S_mean_err": block_sem(sizes) if sizes.size else float("nan"),
            "S_c": float((sizes**2).mean() / sizes.mean()) if sizes.size else float("nan"), "_sizes": sizes,
            "_record": rec}


def _histogram(h: tuple[Any, Any, Any]) -> tuple[np.ndarray, np.ndarray, float]:
    """The role ``FSS_HISTOGRAM`` as (edges, counts, number of values counted)."""
    edges, counts, samples = h
    return np.asarray(edges, float), np.asarray(counts), float(np.asarray(samples).reshape(-1)[0])


def size_distribution(sizes: np.ndarray, per_decade: int = 8) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Log-binned density P(S) of avalanche sizes: bin centres, density, Poisson error."""
    sizes = sizes[sizes > 0]
    lo, hi = np.log10(sizes.min()), np.log10(sizes.max())
    edges = np.logspace(lo, hi + 1e-9, max(2, int(np.ceil((hi - lo) * per_decade))) + 1)
    c, _ = np.histogram(sizes, edges)
    w = np.diff(edges) * sizes.size
    return np.sqrt(edges[:-1] * edges[1:]), c / w, np.sqrt(np.maximum(c, 1)) / w


def avalanche_exponents(sizes_by_n: list[tuple[int, int, np.ndarray]], s_lo: float | None = None,
                        bootstrap: int = 20) -> dict[str, Any]:
    """Compute τ, d_f and the relation ``d α = d − d_f (2 − τ)`` from the avalanche sizes.

    ``sizes_by_n``: (N, d, pooled sizes) per lattice size. The cutoff ``S_c = <S²>/<S>`` scales as
    ``L^{d_f}`` (L = N^{1/d}); τ is the maximum-likelihood exponent of the sizes of the largest lattice
    (``epframework.analysis.fit_tau_mle``: continuous power law truncated to ``[s_min, S_c/2]``, ``s_min``
    chosen by the Kolmogorov–Smirnov distance unless ``s_lo`` fixes it, error from ``bootstrap``
    resamples that repeat the choice of ``s_min``; ``tau_range`` is the window used); α from ``<S> ~ N^{1−α}`` (the identity ``<x_min> = κ<S>/N``). The relation's two sides are
    then compared: ``d − d_f (2 − τ)`` against ``d α``.
    """
    out: dict[str, Any] = {}
    if len(sizes_by_n) < 2 or any(s.size < 10 for _, _, s in sizes_by_n):
        return out
    n = np.array([a for a, _, _ in sizes_by_n], float)
    d = sizes_by_n[-1][1]
    L = n ** (1.0 / d)
    sc = np.array([(s**2).mean() / s.mean() for _, _, s in sizes_by_n])
    sm = np.array([s.mean() for _, _, s in sizes_by_n])
    smerr = np.array([block_sem(s) for _, _, s in sizes_by_n])
    df, dferr = fit_power_law(L, sc)
    one_minus_alpha, oma_err = fit_power_law(n, sm, smerr)
    x, p, e = size_distribution(sizes_by_n[-1][2])
    tau = tau_err = float("nan")
    tau_fit: dict[str, Any] = {"s_min": float("nan"), "n": 0, "ks": float("nan"), "tau_err_fisher": float("nan")}
    try:
        tau_fit = fit_tau_mle(sizes_by_n[-1][2], s_min=s_lo, s_max=float(sc[-1] / 2), bootstrap=bootstrap)
        tau, tau_err = tau_fit["tau"], tau_fit["tau_err"]
    except ValueError:
        pass  # too few sizes below S_c/2: τ stays NaN
    alpha = 1.0 - one_minus_alpha
    out = {"d_f": df, "d_f_err": dferr, "tau": tau, "tau_err": tau_err, "tau_range": [tau_fit["s_min"], float(sc[-1] / 2)],
           "tau_method": "mle", "tau_n": tau_fit["n"], "tau_ks": tau_fit["ks"], "tau_err_fisher": tau_fit["tau_err_fisher"],
           "alpha_from_S": alpha, "alpha_from_S_err": oma_err, "d": d,
           "d_alpha": d * alpha, "d_minus_df_2_minus_tau": d - df * (2 - tau),
           "relation_err": float(math.hypot(dferr * (2 - tau), df * tau_err)) if np.isfinite(tau) else float("nan"),
           "P_S": {"S": x.tolist(), "P": p.tolist()}}
    return out


def _combine(vals: list[float], errs: list[float]) -> tuple[float, float]:
    v = np.asarray(vals, float)
    if v.size >= 2:
        return float(v.mean()), float(v.std(ddof=1) / math.sqrt(v.size))
    return float(v[0]), float(errs[0])


# ----------------------------------------------------------------------------- which runs pool together
# never a reason to keep runs apart: the measurement's length is not a parameter of the physics (runs of the
# same scene measured for different numbers of avalanches pool, each weighing by its own statistics)
NOT_PARAMETERS = ("seed", "description", "output", "driver.avalanches")
FSS_AXIS = "lattice.shape"  # the axis of the table: one row per shape


def flatten(d: Any, prefix: str = "") -> dict[str, Any]:
    """A stored scene as ``{dotted.key: value}``; lists of plain values stay one value (as tuples)."""
    if isinstance(d, dict):
        out: dict[str, Any] = {}
        for k, v in d.items():
            out.update(flatten(v, f"{prefix}{k}."))
        return out
    if isinstance(d, list) and any(isinstance(x, (dict, list)) for x in d):
        out = {}
        for i, v in enumerate(d):
            out.update(flatten(v, f"{prefix}{i}."))
        return out
    return {prefix[:-1]: tuple(d) if isinstance(d, list) else d}


def _parameter(key: str) -> bool:
    return not any(key == p or key.startswith(p + ".") for p in NOT_PARAMETERS)


def _pooling_keys(scene: dict[str, Any], model: Any = None) -> dict[str, Any]:
    """The scene's values that keep runs apart (:func:`split_series`), as ``{dotted.key: value}``: every value
    but :data:`NOT_PARAMETERS`, with ``numerics.scheme`` as the dynamics it runs, ``auto`` resolved
    (:func:`epframework.engine.resolve.same_dynamics`: ``local`` runs the ``exact`` scheme's dynamics with
    other work), and without ``numerics.dt`` when that scheme integrates in continuous time (it ignores dt).
    ``model`` is the scene validated (:func:`_normalized`); a scene that today's plugins cannot validate
    (``None``) keeps its values as stored."""
    flat = {k: v for k, v in flatten(scene).items() if _parameter(k)}
    if model is None:
        return flat
    try:
        from .config import resolved_scheme
        from .engine.resolve import same_dynamics
        from .registry import get_registry

        reg = get_registry()
        family = getattr(reg.get("rule", model.rule.name), "law_family_of", None)
        if family is None:
            return flat
        name = same_dynamics(resolved_scheme(model, reg), family(model.rule))
    except Exception:  # noqa: BLE001 - a law that cannot be built from the stored scene: its stored values only
        return flat
    flat["numerics.scheme"] = name
    if name != "euler":  # the schemes without a time step (exact, and local with it)
        flat.pop("numerics.dt", None)
    return flat


def _normalized(text: str) -> tuple[dict[str, Any], Any]:
    """The stored scene through today's models, so that keys added since (at their defaults) do not
    make an old run differ from a new one, and the validated scene (``None`` when today's plugins
    refuse it: the stored scene as it is)."""
    from .config import stored_defaults, validate_scene
    from .errors import SceneError

    stored = stored_defaults(json.loads(text))
    try:
        model = validate_scene(stored)
    except SceneError:
        return stored, None
    return json.loads(model.to_json()), model


def _normalized_scene(text: str) -> dict[str, Any]:
    """:func:`_normalized`'s scene alone."""
    return _normalized(text)[0]


def _checksum_problem(f: Any) -> str:
    """Why a complete run file cannot be trusted ('' when it can): its checkpoint's checksum covers every
    dataset and the stored scene, so an edited file (a shape changed from [16, 16] to [12, 12] would be
    tabulated at N = 144) no longer matches it. Files of the format before checksums pass (they cannot be
    verified, as on resume)."""
    from .checkpoint import CHECKPOINT_FORMAT, digest, text

    if "checkpoint" not in f:
        return "no checkpoint (not a run file written by ep run)"
    g = f["checkpoint"]
    if text(g.attrs.get("format", "")) != CHECKPOINT_FORMAT:
        return ""
    want = text(g.attrs.get("sha256", ""))
    if not want:
        return "no checksum"
    if digest(g) != want:
        return "does not match its checksum (corrupted or edited after it was written)"
    return ""


def _unique_runs(runs: list[dict[str, Any]], skipped: list[str]) -> list[dict[str, Any]]:
    """The runs with one entry per scene and seed: a second file of the same scene and seed (a copied
    ``.h5``, a record renamed beside its run) is the same run, not another seed, and is left out in one line.
    So is one that differs only by measuring fewer avalanches (``driver.avalanches``: the same trajectory, cut
    shorter, as a run before it was lengthened): the longer one is kept, for its avalanches include the other's."""
    def measured(r: dict[str, Any]) -> int:
        n = (r["scene"].get("driver") or {}).get("avalanches") if isinstance(r["scene"].get("driver"), dict) else None
        return n if isinstance(n, int) and not isinstance(n, bool) else 0

    def same_run(r: dict[str, Any]) -> str:
        d = dict(r["scene"])
        if isinstance(d.get("driver"), dict):
            d["driver"] = {k: v for k, v in d["driver"].items() if k != "avalanches"}
        return json.dumps(d, sort_keys=True)

    kept: dict[str, dict[str, Any]] = {}
    for r in runs:
        key = same_run(r)
        other = kept.get(key)
        if other is None:
            kept[key] = r
            continue
        if measured(r) == measured(other):
            skipped.append(f"{r['path']}: the same scene and seed as {other['path']} (a copy of one run, not "
                           f"another seed), skipped")
            continue
        short, long_ = sorted((r, other), key=measured)
        skipped.append(f"{short['path']}: the same run as {long_['path']} measured for fewer avalanches "
                       f"({measured(short)} of {measured(long_)}: its avalanches are the other's first), skipped")
        kept[key] = long_
    return [r for r in runs if kept[same_run(r)] is r]  # in the directory's order


def collect_runs(directory: str | Path, skipped: list[str]) -> list[dict[str, Any]]:
    """The complete run files (``*.h5``) and run records (``*.run.json``, :func:`run_record`) of a directory
    with their flattened scenes; every other ``*.h5`` (an interrupted run, a file that is not a run, one
    without the observables the analysis needs), a record that cannot be read, and a record whose run
    file is in the directory too (it would count twice) is left out with one line in ``skipped``."""
    from .errors import RunError

    directory = Path(directory)
    if not directory.is_dir():
        raise RunError(f"{directory}: no such directory")
    out = []
    for p in sorted(directory.glob("*.h5")):
        try:
            with read_run(p) as f:
                if not bool(f.attrs.get("complete", False)):
                    aval = int(f["checkpoint"].attrs.get("avalanches", 0)) if "checkpoint" in f else 0
                    skipped.append(f"{p}: incomplete run (checkpoint at avalanche {aval}), skipped; "
                                   f"continue it with: ep run --resume {p}")
                    continue
                why = _checksum_problem(f)
                if why:
                    skipped.append(f"{p}: {why}, skipped")
                    continue
                groups = f["observables"] if "observables" in f else {}
                inputs = fss_inputs(groups, observable_classes(json.loads(f.attrs["scene"]), list(groups)))
                missing = [what for role, what in ((FSS_XMIN, "x_min series"), (FSS_HISTOGRAM, "histogram of x"))
                           if role not in inputs]
                if missing:
                    skipped.append(f"{p}: has no {' and no '.join(missing)} (none of its observables gives it; "
                                   "the built-in ones: xmin, distance_histogram), skipped")
                    continue
                scene, model = _normalized(f.attrs["scene"])
        except Exception as e:  # noqa: BLE001 - any malformed file: one line, and the others still count
            skipped.append(f"{p}: unreadable ({' '.join(str(e).split()) or type(e).__name__}), skipped")
            continue
        out.append({"path": p, "scene": scene, "flat": _pooling_keys(scene, model), "record": None})
    for p in sorted(directory.glob("*" + RECORD_SUFFIX)):
        if (directory / (p.name[: -len(RECORD_SUFFIX)] + ".h5")).exists():
            skipped.append(f"{p}: a record of {p.name[: -len(RECORD_SUFFIX)]}.h5, which is here too, skipped")
            continue
        try:
            rec = read_record(p)
            scene, model = _normalized(rec["scene"])
        except Exception as e:  # noqa: BLE001 - as above
            skipped.append(f"{' '.join(str(e).split()) or type(e).__name__}, skipped")
            continue
        out.append({"path": p, "scene": scene, "flat": _pooling_keys(scene, model), "record": rec})
    out = _unique_runs(out, skipped)
    if not out:
        why = f" ({len(skipped)} skipped: {skipped[0]}{' ...' if len(skipped) > 1 else ''})" if skipped else ""
        raise RunError(f"{directory}: no complete run files{why}")
    return out


def split_series(runs: list[dict[str, Any]], by: tuple[str, ...] = ()) -> list[tuple[dict[str, Any], list[dict]]]:
    """Runs grouped into series: equal in every scene value except :data:`NOT_PARAMETERS` (the seed, the
    output section, the number of measured avalanches), the lattice shape (the table's axis) and the ``by``
    keys, one series per combination of those. Runs that differ in any other key are refused in one line
    naming the keys."""
    from .errors import RunError

    keys = set().union(*(r["flat"] for r in runs))
    for k in by:
        if k not in keys:
            near = sorted(x for x in keys if x.endswith("." + k.split(".")[-1]) or x == k.split(".")[-1])
            hint = f" (did you mean {', '.join(near)}?)" if near else ""
            raise RunError(f"--by {k}: no run has this scene key{hint}")
    missing = object()
    differ = sorted(k for k in keys if k != FSS_AXIS and k not in by
                    and len({repr(r["flat"].get(k, missing)) for r in runs}) > 1)
    if differ:
        vals = "; ".join(f"{k} = {', '.join(sorted({repr(r['flat'].get(k)) for r in runs}))}" for k in differ[:4])
        more = f" and {len(differ) - 4} more" if len(differ) > 4 else ""
        raise RunError(f"runs differ in {', '.join(differ)} ({vals}{more}): refusing to pool them; tabulate them "
                       f"as separate series with {' '.join('--by ' + k for k in differ)}, or keep them in separate "
                       "directories")
    groups: dict[tuple, list[dict]] = {}
    for r in runs:
        groups.setdefault(tuple(repr(r["flat"].get(k)) for k in by), []).append(r)
    out = []
    for _, rs in sorted(groups.items()):
        values = {k: rs[0]["flat"].get(k) for k in by}
        out.append(({k: list(v) if isinstance(v, tuple) else v for k, v in values.items()}, rs))
    return out


def _pooled(records: list[dict[str, Any]]) -> dict[str, Any]:
    """The roles of ``Observable.fss_inputs`` of the seeds pooled: the ``pooled`` datasets of each
    observable that every record has, combined by its plugin's ``Observable.merge`` (the built-ins:
    histogram counts added, avalanche sizes concatenated)."""
    scene = json.loads(records[0]["scene"])
    classes = observable_classes(scene, list(records[0]["observables"]))
    merged = {label: cls.merge([r["observables"][label] for r in records]) for label, cls in classes.items()
              if cls.pooled and all(label in r["observables"] for r in records)}
    return fss_inputs(merged, classes)


def sweep_table(directory: str | Path, by: tuple[str, ...] = (), skipped: list[str] | None = None,
                **kw: Any) -> dict[str, Any]:
    """Metrics of the complete runs of a sweep directory, one row per lattice shape, with power-law fits
    in N. Runs are pooled only when every scene value but the seed is equal (see :func:`split_series`);
    with ``by`` the table is given per series: ``{"directory", "by", "series": [{"values", "sizes",
    "fits", "avalanches"}], "skipped"}``, else ``{"directory", "sizes", "fits", "avalanches", "skipped"}``.
    ``skipped`` collects one line per file left out."""
    skipped = [] if skipped is None else skipped
    runs = collect_runs(directory, skipped)
    series = split_series(runs, tuple(by))
    tables = []
    for values, rs in series:
        t = _series_table([r["record"] or r["path"] for r in rs], **kw)
        tables.append({"values": values, **t})
    if by:
        return {"directory": str(directory), "by": list(by), "series": tables, "skipped": skipped}
    return {"directory": str(directory), **{k: v for k, v in tables[0].items() if k != "values"}, "skipped": skipped}


def fits_in_n(sizes: list[dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Power-law fits in N of the per-size means (``xmin``, ``P0``, ``P_xmin``, ``xmin_P_xmin``, weighted by
    their errors) of a table's ``sizes`` rows; also for rows joined from summaries of different parts of a
    campaign (``docs/figures/collect_paper_summary.py --extend``)."""
    fits: dict[str, dict[str, float]] = {}
    if len(sizes) >= 2:
        n = np.array([s["N"] for s in sizes], float)
        for k in ("xmin", "P0", "P_xmin", "xmin_P_xmin"):
            y = np.array([s[k] for s in sizes], dtype=float)
            e = np.array([s[k + "_err"] for s in sizes], dtype=float)
            if np.all(np.isfinite(y)) and np.all(y > 0):
                slope, err = fit_power_law(n, y, e)
                fits[k] = {"exponent": slope, "err": err}
    return fits


def _series_table(runs_in: list[Path | dict[str, Any]], **kw: Any) -> dict[str, Any]:
    runs = [run_metrics(p, **kw) for p in runs_in]
    groups: dict[tuple, list[dict]] = {}
    for r in runs:
        groups.setdefault(tuple(r["shape"]), []).append(r)
    sizes = []
    for shape, rs in sorted(groups.items(), key=lambda kv: int(np.prod(kv[0]))):
        row: dict[str, Any] = {"shape": list(shape), "N": rs[0]["N"], "seeds": len(rs),
                               "avalanches": sum(r["avalanches"] for r in rs)}
        for k in ("xmin", "P0", "P_xmin", "theta"):
            row[k], row[k + "_err"] = _combine([r[k] for r in rs], [r[k + "_err"] for r in rs])
        # stationarity and seed-to-seed consistency of <x_min>: the largest relative drift between the
        # first and last 3 of 10 blocks, and the reduced chi² of the seeds about their mean (≫ 1: the seeds
        # disagree beyond their own error bars — transient not over, or quenched disorder)
        row["xmin_drift_max"] = float(max(abs(r["xmin_drift"]) for r in rs))
        row["never_yielded_max"] = float(max(r["never_yielded"] for r in rs))
        row["never_yielded_since"] = "preparation" if all(r.get("never_yielded_since") == "preparation"
                                                          for r in rs) else "start"
        for k in ("xmin_halves_z", "stress_halves_z"):  # the worst seed's drift between its halves
            zs = np.array([r.get(k, np.nan) for r in rs], dtype=float)
            row[k + "_max"] = float(np.nanmax(zs)) if np.isfinite(zs).any() else float("nan")
        shares = np.array([r.get("plane_share", np.nan) for r in rs])
        row["plane_share_max"] = float(np.nanmax(shares)) if np.isfinite(shares).any() else float("nan")
        if len(rs) >= 2:
            v = np.array([r["xmin"] for r in rs])
            e = np.array([r["xmin_err"] for r in rs])
            row["xmin_seed_chi2"] = float(np.sum((v - v.mean()) ** 2 / e**2) / (len(rs) - 1))
        else:
            row["xmin_seed_chi2"] = float("nan")
        for k in ("S_mean", "S_c"):
            row[k], row[k + "_err"] = _combine([r[k] for r in rs], [r.get(k + "_err", float("nan")) for r in rs])
        row["xmin_P_xmin"] = row["xmin"] * row["P_xmin"]
        row["xmin_P_xmin_err"] = row["xmin_P_xmin"] * math.hypot(row["xmin_err"] / row["xmin"],
                                                                 row["P_xmin_err"] / row["P_xmin"])
        # the seeds pooled by the observables' own merge: histogram counts added (the pooled P(x) of the
        # figures), avalanche sizes concatenated
        pooled = _pooled([r["_record"] for r in rs])
        edges, counts, samples = _histogram(pooled[FSS_HISTOGRAM])
        counts = np.asarray(counts, float)
        row["x"] = np.sqrt(edges[:-1] * edges[1:]).tolist()
        row["P"] = (counts / (samples * np.diff(edges))).tolist()
        row.update(_theta_by_window(np.asarray(row["x"]), np.asarray(row["P"]), counts, samples, edges, rs, row["P0"]))
        row["_sizes"] = np.asarray(pooled[FSS_SIZES], float) if FSS_SIZES in pooled else np.zeros(0)
        sizes.append(row)
    fits = fits_in_n(sizes)
    aval = avalanche_exponents([(s["N"], len(s["shape"]), s["_sizes"]) for s in sizes])
    for s in sizes:
        if s["_sizes"].size:
            x, pp, _ = size_distribution(s["_sizes"])
            s["P_S"] = {"S": x.tolist(), "P": pp.tolist()}
        del s["_sizes"]
    return {"sizes": sizes, "fits": fits, "avalanches": aval}


def density_errors(p: np.ndarray, counts: np.ndarray, samples: float, edges: np.ndarray,
                   per_seed: list[np.ndarray]) -> np.ndarray:
    """Errors of a pooled density ``p``: the larger of the seeds' spread (std/√n of their densities, with at
    least 2 seeds) and the pooled Poisson error ``√counts / (samples·Δx)``."""
    poisson = np.sqrt(counts) / (samples * np.diff(edges))
    if len(per_seed) < 2:
        return poisson
    d = np.asarray(per_seed, dtype=np.float64)
    spread = d.std(axis=0, ddof=1) / math.sqrt(d.shape[0])
    return np.maximum(spread, poisson)


def _theta_by_window(x, p, counts, samples, edges, rs, p0) -> dict[str, Any]:
    from .analysis import theta_windows

    per_seed = [np.asarray(r["P"], float) for r in rs if len(r["P"]) == p.size]
    err = density_errors(p, counts, samples, edges, per_seed)
    w = theta_windows(x, p, err, p0)
    return {"P_err": err.tolist(), "theta_w": w["theta"], "theta_w_err": w["theta_err"], "theta_w_window": w["window"],
            "theta_w_x_c": w["x_c"], "theta_w_chi2": w["chi2_red"], "theta_w_windows": w["windows"]}


def strict_json(obj: Any) -> Any:
    """``obj`` with every non-finite float as None and numpy scalars as Python numbers, for
    ``json.dumps(..., allow_nan=False)`` (strict JSON: ``null`` for a missing number)."""
    if isinstance(obj, dict):
        return {str(k): strict_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict_json(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return strict_json(obj.tolist())
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    return obj
