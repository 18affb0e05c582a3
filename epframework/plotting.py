"""Figures of runs and sweeps: ``ep plot RUN.h5|DIR -o FILE.{png,pdf,svg}``, ``ep.plot``, ``Result.plot``.

A run file gives one panel per :class:`~epframework.interfaces.PlotSpec` its observables draw
(``Observable.plots``: P(x) with ``<x_min>`` marked, P(S), the ``x_min`` series and the stress–strain
curve of a quasistatic run; the stress, strain-rate and plastic-strain series of a time-driven one),
lettered (a), (b), ... A sweep directory gives the figure of its protocol (:mod:`epframework.tables`):
the finite-size-scaling figure of :mod:`epframework.figures`, the flow curve with its Herschel–Bulkley
fit, the creep curves with their arrests, or the thermal strain rates against T.

Rules every panel follows: axis labels carry the units of the run file's layout (``μ``, ``τ``,
:func:`epframework.layout.display_units`); on a log axis a lower error bar never reaches zero (it is clipped
at :data:`LOG_FLOOR` of the value, and the legend says so); points a log axis cannot show (≤ 0) are counted
in the legend, and a negative Σ − Σ_y of a flow curve is drawn on a linear inset. Matplotlib's object API
only: the caller's backend is left alone.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .errors import RunError
from .figures import LOG_FLOOR, log_yerr  # noqa: F401 - the rule of every log panel, shared with the FSS figure

FORMATS = (".png", ".pdf", ".svg")


def _check_out(out: str | Path) -> Path:
    out = Path(out)
    if out.suffix.lower() not in FORMATS:
        raise RunError(f"{out}: give a file ending in {', '.join(FORMATS)} (the format is read from it)")
    if not out.resolve().parent.is_dir():
        raise RunError(f"{out}: the directory {out.parent} does not exist")
    return out


def _letter(ax: Any, i: int, title: str, note: str = "") -> None:
    letters = "abcdefghijklmnopqrstuvwxyz"
    ax.set_title(f"({letters[i % 26]}) {title}" + (f"\n{note}" if note else ""), loc="left", fontsize=9)


def _safe(x: Any, y: Any, err: Any, xlog: bool, ylog: bool) -> tuple[np.ndarray, np.ndarray, Any, int]:
    """The points a panel can show (finite, > 0 on log axes) and how many it cannot."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    ok = np.isfinite(x) & np.isfinite(y)
    if xlog:
        ok &= x > 0
    if ylog:
        ok &= y > 0
    e = None if err is None else np.asarray(err, dtype=np.float64)[ok]
    return x[ok], y[ok], e, int((~ok).sum())


def errorbars(ax: Any, x: Any, y: Any, err: Any, label: str = "", fmt: str = "o", **kw: Any) -> Any:
    """``ax.errorbar`` that respects the rules of the module on the axes' current scales: points a log axis
    cannot show are left out and counted in the label, lower bars on a log y axis clipped."""
    xlog, ylog = ax.get_xscale() == "log", ax.get_yscale() == "log"
    x, y, e, dropped = _safe(x, y, err, xlog, ylog)
    notes = []
    if dropped:
        notes.append(f"{dropped} point{'s' * (dropped > 1)} ≤ 0 not on the log axis")  # counted, never silent
    yerr = None
    if e is not None:
        if ylog:
            yerr, clipped = log_yerr(y, e)
            if clipped:
                notes.append(f"{clipped} lower bar{'s' * (clipped > 1)} clipped at {LOG_FLOOR:g}× value")
        else:
            yerr = np.where(np.isfinite(e), np.abs(e), 0.0)
    label = "\n".join([label, *notes]) if notes else label  # each note on a line of its own: legends stay narrow
    style = dict(capsize=2, elinewidth=0.8, ms=3.5, lw=0.8)
    style.update(kw)
    return ax.errorbar(x, y, yerr=yerr, fmt=fmt, label=label or None, **style)


