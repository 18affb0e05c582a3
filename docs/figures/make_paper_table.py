"""The table of the paper's numbered results against this project's values, from committed summaries.

Sources (compact JSON, no ``.h5``): ``docs/figures/results.json`` (the small sweeps, written by
``docs/figures/make_results.py``), ``docs/figures/paper_results.json`` (the paper-scale sweeps, same format,
keyed by the ``*_paper`` sweep name; absent until the campaigns have run) and
``docs/figures/mechanical_noise_pinned.json``. A row's agreement is ``yes`` when the paper-scale value is within
two error bars (or ``tol``, for the paper's approximate values) of the paper's, ``no`` otherwise, and
``open`` while only the small sweeps have been measured or while a size of the campaign is not in its
steady state (sites that never yielded, or seeds whose <x_min> disagree with a χ² p-value below 10⁻³). The table, and the campaigns' estimated cost
from ``docs/figures/paper_cost.json`` (``docs/figures/time_paper_points.py``), are written between the
markers in ``docs/paper_results.md``.

    python docs/figures/make_paper_table.py
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from epframework.figures import fss_figure

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
from fix_doc_symbols import fix_text  # noqa: E402  (<x_min> written as ⟨x_min⟩ outside code)

HERE = Path(__file__).resolve().parent
DOC = HERE.parent / "paper_results.md"
BEGIN, END = "<!-- table:begin -->", "<!-- table:end -->"
COST_BEGIN, COST_END = "<!-- cost:begin -->", "<!-- cost:end -->"
CAMP_BEGIN, CAMP_END = "<!-- campaigns:begin -->", "<!-- campaigns:end -->"


def fits(key: str):
    get = lambda s: (s["fits"][key]["exponent"], s["fits"][key]["err"])  # noqa: E731
    get.trend = ("exponent", key)  # type: ignore[attr-defined]  (what trend() follows when the row says no)
    return get


def largest(key: str):
    get = lambda s: (s["sizes"][-1][key], s["sizes"][-1][key + "_err"])  # noqa: E731
    get.trend = ("value", key)  # type: ignore[attr-defined]
    return get


def trend(s: dict, kind: str, key: str, pv: float) -> str:
    """Whether a quantity that misses the paper's value moves toward it at the largest sizes: for an exponent,
    the local exponents d ln y / d ln N of the last two pairs of successive sizes; for a value (θ at the largest
    size), its values at the two largest sizes. 'toward' / 'away from' when the distance to the paper's value
    changes by more than the two errors combined, else 'not moving beyond the errors'; '' when there are too
    few sizes."""
    sizes = s.get("sizes", [])
    pts = []
    if kind == "exponent":
        for a, b in zip(sizes[:-1], sizes[1:], strict=True):
            ya, yb, ea, eb = a.get(key), b.get(key), a.get(key + "_err"), b.get(key + "_err")
            if finite(ya, yb, ea, eb) and ya > 0 and yb > 0:
                dn = math.log(b["N"] / a["N"])
                pts.append((math.log(yb / ya) / dn, math.hypot(ea / ya, eb / yb) / dn,
                            f"{'×'.join(map(str, a['shape']))}→{'×'.join(map(str, b['shape']))}"))
        what = "local exponent"
    else:
        pts = [(r[key], r[key + "_err"], "×".join(map(str, r["shape"]))) for r in sizes
               if finite(r.get(key), r.get(key + "_err"))]
        what = "value"
    if len(pts) < 2:
        return ""
    (a, ea, la), (b, eb, lb) = pts[-2], pts[-1]
    change, err = abs(a - pv) - abs(b - pv), math.hypot(ea, eb)
    how = ("toward" if change > err else "away from" if change < -err else "not moving beyond the errors from")
    return f"; {what} {fmt(a, ea)} ({la}) → {fmt(b, eb)} ({lb}): {how} the paper's"


def aval(key: str, err: str):
    return lambda s: (s["avalanches"][key], s["avalanches"][err])


def last_local(key: str):
    """The local exponent d ln y / d ln N between the two largest sizes (corrections to scaling die out there)."""
    def get(s):
        a, b = s["sizes"][-2], s["sizes"][-1]
        dn = math.log(b["N"] / a["N"])
        return (math.log(b[key] / a[key]) / dn, math.hypot(a[key + "_err"] / a[key], b[key + "_err"] / b[key]) / dn)
    get.trend = ("exponent", key)  # type: ignore[attr-defined]
    return get


def relation(s):
    a = s["avalanches"]
    return a["d_alpha"] - a["d_minus_df_2_minus_tau"], math.hypot(a["relation_err"], a["d"] * a["alpha_from_S_err"])


# (result, paper's value, tolerance on the paper's value, sweep family, getter, paper-scale sizes)
ROWS = [
    ("2D Picard: <x_min> ~ N^a", -2 / 3, 0.01, "picard2d", fits("xmin"), "L = 64…512 (1024), prepared"),
    ("2D Picard: <x_min> ~ N^a, two largest sizes", -2 / 3, 0.01, "picard2d", last_local("xmin"), "L = 256, 512"),
    ("2D Picard: P(<x_min>) ~ N^a", -1 / 3, 0.02, "picard2d", fits("P_xmin"), "L = 64…512"),
    ("2D Picard: P(<x_min>) ~ N^a, two largest sizes", -1 / 3, 0.02, "picard2d", last_local("P_xmin"),
     "L = 256, 512"),
    ("2D Picard: <x_min> P(<x_min>) ~ N^a", -1.0, 0.02, "picard2d", fits("xmin_P_xmin"), "L = 64…512"),
    ("2D Picard: P0 ~ N^a (slow approach)", -1 / 3, 0.05, "picard2d", fits("P0"), "L = 64…512"),
    ("2D Picard: P0 ~ N^a, two largest sizes", -1 / 3, 0.05, "picard2d", last_local("P0"), "L = 256, 512"),
    ("2D Picard: θ (largest L)", 0.75, 0.03, "picard2d", largest("theta"), "L = 512"),
    ("2D Picard: θ (largest L, widest accepted window)", 0.75, 0.03, "picard2d", largest("theta_w"), "L = 512"),
    ("2D Picard: τ", 1.33, 0.03, "picard2d", aval("tau", "tau_err"), "L = 512"),
    ("2D Picard: d_f", 1.0, 0.05, "picard2d", aval("d_f", "d_f_err"), "L = 64…512"),
    ("2D Picard: d α − [d − d_f(2 − τ)]", 0.0, 0.0, "picard2d", relation, "L = 64…512"),
    ("3D Picard: <x_min> ~ N^a", -7 / 9, 0.02, "picard3d", fits("xmin"), "L = 8…32"),
    ("3D Picard: <x_min> ~ N^a, two largest sizes", -7 / 9, 0.02, "picard3d", last_local("xmin"), "24³, 32³"),
    ("3D Picard: P0 ~ N^a", -2 / 9, 0.03, "picard3d", fits("P0"), "L = 8…32"),
    ("3D Picard: θ (largest L)", 0.36, 0.03, "picard3d", largest("theta"), "32³"),
    ("3D Picard: d α − [d − d_f(2 − τ)]", 0.0, 0.0, "picard3d", relation, "L = 8…32"),
    ("3D, Lx = Ly fixed: <x_min> ~ Lz^a", -1.0, 0.05, "aspect_lz", fits("xmin"), "32×32×4…64"),
    ("3D, Lx = Ly fixed: P0 ~ Lz^a", 0.0, 0.05, "aspect_lz", fits("P0"), "32×32×4…64"),
    ("3D, Lz fixed: <x_min> ~ N^a (L^-4/3)", -2 / 3, 0.03, "aspect_lxy", fits("xmin"), "16…128 × 4"),
    ("3D, Lz fixed: <x_min> ~ N^a, two largest sizes", -2 / 3, 0.03, "aspect_lxy", last_local("xmin"), "64, 128 × 4"),
    ("3D, Lz fixed: P0 ~ N^a", -0.3, 0.05, "aspect_lxy", fits("P0"), "16…128 × 4"),
    ("3D, Lz fixed: θ (largest)", 0.66, 0.03, "aspect_lxy", largest("theta"), "128×128×4"),
    ("Quenched random 2D: <x_min> ~ N^a", -0.5, 0.03, "quenched_random2d", fits("xmin"), "N ≤ 65536"),
    ("Quenched random 2D: P0 ~ N^a", -0.5, 0.03, "quenched_random2d", fits("P0"), "N ≤ 65536"),
    ("Quenched random 2D: θ (largest N)", 1.0, 0.05, "quenched_random2d", largest("theta"), "N = 65536"),
    ("Quenched random 3D: <x_min> ~ N^a", -0.5, 0.03, "quenched_random3d", fits("xmin"), "N ≤ 65536"),
    ("Quenched random 3D: P0 ~ N^a", -0.5, 0.03, "quenched_random3d", fits("P0"), "N ≤ 65536"),
    ("Quenched random 3D: θ (largest N)", 1.0, 0.05, "quenched_random3d", largest("theta"), "N = 65536"),
    ("Symmetrized 3D: <x_min> ~ N^a", -2 / 3, 0.03, "symmetrized3d", fits("xmin"), "N ≤ 32³"),
    ("Symmetrized 3D, soft axes (eshelby_cubic): <x_min> ~ N^a", -2 / 3, 0.03, "cubic3d", fits("xmin"), "N ≤ 24³"),
    ("Symmetrized 3D, soft axes: <x_min> ~ N^a, two largest sizes", -2 / 3, 0.03, "cubic3d", last_local("xmin"),
     "16³, 24³"),
]
#: the paper-scale summary of a family when it is not ``fss_<family>_paper``: the 2D rows read the prepared
#: campaign (quench from flow, no transient that grows with L) over L = 64 … 512, joined from its two parts
#: (``collect_paper_summary.py --join fss_picard2d_prepared fss_picard2d_prepared_512 --key
#: fss_picard2d_prepared_all``); the cold-start campaign ``fss_picard2d_paper`` (L ≤ 256) keeps its table below
PAPER_KEY = {"picard2d": "fss_picard2d_prepared_all"}
# results with no summary in either source yet
OPEN: list[tuple[str, str, str, str]] = []
#: the fit window (lags, avalanches) of the mechanical-noise row: two decades, past the short-lag regime
NOISE_WINDOW = "10 … 1000"


def walkers_drift_row() -> str:
    """The walkers-with-drift row from ``docs/figures/walkers_drift.json`` (``make_walkers_drift.py``): the local
    exponent of the plateau ``P0`` against the kick width σ between the two largest N, per amplitude A. **yes**
    when it is μ/2 within two errors plus 0.03 at every A; **open** while it is still moving toward μ/2 (the
    local exponents grow with N at every A); **no** otherwise."""
    name, pv = "Walkers with drift: θ = μ/2 (P0 ∝ σ^θ, local exponent at the two largest N)", 0.75
    path = HERE / "walkers_drift.json"
    if not path.exists():
        return f"| {name} | μ/2 | see docs/walkers.md | not run (N up to 10⁷, A = 0.1, 0.75) | open |"
    d = json.loads(path.read_text())
    cells, ok, rising = [], True, True
    for fam in d["families"]:
        loc = [r for r in fam["rows"] if "P0_local_exponent" in r]
        if not loc:
            return f"| {name} | μ/2 | see docs/walkers.md | too few sizes in walkers_drift.json | open |"
        last = loc[-1]
        v, e = last["P0_local_exponent"], last["P0_local_exponent_err"]
        n0 = fam["rows"][fam["rows"].index(last) - 1]["N"]
        cells.append(f"A = {fam['A']:g}: {fmt(v, e)} (N = {n0:.0e}→{last['N']:.0e})")
        ok &= abs(v - d["theta_expected"]) <= 2 * e + 0.03
        rising &= all(b["P0_local_exponent"] > a["P0_local_exponent"] for a, b in zip(loc, loc[1:], strict=False))
    agree = "yes" if ok else ("open: the local exponents still grow with N toward μ/2" if rising else "no")
    return f"| {name} | {pv:.3g} | see docs/walkers.md | {'; '.join(cells)} | {agree} |"


def mechanical_noise_row() -> str:
    """The mechanical-noise row from ``docs/figures/mechanical_noise_pinned.json`` (``make_mechanical_noise_pinned.py``):
    the Hurst exponent of the noise on pinned test sites (median |Δ| estimator, window :data:`NOISE_WINDOW`) at
    the largest L, error the larger of the seed sem and the mean block error. **yes** when it is 2/3 within two
    errors plus 0.03 (the paper's "≈"), the two largest L agree within two combined errors, and the walk is one
    power law over the window (the fits over its two decades, 10 … 100 and 100 … 1000, agree within two combined
    errors plus 0.03); **open** when it is near 2/3 but one of the other two fails; **no** otherwise."""
    name, pv = "Mechanical noise: Hurst exponent H (2D, pinned test sites)", 2 / 3
    path = HERE / "mechanical_noise_pinned.json"
    if not path.exists():
        return f"| {name} | ≈ 2/3 | see docs/mechanical_noise.md | not run (L ≤ 256, lags over 2 decades) | open |"
    d = json.loads(path.read_text())
    rows = [(int(L), e) for L, e in sorted(d["sizes"].items(), key=lambda kv: int(kv[0])) if e["seeds"] >= 2]
    if len(rows) < 2:
        return f"| {name} | ≈ 2/3 | see docs/mechanical_noise.md | fewer than two sizes with 2 seeds | open |"

    def value(e, w=NOISE_WINDOW):
        v = e[w]
        return v["hurst"], max(x for x in (v["hurst_seed_sem"], v["hurst_block_err_mean"]) if finite(x))

    (l0, e0), (l1, e1) = rows[-2], rows[-1]
    (v0, s0), (v1, s1) = value(e0), value(e1)
    (d1, t1), (d2, t2) = value(e1, "10 … 100"), value(e1, "100 … 1000")
    near = abs(v1 - pv) <= 2 * s1 + 0.03
    settled = abs(v1 - v0) <= 2 * math.hypot(s0, s1)
    one_law = abs(d1 - d2) <= 2 * math.hypot(t1, t2) + 0.03
    why = [] if settled else [f"still moving with L ({v0:.3f} at L = {l0})"]
    if not one_law:
        why.append(f"not one power law over the window: {d1:.2f} ± {t1:.2f} on lags 10 … 100, {d2:.2f} ± {t2:.2f} on 100 … 1000")
    agree = ("yes" if not why else "open: near 2/3, but " + "; ".join(why)) if near else f"no (L = {l0}: {v0:.3f})"
    cell = (f"{fmt(v1, s1)} (L = {rows[0][0]} … {l1}, {e1['seeds']} seeds × {e1['avalanches_per_seed']} avalanches, "
            f"lags {NOISE_WINDOW}; window and size dependence: docs/mechanical_noise.md)")
    return f"| {name} | ≈ 2/3 | see docs/mechanical_noise.md | {cell} | {agree} |"


def lin_wyart_row() -> str:
    """The Lin–Wyart θ(Σ) row from ``docs/figures/lin_wyart_theta.json`` (``make_lin_wyart_theta.py``) and, for the
    low-Σ part, ``docs/figures/lin_wyart_dip.json`` (``make_lin_wyart_dip.py``: the same quenches with many more
    seeds). The paper's claim is qualitative (θ depends continuously on Σ, non-monotonically): **yes** when θ(Σ) of
    the arrested states rejects a constant (p < 0.01) and shows both a significant rise and a significant drop
    (> 3 combined errors each); **no** when it is constant within its errors, or when it rises significantly and the
    many-seed low-Σ scan finds no drop beyond 2 combined errors (monotonic); **open** otherwise."""
    name, cell_small = "Lin–Wyart: θ(Σ) over the flowing range", "see docs/meanfield.md"
    path = HERE / "lin_wyart_theta.json"
    if not path.exists():
        return f"| {name} | curve | {cell_small} | not run (N ≥ 1000, several Σ) | open |"
    s = json.loads(path.read_text())["summary"]
    ar, fl, ys = s["arrested"], s["flowing"], s["yield_stress"]
    sy = (f"Σ_Y = {ys['half']:.4f} ± {ys['half_err']:.4f}" if finite(ys.get("half"), ys.get("half_err"))
          else f"Σ_Y in [{ys['arrested_max']:.4f}, {ys['flowed_min']:.4f}] (quench)")
    cell = (f"θ {ar['theta'][0]:.2f} … {ar['theta'][1]:.2f} (errors ≤ 0.01) over Σ = {ar['Sigma'][0]:.3f} … {ar['Sigma'][1]:.3f} "
            f"(arrested), \\|θ\\| ≤ {fl['theta_abs_max']:.2f} (flowing, Σ = {fl['Sigma'][0]:.2f} … {fl['Sigma'][1]:.2f}); "
            f"{sy}; N = {s['N']}")
    dip_path = HERE / "lin_wyart_dip.json"
    dip = json.loads(dip_path.read_text()) if dip_path.exists() else None
    d = dip["shape"].get(dip["window"]) if dip else None
    rise = ar["max_rise_sigma"]
    drop = max(ar["max_drop_sigma"], d["max_drop_sigma"]) if d else ar["max_drop_sigma"]
    if d:
        cell += (f"; Σ = {d['Sigma'][0]:.2f} … {d['Sigma'][1]:.2f} with {dip['seeds']} seeds: θ {d['theta'][0]:.3f} … "
                 f"{d['theta'][1]:.3f}, largest rise {d['max_rise_sigma']:.1f}σ, largest drop "
                 f"{d['max_drop_sigma']:.1f}σ")
    if not ar["varies"]:
        agree = f"no: θ constant in Σ within errors (p = {ar['p_degree0']:.2g})"
    elif rise > 3 and drop > 3:
        agree = "yes"
    elif d and rise > 3 and d["max_drop_sigma"] < 2:
        agree = (f"no: θ varies continuously with Σ (constant rejected, p = {ar['p_degree0']:.1g}) but monotonically: "
                 f"it rises by {rise:.1f}σ toward Σ_Y and the {dip['seeds']}-seed scan (quench from w = {dip['w']:g}) "
                 f"of Σ = {d['Sigma'][0]:.2f} … "
                 f"{d['Sigma'][1]:.2f} finds " + ("no decrease at all" if d["max_drop_sigma"] <= 0 else
                                                 f"no drop beyond {d['max_drop_sigma']:.1f}σ"))
    else:
        agree = (f"open: θ varies with Σ (constant rejected, p = {ar['p_degree0']:.1g}); non-monotonic not resolved "
                 f"(largest rise {rise:.1f}σ, largest drop {drop:.1f}σ)")
    return f"| {name} | curve | {cell_small} | {cell} | {agree} |"


def finite(*v) -> bool:
    """True when every value is a finite number (``ep fss --json`` writes null for a missing one)."""
    return all(isinstance(x, (int, float)) and math.isfinite(x) for x in v)


def num(v, spec: str) -> str:
    """``v`` formatted by ``spec``, or a dash when it is missing (``null`` in the JSON: one seed has no seed χ²)."""
    return format(v, spec) if finite(v) else "—"


def fmt(v: float, e: float) -> str:
    if not finite(v, e):
        return "—"
    digits = max(0, min(4, 1 - int(math.floor(math.log10(e))))) if e > 0 else 3
    return f"{v:.{digits}f} ± {e:.{digits}f}"


def sizes_of(s: dict) -> str:
    shapes = [s_["shape"] for s_ in s.get("sizes", [])]
    return f"{'×'.join(map(str, shapes[0]))} … {'×'.join(map(str, shapes[-1]))}" if shapes else "—"


#: seeds that disagree this unlikely by chance (χ² p-value, seeds − 1 degrees of freedom) mark a size as not
#: steady; with 3 seeds that is a reduced χ² above 6.9 (a χ² of 3 happens by chance in 5 % of the sizes)
P_SEEDS = 1e-3


#: families whose kernel is drawn per seed: the seeds are different systems (disorder realizations), so their
#: <x_min> disagreeing says nothing about the steady state, and only the never-yielded check applies
PER_SEED_DISORDER = {"quenched_random2d", "quenched_random3d"}


def unsteady(s: dict, fam: str = "") -> str:
    """Why a campaign's sizes are not all in the steady state ('' if they are): sites that never yielded
    (``never_yielded_max`` > 0) or seeds whose ``<x_min>`` disagree beyond chance (p < ``P_SEEDS``; not for
    the families of :data:`PER_SEED_DISORDER`)."""
    from scipy.stats import chi2

    if fam in PER_SEED_DISORDER:
        s = {"sizes": [{**r, "xmin_seed_chi2": float("nan")} for r in s.get("sizes", [])]}
    bad = []
    for row in s.get("sizes", []):
        shape = "×".join(map(str, row["shape"]))
        ny, chi, n = row.get("never_yielded_max"), row.get("xmin_seed_chi2"), row.get("seeds", 0)
        if finite(ny) and ny > 0:
            bad.append(f"{shape}: {100 * ny:.0f}% of sites never yielded")
        elif finite(chi) and n >= 2 and chi2.sf(chi * (n - 1), n - 1) < P_SEEDS:
            bad.append(f"{shape}: seed χ² {chi:.1f}")
    return "; ".join(bad)


def table() -> str:
    small = json.loads((HERE / "results.json").read_text())
    paper_path = HERE / "paper_results.json"
    paper = json.loads(paper_path.read_text()) if paper_path.exists() else {}
    lines = ["| result | paper | small sweeps (sizes) | paper-scale (target sizes) | agreement |",
             "|---|---|---|---|---|"]
    for name, pv, tol, fam, get, target in ROWS:
        cell_small, cell_paper, agree = "—", f"not run ({target})", "open"
        if f"fss_{fam}_small" in small:
            s = small[f"fss_{fam}_small"]
            try:
                cell_small = f"{fmt(*get(s))} ({sizes_of(s)})"
            except (KeyError, IndexError, TypeError):
                pass
        pkey = PAPER_KEY.get(fam, f"fss_{fam}_paper")
        if pkey in paper:
            s = paper[pkey]
            v, e = get(s)
            cell_paper = f"{fmt(v, e)} ({sizes_of(s)})"
            if finite(v, e):
                agree = "yes" if abs(v - pv) <= 2 * e + tol else "no"
                if agree == "no" and hasattr(get, "trend"):  # does it move toward the paper's value?
                    agree += trend(s, *get.trend, pv)
                why = unsteady(s, fam)
                if why:  # a value from sizes that have not reached the steady state is not a result yet
                    agree = f"open: would be {agree}, but not in steady state ({why})"
        lines.append(f"| {name} | {pv:.3g} | {cell_small} | {cell_paper} | {agree} |")
    for name, pv, where, target in OPEN:  # noqa: B007
        lines.append(f"| {name} | {pv} | see {where} | not run ({target}) | open |")
    lines.append(mechanical_noise_row())
    lines.append(walkers_drift_row())
    lines.append(lin_wyart_row())
    return "\n".join(lines)


def cost_table() -> str:
    """The campaigns' estimated cost from ``docs/figures/paper_cost.json`` (``time_paper_points.py``)."""
    path = HERE / "paper_cost.json"
    if not path.exists():
        return "(no estimate yet: run `docs/figures/time_paper_points.py`)"
    cost = json.loads(path.read_text())
    lines = ["| campaign | timed sizes | s per unit transient strain | s per avalanche | cost ~ N^ (transient, avalanche) "
             "| largest point, CPU-h | campaign, CPU-h | wall on 2 cores, h |", "|---|---|---|---|---|---|---|---|"]
    for name, c in sorted(cost.items()):
        if "error" in c:
            lines.append(f"| `{name}` | not estimated: {c['error']} | | | | | | |")
            continue
        sizes = ", ".join("×".join(map(str, s)) for s in c["timed"])
        lines.append(f"| `{name}` | {sizes} | {c['s_per_unit_strain'][0]:.3g}, {c['s_per_unit_strain'][1]:.3g} | "
                     f"{c['s_per_steady_avalanche'][0]:.2g}, {c['s_per_steady_avalanche'][1]:.2g} | "
                     f"{c['exponent_transient']:.2f}, {c['exponent_avalanche']:.2f} | {c['largest_point_cpu_h']:.3g} | "
                     f"{c['campaign_cpu_h']:.3g} | {c['campaign_cpu_h'] / 2:.3g} |")
    return "\n".join(lines)


def local_exponents(sizes: list[dict], key: str) -> list[str]:
    """``d ln y / d ln N`` between successive sizes, as 'N1→N2: a ± e' strings."""
    out = []
    for a, b in zip(sizes[:-1], sizes[1:], strict=True):
        ya, yb, ea, eb = a[key], b[key], a[key + "_err"], b[key + "_err"]
        if not finite(ya, yb, ea, eb) or ya <= 0 or yb <= 0:
            continue
        dn = math.log(b["N"] / a["N"])
        out.append(f"{'×'.join(map(str, a['shape']))}→{'×'.join(map(str, b['shape']))}: "
                   f"{fmt(math.log(yb / ya) / dn, math.hypot(ea / ya, eb / yb) / dn)}")
    return out


def campaign_tables() -> str:
    """Per campaign in ``paper_results.json``: its runs and cost, then one row per size with the
    stationarity checks, the fits in N and the avalanche exponents."""
    path = HERE / "paper_results.json"
    if not path.exists():
        return "(no campaign has run yet)"
    out = []
    for key, s in json.loads(path.read_text()).items():
        c = s.get("campaign", {})
        out += [f"### `{key}`", "", f"Source `{c.get('source', '?')}`: {c.get('runs', '?')} run{'' if c.get('runs') == 1 else 's'}, "
                f"{c.get('cpu_s', float('nan')) / 3600:.2f} CPU-h of run time ({c.get('machine', '?')}). {c.get('note', '')}", "",
                "| shape | seeds | measured avalanches | <x_min> | P0 | P(<x_min>) | θ [10<x_min>, 0.1] | θ (window) | "
                "drift | seed χ² | never yielded | plane share |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in s["sizes"]:
            w = r.get("theta_w_window") or [None, None]
            tw = (f"{fmt(r['theta_w'], r['theta_w_err'])} on [{w[0]:.2g}, {w[1]:.2g}]"
                  if finite(r.get("theta_w"), r.get("theta_w_err")) else "no window accepted")
            ny, ps = r.get("never_yielded_max"), r.get("plane_share_max")
            out.append(f"| {'×'.join(map(str, r['shape']))} | {r['seeds']} | {r['avalanches']} | "
                       f"{r['xmin']:.4g} ± {r['xmin_err']:.2g} | {r['P0']:.4g} ± {r['P0_err']:.2g} | "
                       f"{r['P_xmin']:.4g} ± {r['P_xmin_err']:.2g} | {fmt(r['theta'], r['theta_err'])} | {tw} | "
                       f"{num(r['xmin_drift_max'], '.3f')} | {num(r['xmin_seed_chi2'], '.2f')} | "
                       f"{'—' if not finite(ny) else f'{100 * ny:.1f}%'} | {'—' if not finite(ps) else f'{ps:.3f}'} |")
        f = s.get("fits", {})
        out += ["", ("Fits in N: " + ", ".join(f"`{k}` {v['exponent']:.3f} ± {v['err']:.3f}" for k, v in f.items()) + "."
                     if f else "No fit in N: one size.")]
        loc = local_exponents(s["sizes"], "xmin")
        if loc:
            out += ["", "Corrections to scaling: the local exponent of <x_min> between successive sizes, "
                    "d ln<x_min> / d ln N with its error: " + ", ".join(loc) + ". A drift of these beyond their "
                    "errors is a correction to scaling that the single power law above averages over."]
            more = [(k, local_exponents(s["sizes"], k)) for k in ("P0", "P_xmin")]
            out += ["Likewise " + "; ".join(f"{name}: " + ", ".join(v) for name, v in
                                             zip(("P0", "P(<x_min>)"), (v for _, v in more), strict=True) if v) + "."]
        png = HERE / f"{key}.png"
        fss_figure(s, png, title=f"{key} (from docs/figures/paper_results.json)")
        out += ["", f"![{key}](figures/{png.name})"]
        a = s.get("avalanches") or {}
        if finite(a.get("tau"), a.get("d_f")):
            used = a.get("sizes_used")  # a campaign joined from parts: the exponents of its first part's sizes
            where = (f"the largest of {'×'.join(map(str, used[0]))} … {'×'.join(map(str, used[-1]))}, the sizes whose "
                     "avalanche sizes were at hand" if used else "the largest size")
            out += ["", f"τ = {fmt(a['tau'], a['tau_err'])} (maximum likelihood at {where}, S in "
                    f"[{a['tau_range'][0]:.3g}, {a['tau_range'][1]:.3g}], n = {a.get('tau_n', '?')}), d_f = "
                    f"{fmt(a['d_f'], a['d_f_err'])}; d α = {a['d_alpha']:.3f} against d − d_f(2 − τ) = "
                    f"{fmt(a['d_minus_df_2_minus_tau'], a['relation_err'])}."]
        out.append("")
    return "\n".join(out)


def fill(text: str, begin: str, end: str, body: str) -> str:
    """``text`` with what lies between the markers ``begin`` and ``end`` replaced by ``body``."""
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    return head + begin + "\n" + body + "\n" + end + tail


def main() -> None:
    text = fill(DOC.read_text(), BEGIN, END, table())
    text = fill(text, CAMP_BEGIN, CAMP_END, campaign_tables())
    DOC.write_text(fix_text(fill(text, COST_BEGIN, COST_END, cost_table())))
    print(table())
    print(cost_table())


if __name__ == "__main__":
    main()
