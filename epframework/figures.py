"""Publication figures: the finite-size-scaling figure of a sweep (``ep fss DIR --plot``, ``ep.fss``).

A 2×2 grid of labelled panels: (a) P(x) per lattice size, (b) the collapse ``P N^{-b}`` against
``x N^{-a}`` with the fitted exponents, (c) ``<x_min>``, ``P0`` and ``P(<x_min>)`` against N with their
power-law fits, (d) the avalanche-size distribution P(S). Error bars are the spread between seeds
(standard error of the seed mean) wherever a size has at least two seeds; the table's own errors on the
panel (c) quantities; open markers keep them visible. P(x) bins whose error exceeds their value (a handful
of counts) are left out. The title says what the sweep varied (from ``sweep.json``).
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

#: on a log axis, the lower end of an error bar is at least this fraction of the value
LOG_FLOOR = 0.1


def log_yerr(y: Any, err: Any) -> tuple[np.ndarray, int]:
    """The asymmetric error ``[[lower], [upper]]`` of values ``y > 0`` drawn on a log axis: the lower bar is
    clipped so that its end stays at or above ``LOG_FLOOR · y``; with the number of bars clipped."""
    y = np.asarray(y, dtype=np.float64)
    e = np.where(np.isfinite(np.asarray(err, dtype=np.float64)), np.asarray(err, dtype=np.float64), 0.0)
    e = np.abs(e)
    lower = np.minimum(e, (1.0 - LOG_FLOOR) * y)
    return np.vstack([lower, e]), int(np.sum(e > (1.0 - LOG_FLOOR) * y))


def _exp(v: float, err: float | None = None) -> str:
    """An exponent typeset for mathtext: ``N^{-0.71}`` or ``N^{-0.709 \\pm 0.003}``."""
    if err is None or not math.isfinite(err):
        return f"{v:.2f}"
    digits = max(2, min(4, -int(math.floor(math.log10(err))) if err > 0 else 3))
    return f"{v:.{digits}f} \\pm {err:.{digits}f}"


def _shape(s: dict[str, Any]) -> str:
    return "×".join(map(str, s["shape"]))


def _title_of_runs(directory: Path) -> str:
    """A directory with no ``sweep.json`` (run records kept in docs/figures/records, runs gathered by hand):
    the first run's scene description with the sizes and seeds its runs and records hold; "" if none reads."""
    scenes = []
    for p in sorted(directory.glob("*.h5"))[:200] + sorted(directory.glob("*.run.json"))[:200]:
        try:
            if p.suffix == ".h5":
                from .storage import read_run

                with read_run(p) as f:
                    scenes.append(json.loads(f.attrs["scene"]))
            else:
                scenes.append(json.loads(json.loads(p.read_text())["scene"]))
        except Exception:  # noqa: BLE001 - a file that does not read gives no title; the table says why
            continue
    if not scenes:
        return ""
    head = (scenes[0].get("description") or "").split(";")[0].split("(")[0].strip()
    shapes = sorted({tuple(sc.get("lattice", {}).get("shape", ())) for sc in scenes}, key=lambda t: (len(t), t))
    seeds = {sc.get("seed") for sc in scenes}
    parts = ["L = " + ", ".join("×".join(map(str, v)) for v in shapes if v), f"{len(seeds)} seed{'s' * (len(seeds) > 1)}"]
    return f"{head}: " + "; ".join(parts) if head else "; ".join(parts)


def sweep_title(directory: str | Path, head: str | None = None) -> str:
    """What a sweep directory varied (from its ``sweep.json``), after ``head`` (default: the scene's
    description)."""
    directory = Path(directory)
    man = directory / "sweep.json"
    if not man.exists():
        return head or _title_of_runs(directory) or str(directory.name)
    m = json.loads(man.read_text())
    runs = sorted(directory.glob("*.h5"))
    if head is None and runs:
        from .storage import read_run

        with read_run(runs[0]) as f:
            sc = json.loads(f.attrs["scene"])
        head = (sc.get("description") or "").split(";")[0].split("(")[0].strip() or None
    parts = []
    for k, vals in m.get("grid", {}).items():
        if k == "lattice.shape":
            parts.append("L = " + ", ".join("×".join(map(str, v)) for v in vals))
        elif k == "seed":
            parts.append(f"{len(vals)} seeds")
        else:
            parts.append(f"{k} = " + ", ".join(map(str, vals)))
    head = head or Path(m.get("scene", directory.name)).stem
    return f"{head}: " + "; ".join(parts) if parts else head