def draw_spec(ax: Any, spec: Any, means: dict[str, float] | None = None) -> None:
    """Draw one :class:`~epframework.interfaces.PlotSpec` on ``ax`` (``means``: the run's mean of each role
    of ``Observable.fss_inputs``, for ``spec.mark_means``)."""
    from .layout import axis_label

    ax.set_xscale(spec.xscale)
    ax.set_yscale(spec.yscale)
    for c in spec.curves:
        if c.style == "line":
            xlog, ylog = spec.xscale == "log", spec.yscale == "log"
            x, y, e, dropped = _safe(c.x, c.y, c.yerr, xlog, ylog)
            label = c.label + (f"\n{dropped} points ≤ 0 not on the log axis" if dropped else "")
            (line,) = ax.plot(x, y, "-", lw=0.9, label=label or None)
            if e is not None:
                lo = np.maximum(y - e, LOG_FLOOR * y) if ylog else y - e
                ax.fill_between(x, lo, y + e, color=line.get_color(), alpha=0.25, lw=0)
            color = line.get_color()
        else:
            h = errorbars(ax, c.x, c.y, c.yerr, label=c.label, fmt="o-" if c.style == "steps" else "o", mfc="none")
            color = h[0].get_color()
        if c.marks:
            mx, my = zip(*c.marks, strict=True)
            ax.plot(mx, my, "x", color="k" if color is None else color, ms=8, mew=1.5, label=c.mark_label or None)
    styles = iter(["--", ":", "-."] * 4)
    vlines = list(spec.vlines)
    for role in spec.mark_means:
        v = (means or {}).get(role)
        if v is not None and math.isfinite(v) and (spec.xscale != "log" or v > 0):
            vlines.append((v, f"$\\langle x_{{\\min}}\\rangle = {v:.3g}$" if "xmin" in role else f"mean {role} = {v:.3g}"))
    for v, lab in vlines:
        ax.axvline(v, ls=next(styles), color="0.3", lw=0.9, label=lab)
    ax.set_xlabel(axis_label(spec.x, spec.x_units))
    ax.set_ylabel(axis_label(spec.y, spec.y_units))
    ax.grid(True, which="major", alpha=0.25)
    if ax.get_legend_handles_labels()[1]:
        ax.legend(fontsize=7)


def _grid(n: int, size: tuple[float, float] = (5.2, 3.9)) -> tuple[Any, list[Any]]:
    from matplotlib.figure import Figure

    cols = 1 if n == 1 else 2 if n <= 4 else 3
    rows = math.ceil(n / cols)
    fig = Figure(figsize=(size[0] * cols, size[1] * rows + 0.6))
    axes: list[Any] = list(fig.subplots(rows, cols, squeeze=False).flat)
    for ax in axes[n:]:
        ax.set_visible(False)
    return fig, axes[:n]


def run_figure(path: str | Path) -> Any:
    """The figure (a ``matplotlib.figure.Figure``) of one run file: a lettered panel per ``PlotSpec`` of its
    observables, in scene order."""
    from .fss import fss_inputs, observable_classes
    from .interfaces import FSS_ROLES
    from .storage import read_run_checked

    with read_run_checked(path) as f:
        scene = json.loads(f.attrs["scene"])
        groups = f["observables"] if "observables" in f else {}
        classes = observable_classes(scene, list(groups))
        specs = [s for label, cls in classes.items() if label in groups for s in cls.plots(groups[label])]
        inputs = fss_inputs(groups, classes)
        complete = bool(f.attrs.get("complete", True))
        seed = f.attrs.get("seed", scene.get("seed"))
    if not specs:
        raise RunError(f"{path}: none of its observables ({', '.join(classes) or 'none installed'}) draws a panel "
                       "(Observable.plots)")
    means = {r: float(np.mean(inputs[r])) for r in FSS_ROLES if isinstance(inputs.get(r), np.ndarray)
             and inputs[r].ndim == 1 and inputs[r].size}
    fig, axes = _grid(len(specs))
    for i, (ax, spec) in enumerate(zip(axes, specs, strict=True)):
        draw_spec(ax, spec, means)
        _letter(ax, i, spec.title, spec.note)
    desc = (scene.get("description") or "").strip()
    shape = "×".join(map(str, scene.get("lattice", {}).get("shape", [])))
    head = f"{Path(path).name}: {desc or scene.get('driver', {}).get('name', '')}, L = {shape}, seed {seed}"
    fig.suptitle(head + ("" if complete else " (incomplete: the last checkpoint)"), fontsize=10)
    fig.tight_layout()
    return fig


