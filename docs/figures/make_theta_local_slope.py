"""The local slope of P(x) against x at every lattice size of a campaign: is θ one number?

``theta_windows`` (epframework.analysis) fits θ on every window above the plateau crossover and keeps the
widest one that a straight line fits within the errors. This script runs it again on the pooled ``P(x)``
that the campaign's stored summary keeps for each size (``docs/figures/paper_results.json``: ``x``, ``P``,
``P_err`` — the larger of the seeds' spread and Poisson — and ``P0``; the same table ``ep fss`` makes), keeps
the windows exactly ``--width`` decades wide, and plots their θ at the window's geometric centre: the local
slope ``θ_eff(x) = d ln P / d ln x`` over that width, for every L.

If P(x) were a power law above the crossover, θ_eff(x) would be flat at θ. A slope that falls with x at
every size means P(x) bends over the whole range and θ depends on where one reads it; a slope that
depends on L at fixed x means the curves have not converged. The figure shows which. Writes
``docs/figures/theta_local_slope.png`` and ``docs/figures/theta_local_slope.json`` (every point, and
θ_eff at a few fixed x against L).

    python docs/figures/make_theta_local_slope.py                       # the prepared 2D campaign, L = 64-1024
    python docs/figures/make_theta_local_slope.py --key fss_picard3d_paper --tag picard3d
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent


def local_slopes(size: dict, width: float) -> list[dict]:
    """The windows of one size's θ table that are ``width`` decades wide, as (x, θ, error, p-value) rows
    sorted by x (x the window's geometric centre)."""
    from epframework.analysis import theta_windows

    rows = []
    windows = theta_windows(np.asarray(size["x"]), np.asarray(size["P"]), np.asarray(size["P_err"]), size["P0"])
    for w in windows["windows"]:
        if abs(math.log10(w["x_hi"] / w["x_lo"]) - width) > 1e-6:
            continue
        rows.append({"x": math.sqrt(w["x_lo"] * w["x_hi"]), "theta": w["theta"], "theta_err": w["theta_err"],
                     "p_value": w["p_value"], "x_lo": w["x_lo"], "x_hi": w["x_hi"]})
    return sorted(rows, key=lambda r: r["x"])


def at_x(rows: list[dict], x: float) -> dict | None:
    """The local slope of the window centred nearest to ``x`` (within 0.05 decade), or None."""
    if not rows:
        return None
    r = min(rows, key=lambda r: abs(math.log10(r["x"] / x)))
    return r if abs(math.log10(r["x"] / x)) <= 0.05 + 1e-9 else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--key", default="fss_picard2d_prepared_all", help="the campaign's key in paper_results.json")
    ap.add_argument("--tag", default="", help="suffix of the output files (default: none)")
    ap.add_argument("--width", type=float, default=0.5, help="window width in decades (default 0.5)")
    ap.add_argument("--at", default="0.002,0.005,0.01,0.02", help="x at which θ_eff is tabulated against L")
    ap.add_argument("--paper", type=float, default=0.75, help="the paper's θ (a reference line)")
    a = ap.parse_args()
    summary = json.loads((HERE / "paper_results.json").read_text())[a.key]
    sizes = summary["sizes"]
    fixed = [float(v) for v in a.at.split(",")]
    out = {"key": a.key, "width_decades": a.width, "sizes": [], "at_x": {str(x): [] for x in fixed}}
    fig, (ax, cx, bx) = plt.subplots(1, 3, figsize=(15.5, 4.4))
    colors = plt.cm.viridis(np.linspace(0.05, 0.9, len(sizes)))
    for s, c in zip(sizes, colors, strict=True):
        rows = local_slopes(s, a.width)
        label = "×".join(str(v) for v in s["shape"])
        out["sizes"].append({"shape": s["shape"], "N": s["N"], "seeds": s["seeds"], "avalanches": s["avalanches"],
                             "x_c": s.get("theta_w_x_c"), "theta_w": s.get("theta_w"),
                             "theta_w_window": s.get("theta_w_window"), "slopes": rows})
        if not rows:
            continue
        xs = np.array([r["x"] for r in rows])
        th, te = [r["theta"] for r in rows], [r["theta_err"] for r in rows]
        ax.errorbar(xs, th, yerr=te, color=c, marker="o", ms=3, lw=1, capsize=2,
                    label=f"{label} ({s['seeds']} seeds × {s['avalanches'] // s['seeds']})")
        cx.errorbar(xs / s["theta_w_x_c"], th, yerr=te, color=c, marker="o", ms=3, lw=1, capsize=2, label=label)
        for x in fixed:
            r = at_x(rows, x)
            if r is not None:
                out["at_x"][str(x)].append({"L": s["shape"][0], "N": s["N"], "theta": r["theta"],
                                            "theta_err": r["theta_err"]})
    ax.axhline(a.paper, color="0.4", ls="--", lw=1, label=f"paper θ = {a.paper:g}")
    for axis in (ax, cx):
        axis.set_xscale("log")
        axis.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    cx.axhline(a.paper, color="0.4", ls="--", lw=1)
    cx.set_xlabel("x / x_c (x_c: where P(x) reaches twice its plateau)")
    cx.set_ylabel("θ_eff")
    cx.set_title("the same against x / x_c")
    ax.set_xlabel(f"x (centre of a window {a.width:g} decade wide, above 3 x_c)")
    ax.set_ylabel("local slope θ_eff = d ln P / d ln x")
    ax.set_title(f"{a.key}: P(x) ∝ x^θ_eff locally")
    ax.legend(fontsize=7)
    for x, c in zip(fixed, plt.cm.plasma(np.linspace(0.1, 0.8, len(fixed))), strict=True):
        pts = out["at_x"][str(x)]
        if pts:
            bx.errorbar([p["N"] for p in pts], [p["theta"] for p in pts], yerr=[p["theta_err"] for p in pts],
                        color=c, marker="s", ms=4, capsize=2, label=f"x = {x:g}")
    bx.axhline(a.paper, color="0.4", ls="--", lw=1)
    bx.set_xscale("log")
    bx.set_xlabel("N")
    bx.set_ylabel("θ_eff at fixed x")
    bx.set_title("θ_eff at fixed x against the size (errors: seeds' spread)")
    bx.legend(fontsize=7)
    fig.tight_layout()
    tag = f"_{a.tag}" if a.tag else ""
    fig.savefig(HERE / f"theta_local_slope{tag}.png", dpi=120)
    (HERE / f"theta_local_slope{tag}.json").write_text(json.dumps(out, indent=1))
    for s in out["sizes"]:
        r = s["slopes"]
        if r:
            print(f"{'x'.join(map(str, s['shape']))}: θ_eff from {r[0]['theta']:.3f} ± {r[0]['theta_err']:.3f} at "
                  f"x = {r[0]['x']:.2g} to {r[-1]['theta']:.3f} ± {r[-1]['theta_err']:.3f} at x = {r[-1]['x']:.2g}")
    for x, pts in out["at_x"].items():
        print(f"x = {x}: " + ", ".join(f"L={p['L']} {p['theta']:.3f}±{p['theta_err']:.3f}" for p in pts))
    print(f"wrote {HERE / f'theta_local_slope{tag}.png'}")


if __name__ == "__main__":
    main()