def seed_spread(directory: str | Path, **kw: Any) -> dict[tuple[int, ...], dict[str, np.ndarray]]:
    """Per lattice shape, the standard error between seeds of P(x) and of P(S) (NaN with one seed), over
    the complete runs of the directory: run files and run records (:func:`epframework.fss.collect_runs`)."""
    from .fss import collect_runs, run_metrics, size_distribution

    by: dict[tuple[int, ...], list[dict]] = {}
    for r in collect_runs(directory, []):
        m = run_metrics(r["record"] or r["path"], **kw)
        by.setdefault(tuple(m["shape"]), []).append(m)
    out = {}
    for shape, ms in by.items():
        n = len(ms)
        P = np.array([m["P"] for m in ms])
        pooled = np.concatenate([m["_sizes"] for m in ms])
        S = PS = None
        pooled = pooled[pooled > 0]
        if pooled.size:
            S, _, _ = size_distribution(pooled)  # log-uniform bins: edges from the centres
            ratio = math.sqrt(S[1] / S[0]) if S.size > 1 else 1.0 + 1e-9
            edges = np.append(S / ratio, S[-1] * ratio)
            PS = np.array([np.histogram(m["_sizes"], edges)[0] / (np.diff(edges) * max(m["_sizes"].size, 1))
                           for m in ms])
        if n >= 2:
            out[shape] = {"P_err": P.std(axis=0, ddof=1) / math.sqrt(n), "S": S,
                          "P_S_err": None if PS is None else PS.std(axis=0, ddof=1) / math.sqrt(n)}
        else:
            out[shape] = {"P_err": None, "S": S, "P_S_err": None}
    return out


def fss_figure(table: dict[str, Any], out: str | Path, title: str | None = None, dpi: int = 150) -> str:
    """Write the 2×2 finite-size-scaling figure of a :func:`epframework.fss.sweep_table` to ``out``."""
    fss_figure_object(table, title).savefig(out, dpi=dpi)
    return str(out)


