"""A table for every protocol: ``ep table DIR`` and the sweep figures of ``ep plot DIR``.

A sweep directory is tabulated by the scene keys its runs differ in (seeds pooled):

- **quasistatic** sweeps (every run's observables give an ``x_min`` series and a histogram of x,
  ``Observable.fss_inputs``): the finite-size-scaling table of :func:`epframework.fss.sweep_table`,
  one row per lattice size (and per value of the other keys that differ);
- **time-driven** sweeps (the observables give ``Observable.flow_inputs``): one row per combination of
  the keys that differ, with the steady mean stress and plastic strain rate (mean of the seeds, error:
  their spread or their own block errors, :func:`epframework.analysis.combine_seeds`), how many seeds
  arrested, and the mean arrest strain and time. The *control* is the key whose plugin declares it
  (``Plugin.controls``): a sweep over an imposed strain rate is a **flow curve** (with the
  Herschel–Bulkley fit ``Σ = Σ_y + A γ̇^(1/β)`` per series, :func:`epframework.analysis.fit_herschel_bulkley`),
  over an imposed stress a **creep** sweep, over a temperature **thermal** rates (with an Arrhenius fit
  ``γ̇ = A exp(−E/T)`` per series, :func:`epframework.analysis.fit_arrhenius`).

A directory whose runs are of both kinds, or none, is refused in one line naming why.
"""
from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .analysis import combine_seeds, fit_arrhenius, fit_herschel_bulkley
from .errors import RunError
from .interfaces import (
    CONTROL_STRAIN_RATE,
    CONTROL_STRESS,
    CONTROL_TEMPERATURE,
    FLOW_ARREST,
    FLOW_RATE,
    FLOW_STRESS,
    FSS_HISTOGRAM,
    FSS_XMIN,
)

KIND_OF_CONTROL = {CONTROL_STRAIN_RATE: "flow_curve", CONTROL_STRESS: "creep", CONTROL_TEMPERATURE: "thermal"}
#: columns of the FSS kind, from the rows of ``sweep_table``
FSS_COLUMNS = ("N", "seeds", "avalanches", "xmin", "xmin_err", "P0", "P0_err", "P_xmin", "P_xmin_err", "theta",
               "theta_err", "theta_w", "theta_w_err", "xmin_drift_max", "never_yielded_max")
FLOW_COLUMNS = ("seeds", "steady_stress", "steady_stress_err", "plastic_rate", "plastic_rate_err", "arrested_seeds", "arrest_strain",
                "arrest_time")
UNITS = {"xmin": "mu", "xmin_err": "mu", "P0": "1/mu", "P0_err": "1/mu", "P_xmin": "1/mu", "P_xmin_err": "1/mu",
         "steady_stress": "mu", "steady_stress_err": "mu", "plastic_rate": "1/tau", "plastic_rate_err": "1/tau", "arrest_strain": "1",
         "arrest_time": "tau"}


def _classes(scene: dict[str, Any], labels: list[str]) -> dict[str, Any]:
    from .fss import observable_classes

    return observable_classes(scene, labels)


def flow_inputs(groups: Any, classes: dict[str, Any]) -> dict[str, Any]:
    """What the tables take from a run's observables (``Observable.flow_inputs``, by role), each role from
    the first observable in scene order that gives it."""
    out: dict[str, Any] = {}
    for label, cls in classes.items():
        if label in groups:
            for role, value in cls.flow_inputs(groups[label]).items():
                out.setdefault(role, value)
    return out