# ----------------------------------------------------------------------------- sweeps
def _colors() -> list[str]:
    import matplotlib

    return matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]


def _series_label(values: dict[str, Any]) -> str:
    from .tables import _label

    return _label(values) or "all runs"


def flow_curve_figure(summary: dict[str, Any]) -> Any:
    """The flow-curve figure: (a) the steady stress against the imposed strain rate with the Herschel–Bulkley fit of each series,
    (b) Σ − Σ_y against γ̇ on log axes (negative values on a linear inset), (c) the steady plastic strain
    rate against γ̇."""
    from .analysis import herschel_bulkley
    from .layout import axis_label, display_units
    from .tables import _series

    ckey = summary["control"]["key"]
    cu = summary["control"]["units"]
    others = [k for k in summary["columns"] if k not in (ckey, *_flow_columns())]
    fits = {repr(f["values"]): f for f in summary["fits"]}
    fitted = any("sigma_y" in f for f in fits.values())
    if fitted:
        fig, (a, b, c) = _grid(3)
    else:  # no series has a fit: no Σ − Σ_y panel; panel (a) says why
        fig, (a, c) = _grid(2)
        b = a
    for ax in (a, b, c):
        ax.set_xscale("log")
    if fitted:
        b.set_yscale("log")
    c.set_yscale("log")
    negatives: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]] = []
    for i, (values, rows) in enumerate(_series(summary["rows"], others)):
        col = _colors()[i % len(_colors())]
        r = np.array([row[ckey] for row in rows], float)
        y = np.array([row["steady_stress"] for row in rows], float)
        e = np.array([row["steady_stress_err"] for row in rows], float)
        seeds = sorted({row["seeds"] for row in rows})
        lab = f"{_series_label(values)} ({'/'.join(map(str, seeds))} seed{'s' * (max(seeds) > 1)})"
        errorbars(a, r, y, e, label=lab, color=col)
        errorbars(c, r, [row["plastic_rate"] for row in rows], [row["plastic_rate_err"] for row in rows], label=lab,
                  color=col)
        f = fits.get(repr(values), {})
        if "sigma_y" in f:
            rr = np.geomspace(r.min(), r.max(), 100)
            a.plot(rr, herschel_bulkley(rr, f["sigma_y"], f["A"], 1 / f["beta"]), "-", color=col, lw=1,
                   label=f"HB fit: $\\Sigma_y = {f['sigma_y']:.4g} \\pm {f['sigma_y_err']:.2g}$, "
                         f"$\\beta = {f['beta']:.3g} \\pm {f['beta_err']:.2g}$")
            d = y - f["sigma_y"]
            errorbars(b, r, d, e, label=f"{_series_label(values)}, $\\chi^2$/dof = {f['chi2']:.3g}/{f['dof']}",
                      color=col)
            b.plot(rr, herschel_bulkley(rr, 0.0, f["A"], 1 / f["beta"]), "-", color=col, lw=1)
            if (d <= 0).any():
                negatives.append((_series_label(values), r, d, e))
        else:
            b.plot([], [], " ", label=f"{_series_label(values)}: no fit\n({f.get('why_no_fit', 'no fit')})")
    if negatives:  # Σ − Σ_y ≤ 0 cannot sit on the log panel: all of these series on a linear inset
        ins = b.inset_axes([0.55, 0.08, 0.42, 0.36])
        ins.set_xscale("log")
        for lab, r, d, e in negatives:
            ins.errorbar(r, d, yerr=np.where(np.isfinite(e), e, 0.0), fmt="o", ms=2.5, capsize=1.5, lw=0.6, label=lab)
        ins.axhline(0.0, color="0.4", lw=0.6)
        ins.legend(fontsize=5)
        ins.set_title("linear: all points", fontsize=6)
        ins.tick_params(labelsize=6)
    sym = {"1/tau": "\\dot\\gamma"}.get(cu, ckey)
    a.set(xlabel=axis_label("\\dot\\gamma", cu) if sym == "\\dot\\gamma" else f"{ckey} [{display_units(cu)}]",
          ylabel=axis_label("\\Sigma", "mu"))
    if fitted:
        b.set(xlabel=a.get_xlabel(), ylabel=axis_label("\\Sigma - \\Sigma_y", "mu"))
    c.set(xlabel=a.get_xlabel(), ylabel=axis_label("\\dot\\gamma_{\\mathrm{pl}}", "1/tau"))
    panels = (a, b, c) if fitted else (a, c)
    titles = ("flow curve: steady mean stress",
              "Herschel–Bulkley: $\\Sigma - \\Sigma_y = A\\,\\dot\\gamma^{1/\\beta}$",
              "steady plastic strain rate")
    for i, (ax, t) in enumerate(zip(panels, titles if fitted else titles[::2], strict=True)):
        _letter(ax, i, t)
        ax.grid(True, which="major", alpha=0.25)
        if ax.get_legend_handles_labels()[1]:
            ax.legend(fontsize=7)
    return fig