def fss_figure_object(table: dict[str, Any], title: str | None = None) -> Any:
    """The 2×2 finite-size-scaling figure of a :func:`epframework.fss.sweep_table` (a ``matplotlib.figure.Figure``)."""
    import matplotlib
    from matplotlib.figure import Figure  # no pyplot: the caller's backend (Jupyter's) is left alone
    from matplotlib.ticker import NullFormatter

    from .layout import axis_label

    sizes, fits = table["sizes"], table["fits"]
    directory = table.get("directory")
    spread = seed_spread(directory) if directory and Path(directory).is_dir() else {}
    a = fits.get("xmin", {}).get("exponent", float("nan"))
    b = fits.get("P_xmin", {}).get("exponent", float("nan"))
    fig = Figure(figsize=(10, 8.2))
    axes = fig.subplots(2, 2)
    (ax_p, ax_c), (ax_n, ax_s) = axes
    colors = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
    eb = dict(capsize=2, elinewidth=0.8, ms=3.5, mfc="none", lw=0.8)
    ylo_p = ylo_c = math.inf
    for i, s in enumerate(sizes):
        c = colors[i % len(colors)]
        x, p = np.array(s["x"]), np.array(s["P"])
        err = s.get("P_err")
        err = np.array(err) if err is not None else spread.get(tuple(s["shape"]), {}).get("P_err")
        ok = p > 0
        if err is not None:  # bins whose seed spread exceeds the value hold a handful of counts: not shown
            ok &= ~(np.isfinite(err) & (err >= p))
        e = None if err is None else log_yerr(p[ok], err[ok])[0]
        lab = f"{_shape(s)} ({s['seeds']} seeds × {s['avalanches'] // max(s['seeds'], 1)} aval.)"
        ax_p.errorbar(x[ok], p[ok], yerr=e, fmt="o-", color=c, label=lab, **eb)
        if ok.any():
            ylo_p = min(ylo_p, float(p[ok].min()))
            ylo_c = min(ylo_c, float(p[ok].min() * s["N"] ** (-b))) if math.isfinite(b) else ylo_c
        if math.isfinite(a) and math.isfinite(b):
            ax_c.errorbar(x[ok] * s["N"] ** (-a), p[ok] * s["N"] ** (-b),
                          yerr=None if e is None else e * s["N"] ** (-b), fmt="o-", color=c, label=_shape(s), **eb)
    ax_p.set(xscale="log", yscale="log", xlabel=axis_label("x", "mu"), ylabel=axis_label("P(x)", "1/mu"))
    for ax, lo in ((ax_p, ylo_p), (ax_c, ylo_c)):  # error bars reaching zero must not set the range
        if math.isfinite(lo):
            ax.set_ylim(bottom=lo / 3)
    ax_p.legend(fontsize=7, title="lattice", title_fontsize=7)
    if math.isfinite(a) and math.isfinite(b):
        ax_c.set(xscale="log", yscale="log", xlabel=axis_label(f"x\\,N^{{{-a:.2f}}}", "mu"),
                 ylabel=axis_label(f"P\\,N^{{{-b:.2f}}}", "1/mu"))
        ax_c.legend(fontsize=7, title="collapse with the fitted exponents", title_fontsize=7)
    else:
        ax_c.text(0.5, 0.5, "collapse needs two sizes", ha="center", transform=ax_c.transAxes)
    n = np.array([s["N"] for s in sizes], float)
    names = {"xmin": "\\langle x_{\\min}\\rangle", "P0": "P_0", "P_xmin": "P(\\langle x_{\\min}\\rangle)"}
    for (k, lab), m in zip(names.items(), "osD", strict=True):
        y = np.array([s[k] for s in sizes])
        e = np.array([s[k + "_err"] for s in sizes])
        f = fits.get(k)
        text = f"${lab} \\sim N^{{{_exp(f['exponent'], f['err'])}}}$" if f else f"${lab}$"
        ok = np.isfinite(y) & (y > 0)  # a log panel: lower bars clipped above zero (plotting.log_yerr)
        if not ok.all():  # a value the log axis cannot show is said, not dropped silently
            text += f" ({int((~ok).sum())} sizes with no positive value not shown)"
        line = ax_n.errorbar(n[ok], y[ok], yerr=log_yerr(y[ok], e[ok])[0], fmt=m, label=text, **{**eb, "ms": 5})
        if f:  # the fitted power law through the geometric means of the points
            cst = np.exp(np.mean(np.log(y)) - f["exponent"] * np.mean(np.log(n)))
            ax_n.plot(n, cst * n ** f["exponent"], "-", color=line[0].get_color(), lw=0.8)
    ax_n.set(xscale="log", yscale="log", xlabel="$N$ (sites)",
             ylabel=", ".join(axis_label(v, u) for v, u in zip(names.values(), ("mu", "1/mu", "1/mu"), strict=True)))
    if n.size:  # ticks at the sizes run: no crowded minor labels on a short decade range
        ax_n.set_xticks(n, [f"{int(v)}" for v in n], rotation=30 if n.size > 4 else 0)
        ax_n.xaxis.set_minor_formatter(NullFormatter())
    ax_n.legend(fontsize=8)
    av = table.get("avalanches") or {}
    for i, s in enumerate(sizes):
        if "P_S" not in s:
            continue
        c = colors[i % len(colors)]
        S, P = np.array(s["P_S"]["S"]), np.array(s["P_S"]["P"])
        sp = spread.get(tuple(s["shape"]), {})
        err = None
        if sp.get("P_S_err") is not None and sp.get("S") is not None and len(sp["S"]) == len(S):
            err = np.where(np.isfinite(sp["P_S_err"]), sp["P_S_err"], 0.0)
        ok = P > 0
        ax_s.errorbar(S[ok], P[ok], yerr=None if err is None else log_yerr(P[ok], err[ok])[0], fmt="o-", color=c,
                      label=_shape(s), **eb)
    ax_s.set(xscale="log", yscale="log", xlabel=axis_label("S", "1"), ylabel=axis_label("P(S)", "1"))
    if av and math.isfinite(av.get("tau", float("nan"))):
        ax_s.legend(fontsize=7, title=f"$\\tau = {_exp(av['tau'], av['tau_err'])}$, "
                                      f"$d_f = {_exp(av['d_f'], av['d_f_err'])}$", title_fontsize=8)
    elif ax_s.lines:
        ax_s.legend(fontsize=7)
    heads = ("$P(x)$ per lattice size", "collapse", "finite-size scaling", "avalanche sizes")
    for ax, letter, head in zip(axes.flat, "abcd", heads, strict=True):
        ax.set_title(f"({letter}) {head}", loc="left", fontsize=10)
        ax.grid(True, which="major", alpha=0.25)
    title = sweep_title(directory, title) if directory else (title or "")
    seeds = {s["seeds"] for s in sizes}
    note = ("error bars: spread between seeds (standard error); P(x) bins where it exceeds the value not shown"
            if min(seeds, default=1) >= 2 else "single seed: no error bars on P(x) and P(S)")
    from .steady import table_warning

    warning = table_warning(table)  # in red under the title when a size is not in its steady state
    if warning:  # wrapped to the figure's width (about 11 characters of 9 pt per inch)
        import textwrap

        warning = "\n".join(textwrap.wrap(warning, width=max(40, int(11 * fig.get_size_inches()[0]))))
    head = f"{title}\n({note})" if title else note
    fig.suptitle(head + (f"\n{warning}" if warning else ""), fontsize=11 if not warning else 9,
                 color="black" if not warning else "darkred")
    fig.tight_layout()
    return fig


def plot_sweep(table: dict[str, Any], out: str | Path, title: str = "") -> str:
    """Write the finite-size-scaling figure of a table (:func:`fss_figure`); a ``title`` that is only the
    directory name is replaced by what the sweep varied."""
    if title and Path(title) == Path(table.get("directory", "")):
        title = ""
    return fss_figure(table, out, title=title or None)