def read_runs(directory: str | Path, skipped: list[str]) -> list[dict[str, Any]]:
    """Every complete, verified run file (``*.h5``) and run record (``*.run.json``) of ``directory``:
    ``{"path", "scene" (normalized), "flat", "kind" ("quasistatic" or "time-driven"), "flow"}``. Files
    of neither kind, incomplete or unreadable are left out with one line in ``skipped``."""
    from .fss import RECORD_SUFFIX, _checksum_problem, _normalized_scene, _parameter, flatten, fss_inputs
    from .storage import read_run

    directory = Path(directory)
    if not directory.is_dir():
        raise RunError(f"{directory}: no such directory")
    out = []
    for p in sorted(directory.glob("*.h5")):
        try:
            with read_run(p) as f:
                if not bool(f.attrs.get("complete", False)):
                    skipped.append(f"{p}: incomplete run, skipped; continue it with: ep run --resume {p}")
                    continue
                why = _checksum_problem(f)
                if why:
                    skipped.append(f"{p}: {why}, skipped")
                    continue
                groups = f["observables"] if "observables" in f else {}
                classes = _classes(json.loads(f.attrs["scene"]), list(groups))
                fss = fss_inputs(groups, classes)
                flow = flow_inputs(groups, classes)
                scene = _normalized_scene(f.attrs["scene"])
        except Exception as e:  # noqa: BLE001 - any malformed file: one line, and the others still count
            skipped.append(f"{p}: unreadable ({' '.join(str(e).split()) or type(e).__name__}), skipped")
            continue
        if FSS_XMIN in fss and FSS_HISTOGRAM in fss:
            kind = "quasistatic"
        elif FLOW_STRESS in flow:
            kind = "time-driven"
        else:
            skipped.append(f"{p}: none of its observables gives an x_min series and a histogram of x, nor the "
                           "steady stress of a time-driven run (the built-in ones: xmin + distance_histogram, flow), "
                           "skipped")
            continue
        flat = {k: v for k, v in flatten(scene).items() if _parameter(k)}
        out.append({"path": p, "scene": scene, "flat": flat, "kind": kind, "flow": flow})
    for p in sorted(directory.glob("*" + RECORD_SUFFIX)):
        if not (directory / (p.name[: -len(RECORD_SUFFIX)] + ".h5")).exists():
            out.append({"path": p, "scene": None, "flat": {}, "kind": "quasistatic", "flow": {}})
    if not out:
        why = f" ({len(skipped)} skipped: {skipped[0]}{' ...' if len(skipped) > 1 else ''})" if skipped else ""
        raise RunError(f"{directory}: no complete run files{why}")
    return out


def _kinds_or_refuse(directory: Path, runs: list[dict[str, Any]]) -> str:
    kinds: dict[str, list[str]] = {}
    for r in runs:
        kinds.setdefault(r["kind"], []).append(Path(r["path"]).name)
    if len(kinds) > 1:
        parts = "; ".join(f"{len(v)} {k} ({', '.join(v[:2])}{', ...' if len(v) > 2 else ''})" for k, v in kinds.items())
        raise RunError(f"{directory}: unrelated runs, of different protocols ({parts}): nothing to tabulate or "
                       "plot together; keep them in separate directories")
    return next(iter(kinds))


def differing_keys(runs: list[dict[str, Any]]) -> list[str]:
    """The scene keys (seed, description and output left out) whose values are not the same in every run."""
    missing = object()
    keys = set().union(*(r["flat"] for r in runs))
    return sorted(k for k in keys if len({repr(r["flat"].get(k, missing)) for r in runs}) > 1)


def control_of(key: str, scene: dict[str, Any]) -> tuple[str, str] | None:
    """The role and units a plugin declares for the scene key ``key`` (``driver.rate`` →
    ``(CONTROL_STRAIN_RATE, "1/tau")``), from the ``controls`` of the plugin the scene names in that
    section; None for keys no plugin declares."""
    from .registry import get_registry

    section, _, fld = key.partition(".")
    entry = scene.get(section) if isinstance(scene, dict) else None
    if not fld or "." in fld or not isinstance(entry, dict) or "name" not in entry:
        return None
    try:
        cls = get_registry().get(section, entry["name"])
    except Exception:  # noqa: BLE001 - a section that is no plugin family, or a plugin not installed
        return None
    return getattr(cls, "controls", {}).get(fld)


def _value(v: Any) -> Any:
    return list(v) if isinstance(v, tuple) else v


def _label(values: dict[str, Any]) -> str:
    def one(k, v):
        if k == "lattice.shape":
            return "L = " + "×".join(map(str, v))
        return f"{k} = {v}"

    return ", ".join(one(k, v) for k, v in values.items())


