"""Run the small finite-size-scaling sweeps of configs/sweeps/ and write docs/results.md with figures.

    python docs/figures/make_results.py [--jobs 2] [--only NAME ...]

Every number in docs/results.md comes from this script: the sweeps (sizes, seeds, avalanches) are the
files in configs/sweeps/, the analysis is epframework.fss (definitions in its docstring). Finished
runs are reused (delete runs/fss_* to start over).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from epframework.figures import plot_sweep
from epframework.fss import sweep_table
from epframework.sweep import plan, run_sweep

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
from fix_doc_symbols import fix_text  # noqa: E402  (<x_min> written as ⟨x_min⟩ outside code)

ROOT = Path(__file__).resolve().parents[2]
SWEEPS = ROOT / "configs" / "sweeps"
OUT = ROOT / "docs"

# name → (title, what the paper reports, theta fit range or None for the default [10<x_min>, 0.1])
STUDIES = {
    "fss_picard2d_small": ("2D Picard, Eshelby kernel",
                           "<x_min> ~ N^-2/3, P(<x_min>) ~ N^-1/3, <x_min>P(<x_min>) ~ 1/N, P0 ~ N^-1/3 (slowly), "
                           "θ ≈ 0.75 for x in [8e-4, 8e-2] at L = 2048; d_f ≈ 1, τ ≈ 1.33, d α = d − d_f(2 − τ)", None),
    "fss_picard3d_small": ("3D Picard, cubic boxes", "<x_min> ~ N^-7/9 ≈ N^-0.78, P0 ~ N^-2/9 ≈ N^-0.22, θ ≈ 0.35-0.37", None),
    "fss_aspect_lz_small": ("3D, Lx = Ly = 16 fixed, Lz grows", "<x_min> ~ Lz^-1 (~N^-1), P0 nearly constant", None),
    "fss_aspect_lxy_small": ("3D, Lz = 4 fixed, Lx = Ly grow", "<x_min> ~ L^-4/3 (~N^-2/3), P0 ~ N^-0.3, θ ≈ 0.66", None),
    "fss_quenched_random2d_small": ("Quenched random kernel, 2D", "θ = 1, P0 ~ <x_min> ~ N^-1/2", None),
    "fss_quenched_random3d_small": ("Quenched random kernel, 3D (same N as 2D)", "θ = 1, P0 ~ <x_min> ~ N^-1/2, same as 2D at equal N", None),
    "fss_symmetrized3d_small": ("Symmetrized 3D kernel (synthetic)", "open prediction: <x_min> ~ N^-2/3", None),
    "fss_cubic3d_small": ("Cubic-symmetric 3D kernel with soft axes (synthetic, second symmetrization)",
                          "open prediction for a symmetrized kernel: <x_min> ~ N^-2/3", None),
}


def fmt(v, e):
    return f"{v:.4g} ± {e:.2g}"


def theta_w(s: dict) -> str:
    """θ from the widest accepted window, with the window, or a dash when no window is accepted."""
    t, w = s.get("theta_w"), s.get("theta_w_window") or [None, None]
    if t is None or t != t:
        return "–"
    return f"{fmt(t, s['theta_w_err'])} on [{w[0]:.2g}, {w[1]:.2g}]"


def section(name: str, table: dict, title: str, expect: str, png: str, seconds: float) -> list[str]:
    lines = [f"## {title}", "", f"Sweep `configs/sweeps/{name}.yaml`; paper: {expect}.", "",
             f"![{title}](figures/{png})", "",
             "| shape | N | seeds | measured avalanches | <x_min> | P0 | P(<x_min>) | <x_min>·P(<x_min>) | θ | "
             "θ (window) | drift | seed χ² | never yielded |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in table["sizes"]:
        lines.append(f"| {'×'.join(map(str, s['shape']))} | {s['N']} | {s['seeds']} | {s['avalanches']} | "
                     f"{fmt(s['xmin'], s['xmin_err'])} | {fmt(s['P0'], s['P0_err'])} | {fmt(s['P_xmin'], s['P_xmin_err'])} | "
                     f"{fmt(s['xmin_P_xmin'], s['xmin_P_xmin_err'])} | {fmt(s['theta'], s['theta_err'])} | "
                     f"{theta_w(s)} | {s['xmin_drift_max']:.2f} | {s['xmin_seed_chi2']:.1f} | "
                     f"{100 * s['never_yielded_max']:.0f}% |")
    lines.append("")
    lines.append("Fitted exponents in N: " + ", ".join(
        f"`{k}` {f['exponent']:.3f} ± {f['err']:.3f}" for k, f in table["fits"].items()) + ".")
    av = table.get("avalanches") or {}
    if av:
        lines += ["", f"Avalanche sizes (S = Σ ε, `epframework.fss.avalanche_exponents`): τ = {fmt(av['tau'], av['tau_err'])} "
                  f"(fit of P(S) at the largest size on S ∈ [{av['tau_range'][0]:.3g}, {av['tau_range'][1]:.3g}]), "
                  f"d_f = {fmt(av['d_f'], av['d_f_err'])} (from S_c = <S²>/<S> ~ L^d_f); "
                  f"d α = {av['d_alpha']:.3f} against d − d_f(2 − τ) = {fmt(av['d_minus_df_2_minus_tau'], av['relation_err'])}."]
    lines += ["", f"(compute: {seconds:.0f} s of run time in all, one core per run, summed over the runs' sessions)", ""]
    return lines


def run_seconds(directory: Path) -> float:
    """Run time of every complete run in ``directory`` (the final checkpoint's ``wall_s``, all sessions)."""
    import h5py

    total = 0.0
    for p in directory.glob("*.h5"):
        with h5py.File(p, "r") as f:
            total += float(f["checkpoint"].attrs["wall_s"])
    return total


def transient_3d(seeds=(1, 2), shape=(12, 12, 12), avalanches=80_000) -> list[str]:
    """<x_min> against loaded strain from a cold start in 3D: how long the transient is."""
    import h5py
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from epframework.config import load_scene, validate_scene
    from epframework.simulation import Simulation

    windows = [0, 10, 20, 40, 60, 80, 100, 120]
    rows = []
    plt.figure(figsize=(6, 4))
    for seed in seeds:
        path = ROOT / "runs" / "transient3d" / f"L{shape[0]}_seed{seed}.h5"
        over = [f"lattice.shape={list(shape)}", "driver.transient_strain=0", f"driver.avalanches={avalanches}",
                f"seed={seed}", f"output.path={path}"]
        scene = load_scene(ROOT / "configs" / "picard3d.yaml", over)
        stored = None
        if path.exists():
            with h5py.File(path, "r") as f:
                stored = json.loads(validate_scene(json.loads(f.attrs["scene"])).to_json())
        if stored != json.loads(scene.to_json()):
            path.parent.mkdir(parents=True, exist_ok=True)
            Simulation(scene).run(force=True)
        with h5py.File(path, "r") as f:
            x = f["observables/xmin/x_min"][()]
        strain = np.cumsum(x)
        means = []
        for a, b in zip(windows[:-1], windows[1:], strict=True):
            sel = (strain >= a) & (strain < b)
            means.append((x[sel].mean(), x[sel].std() / np.sqrt(max(sel.sum(), 1))) if sel.sum() > 10 else (np.nan, np.nan))
        rows.append((seed, means))
        k = 500
        m = x[: x.size // k * k].reshape(-1, k).mean(axis=1)
        plt.plot(strain[k - 1:: k][: m.size], m, ".-", ms=3, label=f"seed {seed}")
    plt.xlabel("loaded strain")
    plt.ylabel(f"<x_min> over {k} avalanches")
    plt.title(f"3D Picard {'×'.join(map(str, shape))}, cold start (compatible initial stress)")
    plt.legend()
    plt.tight_layout()
    plt.savefig(OUT / "figures" / "transient_3d.png", dpi=110)
    plt.close()
    lines = ["## The 3D transient", "",
             f"`<x_min>` against the loaded strain from the start of a run (3D Picard, {'×'.join(map(str, shape))}, "
             f"exact scheme, {avalanches} avalanches per seed; windows of strain; error: naive sem within the window, "
             "an underestimate since successive avalanches are correlated). The stress is flat after a strain of ~1; "
             "`<x_min>` is not. This is why the 3D sweeps discard a strain of 60–80.", "",
             "![transient](figures/transient_3d.png)", "",
             "| seed | " + " | ".join(f"strain {a}–{b}" for a, b in zip(windows[:-1], windows[1:], strict=True)) + " |",
             "|---|" + "---|" * (len(windows) - 1)]
    for seed, means in rows:
        lines.append(f"| {seed} | " + " | ".join("–" if not np.isfinite(m) else fmt(m, e) for m, e in means) + " |")
    return lines + [""]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--only", nargs="*", default=None)
    args = ap.parse_args()
    import os

    os.chdir(ROOT)  # sweep output directories are relative to the repository root
    names = args.only or list(STUDIES)
    doc = ["# Results: finite-size scaling on small lattices", "",
           "Generated by `docs/figures/make_results.py` (do not edit by hand). Definitions of `P0`, `P(<x_min>)`",
           "and θ: `epframework/fss.py`. Error bars: spread between seeds (std/√n), see docs/statistics.md.",
           "The lattices are much smaller than the paper's (2D up to L = 2048 there): the trends are the same,",
           "with larger corrections to scaling. Each panel: P(x) per size; the collapse `P N^-b` against `x N^-a`",
           "with the fitted exponents a (of <x_min>) and b (of P(<x_min>)); the quantities against N with fits.",
           "Columns `drift` (largest relative change of <x_min> between the first and last 3 of 10 blocks of a run)",
           "and `seed χ²` (reduced χ² of the seeds' <x_min> about their mean) test stationarity: a χ² ≫ 1 means the",
           "seeds disagree beyond their error bars and that size is not in its steady state yet. `never yielded`",
           "(the largest over seeds of the fraction of sites whose plastic strain is still 0 at the end) must be 0%",
           "for a steady state: where it is not, part of the lattice still holds its initial stress.",
           "`θ` is the fit on the fixed window [10 <x_min>, 0.1]; `θ (window)` the widest window above the plateau",
           "crossover that a straight line fits within the seeds' spread (`epframework.analysis.theta_windows`), – if none.",
           "d_f is fitted against L = N^(1/d): meaningful for the square and cubic sweeps only.", ""]
    summary = {}
    for name in names:
        title, expect, trange = STUDIES[name]
        sweep_file = SWEEPS / f"{name}.yaml"
        run_sweep(sweep_file, jobs=args.jobs)
        sweep, _ = plan(sweep_file)
        secs = run_seconds(Path(sweep.output_dir))
        table = sweep_table(sweep.output_dir, theta_range=trange)
        png = f"{name}.png"
        plot_sweep(table, OUT / "figures" / png, title=title)
        doc += section(name, table, title, expect, png, secs)
        summary[name] = {"fits": table["fits"],
                         "avalanches": {k: v for k, v in (table.get("avalanches") or {}).items() if k != "P_S"},
                         "sizes": [{k: v for k, v in s.items() if k not in ("x", "P", "P_S")}
                                                          for s in table["sizes"]]}
    head = ["## Summary", "", "| study | <x_min> ~ N^ | P0 ~ N^ | P(<x_min>) ~ N^ | θ at the largest size | τ | d_f | paper |",
            "|---|---|---|---|---|---|---|---|"]
    for name in names:
        f, big = summary[name]["fits"], summary[name]["sizes"][-1]
        ex = [f"{f[k]['exponent']:.3f} ± {f[k]['err']:.3f}" if k in f else "–" for k in ("xmin", "P0", "P_xmin")]
        av = summary[name]["avalanches"]
        head.append(f"| {STUDIES[name][0]} | {ex[0]} | {ex[1]} | {ex[2]} | {fmt(big['theta'], big['theta_err'])} "
                    f"({'×'.join(map(str, big['shape']))}) | {fmt(av.get('tau', float('nan')), av.get('tau_err', float('nan')))} | "
                    f"{fmt(av.get('d_f', float('nan')), av.get('d_f_err', float('nan')))} | {STUDIES[name][1]} |")
    high = [f"{'×'.join(map(str, s['shape']))} ({STUDIES[name][0]}: {s['xmin_seed_chi2']:.1f})"
            for name in names for s in summary[name]["sizes"] if s.get("xmin_seed_chi2", 0) > 3]
    head += ["", "Sizes whose `seed χ²` is above 3: " + ("; ".join(high) if high else "none") + ". With the quenched",
             "random kernel each seed draws its own kernel, so the seeds differ by their disorder realization and",
             "a χ² above 1 is expected; elsewhere the seeds have not reached the same state (in 3D <x_min> drifts for",
             "tens of units of strain, docs/physics.md, section 1, and thin boxes stay in long-lived states) and those",
             "rows need longer transients than these sweeps ran.", ""]
    at = doc.index("## " + STUDIES[names[0]][0]) if names else len(doc)
    doc[at:at] = head
    res = OUT / "figures" / "results.json"
    if args.only is not None and res.exists():  # a partial rerun updates its studies, keeps the others
        summary = {**json.loads(res.read_text()), **summary}
    res.write_text(json.dumps(summary, indent=1))
    if args.only is None:
        doc += transient_3d()
        (OUT / "results.md").write_text(fix_text("\n".join(doc)))
    print("\n".join(doc))


if __name__ == "__main__":
    main()