def _flow_columns() -> tuple[str, ...]:
    from .tables import FLOW_COLUMNS

    return FLOW_COLUMNS


def creep_figure(summary: dict[str, Any]) -> Any:
    """The creep figure: (a) the plastic strain γ(t) of every run, coloured by imposed stress, arrests marked (x), (b) the steady
    plastic strain rate against the imposed stress, with the share of seeds that arrested."""
    from .interfaces import FLOW_ARREST, FLOW_CREEP
    from .layout import axis_label

    ckey = summary["control"]["key"] if summary["control"] else None
    cu = summary["control"]["units"] if summary["control"] else "1"
    fig, (a, b) = _grid(2)
    a.set_xscale("log")
    a.set_yscale("log")
    rows = summary["rows"]
    cols = _colors()
    hidden = 0
    for i, row in enumerate(rows):
        col = cols[i % len(cols)]
        lab = f"{ckey} = {row.get(ckey)}" if ckey else "runs"
        first = True
        for run in row["_runs"]:
            t, g = (np.asarray(v, float) for v in run["flow"].get(FLOW_CREEP, ([], [])))
            ok = (t > 0) & (g > 0)
            hidden += int((~ok).sum())
            a.plot(t[ok], g[ok], "-", color=col, lw=0.9, label=f"{lab} ({row['arrested_seeds']} arrested)" if first else None)
            first = False
            arrest = run["flow"].get(FLOW_ARREST)
            if arrest is not None and arrest[0] > 0 and arrest[1] > 0:
                a.plot([arrest[1]], [arrest[0]], "x", color=col, ms=8, mew=1.5)
    a.plot([], [], "kx", label="arrest")
    if hidden:
        a.plot([], [], " ", label=f"{hidden} samples with γ = 0 or t = 0 not on the log axes")
    a.set(xlabel=axis_label("t", "tau"), ylabel=axis_label("\\gamma_{\\mathrm{pl}}", "1"))
    x = [row.get(ckey, i) for i, row in enumerate(rows)]
    errorbars(b, x, [r["plastic_rate"] for r in rows], [r["plastic_rate_err"] for r in rows], label="steady mean")
    for xi, r in zip(x, rows, strict=True):
        if isinstance(xi, (int, float)) and math.isfinite(r["plastic_rate"]):
            b.annotate(f"{r['arrested_seeds']} arr.", (xi, r["plastic_rate"]), fontsize=6, xytext=(3, 3),
                       textcoords="offset points")
    b.set(xlabel=axis_label("\\Sigma", cu) if ckey else "run",
          ylabel=axis_label("\\dot\\gamma_{\\mathrm{pl}}", "1/tau"))
    for i, (ax, head) in enumerate(zip((a, b), ("creep: plastic strain", "steady plastic strain rate"), strict=True)):
        _letter(ax, i, head, "x: arrested" if i == 0 else "steady segments (none: arrested in the transient)")
        ax.grid(True, which="major", alpha=0.25)
        if ax.get_legend_handles_labels()[1]:
            ax.legend(fontsize=7)
    return fig