def sweep_summary(directory: str | Path, skipped: list[str] | None = None, **kw: Any) -> dict[str, Any]:
    """The table of a sweep directory, whatever its protocol (module docstring): ``{"directory", "kind"
    ("fss", "flow_curve", "creep", "thermal" or "time_driven"), "keys" (the keys that differ), "control"
    (the key the sweep varies, with its role and units, or None), "columns", "units", "rows" (one dict per
    row: the keys' values, then the columns), "fits" (per series of a flow curve: the Herschel–Bulkley fit;
    of thermal rates: the Arrhenius fit; or why there is none), "skipped"}``; ``kw`` go to :func:`epframework.fss.sweep_table`."""
    directory = Path(directory)
    skipped = [] if skipped is None else skipped
    runs = read_runs(directory, skipped)
    kind = _kinds_or_refuse(directory, runs)
    if kind == "quasistatic":
        return _fss_summary(directory, skipped, **kw)
    keys = differing_keys(runs)
    scene = runs[0]["scene"]
    controls = [(k, c) for k in keys if (c := control_of(k, scene)) is not None]
    if len(controls) > 1:
        raise RunError(f"{directory}: the runs vary {' and '.join(k for k, _ in controls)} together: tabulate one "
                       "control per directory")
    ckey: str | None
    role: str | None
    cunits: str | None
    if controls:
        ckey, (role, cunits) = controls[0]
    else:  # one value of the control (seeds only, or keys no plugin declares): the driver's own
        declared = [(f"{sec}.{fld}", c) for sec in ("driver", "rule") for fld in
                    ((scene.get(sec) or {}).keys() if isinstance(scene.get(sec), dict) else ())
                    if (c := control_of(f"{sec}.{fld}", scene)) is not None]
        ckey, role, cunits = (declared[0][0], *declared[0][1]) if declared else (None, None, None)
    others = [k for k in keys if k != ckey]
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in runs:
        groups.setdefault(tuple(repr(r["flat"].get(k)) for k in others + ([ckey] if ckey else [])), []).append(r)
    rows = []
    for _, rs in sorted(groups.items(), key=lambda kv: _sort_key(kv[1][0], others, ckey)):
        row: dict[str, Any] = {k: _value(rs[0]["flat"].get(k)) for k in others}
        if ckey:
            row[ckey] = _value(rs[0]["flat"].get(ckey))
        row["seeds"] = len(rs)
        for col, role_ in (("steady_stress", FLOW_STRESS), ("plastic_rate", FLOW_RATE)):
            vals = [r["flow"][role_] for r in rs if role_ in r["flow"]]
            row[col], row[col + "_err"] = combine_seeds([v[0] for v in vals], [v[1] for v in vals])
        arrests = [r["flow"].get(FLOW_ARREST) for r in rs]
        hit = [a for a in arrests if a is not None]
        row["arrested_seeds"] = f"{len(hit)}/{len(rs)}"
        row["arrest_strain"] = float(np.mean([a[0] for a in hit])) if hit else float("nan")
        row["arrest_time"] = float(np.mean([a[1] for a in hit])) if hit else float("nan")
        row["_runs"] = rs
        rows.append(row)
    kind_name = KIND_OF_CONTROL.get(role, "time_driven") if role else "time_driven"
    fits = []
    if kind_name == "flow_curve" and ckey:
        for values, rs in _series(rows, others):
            rates = [r[ckey] for r in rs]
            entry: dict[str, Any] = {"values": values}
            try:
                entry.update(fit_herschel_bulkley(rates, [r["steady_stress"] for r in rs], [r["steady_stress_err"] for r in rs]))
            except ValueError as e:
                entry["why_no_fit"] = str(e)
            fits.append(entry)
    if kind_name == "thermal" and ckey:
        for values, rs in _series(rows, others):
            entry = {"values": values}
            try:
                entry.update(fit_arrhenius([r[ckey] for r in rs], [r["plastic_rate"] for r in rs],
                                           [r["plastic_rate_err"] for r in rs]))
            except ValueError as e:
                entry["why_no_fit"] = str(e)
            fits.append(entry)
    units = {**UNITS, **({ckey: cunits} if ckey else {})}
    return {"directory": str(directory), "kind": kind_name, "keys": keys,
            "control": {"key": ckey, "role": role, "units": cunits} if ckey else None,
            "columns": others + ([ckey] if ckey else []) + list(FLOW_COLUMNS), "units": units,
            "rows": rows, "fits": fits, "skipped": skipped}


def _sort_key(r: dict[str, Any], others: list[str], ckey: str | None) -> tuple:
    def k(v):
        if isinstance(v, (int, float)):
            return (0, float(v), "")
        if isinstance(v, tuple):
            return (0, float(np.prod(v)), repr(v))
        return (1, 0.0, repr(v))

    return tuple(k(r["flat"].get(x)) for x in others + ([ckey] if ckey else []))


def _series(rows: list[dict[str, Any]], others: list[str]) -> list[tuple[dict[str, Any], list[dict[str, Any]]]]:
    """The rows grouped by the values of the keys other than the control (one curve of a figure each)."""
    out: dict[str, tuple[dict[str, Any], list[dict[str, Any]]]] = {}
    for r in rows:
        values = {k: r[k] for k in others}
        out.setdefault(repr(values), (values, []))[1].append(r)
    return list(out.values())


def _fss_summary(directory: Path, skipped: list[str], **kw: Any) -> dict[str, Any]:
    from .fss import FSS_AXIS, collect_runs, sweep_table

    runs = collect_runs(directory, [])
    by = tuple(k for k in differing_keys(runs) if k != FSS_AXIS)
    table = sweep_table(directory, by=by, skipped=skipped, **kw)
    series = table["series"] if by else [{"values": {}, **table}]
    rows = []
    for s in series:
        for size in s["sizes"]:
            row = {**s["values"], FSS_AXIS: size["shape"]}
            row.update({c: size.get(c, float("nan")) for c in FSS_COLUMNS})
            rows.append(row)
    fits = [{"values": s["values"], **{f"{k}_exponent": f["exponent"] for k, f in s["fits"].items()},
             **{f"{k}_exponent_err": f["err"] for k, f in s["fits"].items()},
             **({"tau": s["avalanches"]["tau"], "tau_err": s["avalanches"]["tau_err"]} if s.get("avalanches") else {})}
            for s in series]
    return {"directory": str(directory), "kind": "fss", "keys": differing_keys(runs),
            "control": {"key": FSS_AXIS, "role": "lattice size", "units": "1"},
            "columns": [*by, FSS_AXIS, *FSS_COLUMNS], "units": UNITS, "rows": rows, "fits": fits, "skipped": skipped,
            "fss": table}


# ----------------------------------------------------------------------------- output forms
def _cell(v: Any) -> Any:
    if isinstance(v, (list, tuple)):
        return "x".join(map(str, v))
    return v


def as_json(summary: dict[str, Any]) -> str:
    """The table as one strict JSON object (``null`` for a missing number): kind, keys, control, columns,
    units, rows (the columns of each), fits, skipped."""
    from .fss import strict_json

    out = {k: v for k, v in summary.items() if k not in ("rows", "fss")}
    out["rows"] = [{c: r.get(c) for c in summary["columns"]} for r in summary["rows"]]
    return json.dumps(strict_json(out), allow_nan=False)


def as_csv(summary: dict[str, Any]) -> str:
    """The rows as CSV: a header of the columns (with units in brackets where they have some), one line per
    row; lattice shapes as ``32x32``, missing numbers empty."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([_header(c, summary["units"]) for c in summary["columns"]])
    for r in summary["rows"]:
        w.writerow(["" if isinstance(v, float) and not math.isfinite(v) else (repr(v) if isinstance(v, float) else _cell(v))
                    for v in (r.get(c) for c in summary["columns"])])
    return buf.getvalue()


def _header(c: str, units: dict[str, str]) -> str:
    from .layout import display_units

    u = display_units(units.get(c, "1"))
    return f"{c} [{u}]" if u else c


def as_text(summary: dict[str, Any]) -> str:
    """The table as aligned text, with the fits below it."""
    cols = summary["columns"]
    head = [_header(c, summary["units"]) for c in cols]

    def fmt(v: Any) -> str:
        if isinstance(v, float):
            return "nan" if not math.isfinite(v) else f"{v:.5g}"
        return str(_cell(v))

    body = [[fmt(r.get(c)) for c in cols] for r in summary["rows"]]
    width = [max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(head)]
    lines = [f"{summary['directory']}: {summary['kind'].replace('_', ' ')} sweep over "
             f"{', '.join(summary['keys']) or 'seeds only'} ({len(summary['rows'])} rows)"]
    lines.append("  ".join(h.rjust(w) for h, w in zip(head, width, strict=True)))
    lines += ["  ".join(c.rjust(w) for c, w in zip(b, width, strict=True)) for b in body]
    for f in summary["fits"]:
        where = _label(f["values"]) or "all runs"
        fit_name = "Arrhenius fit" if summary["kind"] == "thermal" else "Herschel–Bulkley fit"
        if "why_no_fit" in f:
            lines.append(f"  {fit_name} ({where}): none: {f['why_no_fit']}")
        elif "E" in f:
            lines.append(f"  Arrhenius fit ({where}): plastic rate = A exp(−E/T), E = {f['E']:.4g} ± {f['E_err']:.2g}, "
                         f"A = {f['A']:.4g} ± {f['A_err']:.2g}, χ²/dof = {f['chi2']:.3g}/{f['dof']}")
        elif "sigma_y" in f:
            lines.append(f"  Herschel–Bulkley fit ({where}): Σ_y = {f['sigma_y']:.5g} ± {f['sigma_y_err']:.2g}, "
                         f"A = {f['A']:.4g} ± {f['A_err']:.2g}, β = {f['beta']:.4g} ± {f['beta_err']:.2g}, "
                         f"χ²/dof = {f['chi2']:.3g}/{f['dof']}")
        else:
            exps = ", ".join(f"{k[:-9]} ~ N^({v:.3f} ± {f.get(k + '_err', float('nan')):.3f})"
                             for k, v in f.items() if k.endswith("_exponent"))
            if exps or "tau" in f:
                tau = f"; τ = {f['tau']:.3f} ± {f['tau_err']:.3f}" if "tau" in f else ""
                lines.append(f"  fits ({where}): {exps}{tau}")
    return "\n".join(lines)