def thermal_figure(summary: dict[str, Any]) -> Any:
    """The steady plastic strain rate against the temperature, one curve per series, on a log rate axis."""
    from .layout import axis_label
    from .tables import _series

    ckey, cu = summary["control"]["key"], summary["control"]["units"]
    others = [k for k in summary["columns"] if k not in (ckey, *_flow_columns())]
    fig, (a,) = _grid(1, (6.0, 4.4))
    a.set_yscale("log")
    fits = {repr(f["values"]): f for f in summary.get("fits", [])}
    for i, (values, rows) in enumerate(_series(summary["rows"], others)):
        color = _colors()[i % len(_colors())]
        errorbars(a, [r[ckey] for r in rows], [r["plastic_rate"] for r in rows], [r["plastic_rate_err"] for r in rows],
                  label=_series_label(values), color=color)
        f = fits.get(repr(values), {})
        if "E" in f:  # the Arrhenius fit over the measured temperatures
            ts = [r[ckey] for r in rows if r[ckey] > 0]
            t = np.linspace(min(ts), max(ts), 100)
            a.plot(t, f["A"] * np.exp(-f["E"] / t), "-", color=color, lw=1,
                   label=f"A exp(−E/T), E = {f['E']:.3g} ± {f['E_err']:.1g}")
    a.set(xlabel=axis_label("T", cu), ylabel=axis_label("\\dot\\gamma_{\\mathrm{pl}}", "1/tau"))
    _letter(a, 0, "thermal: steady plastic strain rate", "mean over seeds; line: Arrhenius fit")
    a.grid(True, which="major", alpha=0.25)
    a.legend(fontsize=7)
    return fig


def sweep_figures(directory: str | Path, **kw: Any) -> list[tuple[Any, str]]:
    """The figures of a sweep directory with a suffix for each file (``""`` for one figure; one per series,
    ``_KEY=VALUE``, for an FSS sweep whose runs differ in more than the lattice size)."""
    from .figures import fss_figure_object, sweep_title
    from .tables import sweep_summary

    s = sweep_summary(directory, **kw)
    if s["kind"] == "fss":
        table = s["fss"]
        series = table["series"] if "series" in table else [{"values": {}, **table}]
        out = []
        for one in series:
            tag = "_".join(f"{k}={_tag(v)}" for k, v in one["values"].items())
            # the figure's title says what the sweep varied (sweep_title), after the series' values
            out.append((fss_figure_object({**one, "directory": str(directory)}, title=tag.replace("_", ", ") or None),
                        f"_{tag}" if tag else ""))
        return out
    makers = {"flow_curve": flow_curve_figure, "creep": creep_figure, "thermal": thermal_figure}
    if s["kind"] not in makers:
        raise RunError(f"{directory}: the runs are time-driven but vary {', '.join(s['keys']) or 'only their seeds'}, "
                       "which no plugin declares as a control (an imposed strain rate, stress or temperature): "
                       "no figure; ep table tabulates them")
    fig = makers[s["kind"]](s)
    fig.suptitle(f"{sweep_title(directory)}", fontsize=10)
    fig.tight_layout()
    return [(fig, "")]


def _tag(v: Any) -> str:
    return "x".join(map(str, v)) if isinstance(v, (list, tuple)) else str(v).replace("/", "-")


def plot(path: str | Path, out: str | Path, dpi: int = 150) -> list[str]:
    """Write the figure of a run file, or of a sweep directory, to ``out`` (``.png``, ``.pdf`` or ``.svg``);
    the paths written (one, or one per series for an FSS sweep that differs in more than the size)."""
    out = _check_out(out)
    path = Path(path)
    if path.is_dir():
        figs = sweep_figures(path)
    elif path.exists():
        figs = [(run_figure(path), "")]
    else:
        raise RunError(f"{path}: no such run file or directory")
    written = []
    for fig, suffix in figs:
        dest = out.with_name(f"{out.stem}{suffix}{out.suffix}")
        fig.savefig(dest, dpi=dpi)
        written.append(str(dest))
    return written
