"""Flow curve, creep and thermal activation (docs/rheology.md): runs, fits and figures.

    ep sweep configs/sweeps/flow_curve2d.yaml --jobs 2              # the flow curve (rates × sizes × seeds)
    ep sweep configs/sweeps/flow_curve2d_transient1.yaml --jobs 2   # optional: the same after a strain of 1
    python docs/figures/make_rheology.py [--qs-sizes 32 64 128] [--qs-avalanches 20000] [--creep-seeds 5] [--thermal-seeds 3]
                                         [--runs runs] [--out docs/figures]

The flow-curve sweeps are read from RUNS/flow_curve2d and RUNS/flow_curve2d_transient1 (``--runs``, default
runs/), the runs this script makes are kept in RUNS/rheology, and rheology.json and rheology.png are written
to ``--out`` (default docs/figures). The Herschel–Bulkley fit is epframework.analysis.fit_herschel_bulkley
(the one of ``ep table`` and ``ep plot`` on a strain-rate sweep).

1. Flow curve (runs/flow_curve2d from configs/sweeps/flow_curve2d.yaml, transient 10; and, when
   present, runs/flow_curve2d_transient1 from configs/sweeps/flow_curve2d_transient1.yaml, transient 1,
   to show the drift): per size and rate the steady mean stress of each
   seed (block-averaged sem, epframework.analysis.block_sem) combined over seeds (mean of seeds,
   sem = sqrt(Σ sem²)/n); Herschel–Bulkley fit Σ = Σ_y + A γ̇^(1/β) by weighted least squares
   (scipy.optimize.curve_fit, absolute_sigma: parameter errors from the error bars); against the
   quasistatic flow stress of the same model (configs/flow_curve2d.yaml with driver quasistatic,
   run here into runs/rheology/), as the time average of a loading cycle (½(stress before + after
   each avalanche), every cycle counted once) over the strain window the flow-curve sweep measures
   (1–5) and past strain 10; as the time average at a vanishing rate past strain 10 (each loading
   stretch weighted by its strain increment); and as the stress after the avalanches.
2. Creep (configs/creep2d.yaml, Picard, κ = 0): plastic strain γ(t) at imposed stresses either side
   of the flow stress, mean over seeds with its sem; arrests marked.
3. Thermal (configs/thermal2d.yaml): steady strain rate against T at driver.stress = 0.5.

Writes OUT/rheology.json, OUT/rheology.png (and prints the tables used in docs/rheology.md). Runs are
kept under RUNS/rheology/ and reused when present.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

os.environ.setdefault("EPFRAMEWORK_DISABLE_PLUGIN_AUTOLOAD", "1")

import h5py  # noqa: E402
import numpy as np  # noqa: E402

from epframework import analysis  # noqa: E402
from epframework.config import load_scene  # noqa: E402
from epframework.simulation import Simulation  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "docs" / "figures"  # --out
RUNS_BASE = ROOT / "runs"  # --runs: where the sweeps are
RUNS = RUNS_BASE / "rheology"  # the runs made here
WINDOW = (1.0, 5.0)  # strain measured by configs/sweeps/flow_curve2d_transient1.yaml (transient 1, strain 4)
LATE = 10.0  # the transient of configs/sweeps/flow_curve2d.yaml: quasistatic stress past its slow drift
CREEP_STRESSES = [0.6, 0.7, 0.74, 0.76, 0.78, 0.82, 0.9]
TEMPERATURES = [0.03, 0.05, 0.07, 0.1, 0.15, 0.2]


def ensure(name: str, scene_file: str, overrides: list[str]) -> Path:
    """The run file runs/rheology/NAME.h5, run now if missing."""
    path = RUNS / f"{name}.h5"
    if not path.exists():
        RUNS.mkdir(parents=True, exist_ok=True)
        sc = load_scene(ROOT / "configs" / scene_file, [*overrides, f"output.path={path}"])
        t0 = time.perf_counter()
        Simulation(sc).run()
        print(f"  ran {name} ({time.perf_counter() - t0:.1f} s)", flush=True)
    return path


def combine(means, sems):
    means, sems = np.asarray(means), np.asarray(sems)
    return float(means.mean()), float(np.sqrt(np.sum(sems ** 2)) / means.size)


def steady_flow(path):
    with h5py.File(path, "r") as f:
        g = f["observables/flow"]
        st = g["steady"][()].astype(bool)
        s, r = g["stress"][()][st], g["strain_rate"][()][st]
    return (s.mean(), analysis.block_sem(s)), (r.mean(), analysis.block_sem(r))


# --------------------------------------------------------------------------- 1. flow curve
hb = analysis.herschel_bulkley  # Σ = Σ_y + A γ̇^(1/β), with inv_beta = 1/β


def flow_curve(qs_sizes, qs_avalanches, name="flow_curve2d", with_qs=True):
    sweep = RUNS_BASE / name
    if not (sweep / "sweep.json").exists():
        return {}
    info = json.loads((sweep / "sweep.json").read_text())
    runs = info["runs"] if isinstance(info, dict) and "runs" in info else info
    table: dict[int, dict[float, list]] = {}
    for r in runs:
        v = r.get("values", r.get("grid", {}))
        L, rate = int(v["lattice.shape"][0]), float(v["driver.rate"])
        path = sweep / f"{r['name']}.h5"
        if not path.exists():
            continue
        (s, es), _ = steady_flow(path)
        table.setdefault(L, {}).setdefault(rate, []).append((s, es))
    out = {}
    for L in sorted(table):
        rates = np.array(sorted(table[L]))
        pts = [combine(*zip(*table[L][g], strict=True)) for g in rates]
        y, e = np.array([p[0] for p in pts]), np.array([p[1] for p in pts])
        f = analysis.fit_herschel_bulkley(rates, y, e)
        out[L] = {"rates": rates.tolist(), "stress": y.tolist(), "sem": e.tolist(),
                  "seeds": len(table[L][rates[0]]),
                  "fit": {"sigma_y": [f["sigma_y"], f["sigma_y_err"]], "A": [f["A"], f["A_err"]],
                          "beta": [f["beta"], f["beta_err"]], "chi2": f["chi2"], "dof": f["dof"]}}
    for L in (qs_sizes if with_qs else []):
        path = ensure(f"quasistatic_L{L}", "flow_curve2d.yaml",
                      [f"lattice.shape=[{L},{L}]", "driver={name: quasistatic, transient_strain: 1.0, "
                       f"avalanches: {qs_avalanches}}}", "observables=[{name: stress}]"])
        with h5py.File(path, "r") as f:
            g = f["observables/stress"]
            st = g["steady"][()].astype(bool)
            before, after, strain = g["stress_loaded"][()][st], g["stress"][()][st], g["strain"][()][st]
        cyc = 0.5 * (before + after)
        win = (strain >= WINDOW[0]) & (strain <= WINDOW[1])  # the strain window of the flow-curve sweep
        late = strain >= LATE
        # the time average at a vanishing rate: each loading stretch (after avalanche k−1 → before k)
        # weighted by its strain increment; error from 20 consecutive blocks
        dg, seg = np.diff(strain), 0.5 * (after[:-1] + before[1:])
        m = strain[1:] >= LATE
        w, v = dg[m], seg[m]
        blocks = [np.sum(w[i] * v[i]) / np.sum(w[i]) for i in np.array_split(np.arange(w.size), 20)]
        out.setdefault(L, {})["quasistatic"] = {
            "time_avg_late": [float(np.sum(w * v) / np.sum(w)), float(np.std(blocks, ddof=1) / math.sqrt(20))],
            "cycle": [float(cyc.mean()), analysis.block_sem(cyc)],
            "after": [float(after.mean()), analysis.block_sem(after)],
            "window": [float(cyc[win].mean()), analysis.block_sem(cyc[win])],
            "late": [float(cyc[late].mean()), analysis.block_sem(cyc[late])],
            "avalanches": int(st.sum()), "strain_max": float(strain[-1])}
    return out


# --------------------------------------------------------------------------- 2. creep
def creep(seeds, L):
    out = {}
    for s in CREEP_STRESSES:
        curves = []
        for seed in range(1, seeds + 1):
            path = ensure(f"creep_L{L}_s{s}_seed{seed}", "creep2d.yaml",
                          [f"lattice.shape=[{L},{L}]", f"driver.stress={s}", f"seed={seed}"])
            with h5py.File(path, "r") as f:
                g = f["observables/flow"]
                curves.append((g["time"][()], g["plastic_strain"][()], bool(g["arrested"][()].any()),
                               g["strain_rate"][()][g["steady"][()].astype(bool)]))
        out[s] = {"curves": [(t.tolist(), y.tolist()) for t, y, _, _ in curves],
                  "arrested": [a for _, _, a, _ in curves],
                  "arrest_strain": [float(y[-1]) if a else None for _, y, a, _ in curves],
                  "arrest_time": [float(t[-1]) if a else None for t, _, a, _ in curves],
                  "rate": [combine(*zip(*[(r.mean(), analysis.block_sem(r)) for *_, r in curves if r.size >= 2], strict=True))
                           if all(r.size >= 2 for *_, r in curves) else None][0]}
    return out


# --------------------------------------------------------------------------- 3. thermal
def thermal(seeds, L):
    out = {}
    for T in TEMPERATURES:
        rs = []
        for seed in range(1, seeds + 1):
            path = ensure(f"thermal_L{L}_T{T}_seed{seed}", "thermal2d.yaml",
                          [f"lattice.shape=[{L},{L}]", f"rule.temperature={T}", f"seed={seed}"])
            _, r = steady_flow(path)
            rs.append(r)
        out[T] = combine(*zip(*rs, strict=True))
    return out


def plot(fc, fl, cr, th, creep_L, thermal_L, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(11, 8.5))
    a0, a1, a2, a3 = ax.flat
    for L, d in sorted(fc.items()):
        if "rates" not in d:
            continue
        r, y, e = np.array(d["rates"]), np.array(d["stress"]), np.array(d["sem"])
        f = d["fit"]
        sy = f["sigma_y"][0]
        line = a0.errorbar(r, y, e, fmt="o", ms=4, capsize=2, label=f"L = {L} ({d['seeds']} seeds)")
        rr = np.geomspace(r.min(), r.max(), 100)
        a0.plot(rr, hb(rr, sy, f["A"][0], 1 / f["beta"][0]), "-", color=line[0].get_color(), lw=1)
        a1.errorbar(r, y - sy, e, fmt="o", ms=4, capsize=2, color=line[0].get_color(),
                    label=f"L = {L}: Σy = {sy:.4f}±{f['sigma_y'][1]:.4f}, β = {f['beta'][0]:.2f}±{f['beta'][1]:.2f}")
        a1.plot(rr, hb(rr, 0.0, f["A"][0], 1 / f["beta"][0]), "-", color=line[0].get_color(), lw=1)
        if "quasistatic" in d:
            q = d["quasistatic"]["time_avg_late"]
            a0.axhspan(q[0] - q[1], q[0] + q[1], color=line[0].get_color(), alpha=0.25)
    for L, d in sorted(fl.items()):
        if "rates" in d:
            a0.errorbar(d["rates"], d["stress"], d["sem"], fmt="s", mfc="none", ms=5, capsize=2, color="k",
                        alpha=0.3 + 0.35 * (L > 32) + 0.35 * (L > 64), label=f"L = {L}, transient 1 ({d['seeds']} seeds)")
    a0.set_xscale("log")
    a0.set_xlabel("strain rate γ̇")
    a0.set_ylabel("steady mean stress Σ")
    a0.set_title(f"flow curve, 2D Picard (bands: quasistatic time average, strain ≥ {LATE:g})", fontsize=10)
    a0.legend(fontsize=8)
    a1.set_xscale("log")
    a1.set_yscale("log")
    a1.set_xlabel("γ̇")
    a1.set_ylabel("Σ − Σy")
    a1.set_title("Herschel–Bulkley fit Σ = Σy + A γ̇^(1/β)")
    a1.legend(fontsize=7)
    cmap = plt.get_cmap("coolwarm")
    for k, (s, d) in enumerate(sorted(cr.items())):
        c = cmap(k / max(1, len(cr) - 1))
        for j, (t, y) in enumerate(d["curves"]):
            a2.plot(t, y, "-", color=c, lw=0.6, alpha=0.6)
            if d["arrested"][j]:
                a2.plot(t[-1], y[-1], "x", color=c, ms=6)
        n = min(len(t) for t, _ in d["curves"])  # mean ± sem over the seeds while every seed runs
        ys = np.array([y[:n] for _, y in d["curves"]])
        t = np.array(d["curves"][0][0][:n])
        m, e = ys.mean(axis=0), ys.std(axis=0, ddof=1) / math.sqrt(ys.shape[0])
        a2.plot(t, m, "-", color=c, lw=1.6, label=f"Σ = {s}")
        a2.fill_between(t, m - e, m + e, color=c, alpha=0.3)
    a2.set_xlabel("time t")
    a2.set_ylabel("plastic strain γ(t)")
    a2.set_xscale("log")
    a2.set_yscale("log")
    a2.set_title(f"creep, 2D Picard κ = 0, L = {creep_L}: {len(d['curves'])} seeds, mean ± sem (x: arrested)")
    a2.legend(fontsize=7)
    T = np.array(sorted(th))
    r = np.array([th[t][0] for t in T])
    e = np.array([th[t][1] for t in T])
    a3.errorbar(1 / T, r, e, fmt="o", capsize=2, label="mean ± sem of seeds")
    try:
        f = analysis.fit_arrhenius(T, r, e)
        x = np.linspace((1 / T).min(), (1 / T).max(), 100)
        a3.plot(x, f["A"] * np.exp(-f["E"] * x), "-", lw=1,
                label=f"A exp(−E/T): E = {f['E']:.3g} ± {f['E_err']:.1g}, χ²/dof = {f['chi2']:.2g}/{f['dof']}")
    except ValueError as exc:
        a3.text(0.02, 0.02, f"no Arrhenius fit: {exc}", transform=a3.transAxes, fontsize=7)
    a3.legend(fontsize=7)
    a3.set_yscale("log")
    a3.set_xlabel("1/T")
    a3.set_ylabel("steady strain rate")
    a3.set_title(f"thermal event-driven, Σ = 0.5, L = {thermal_L}, mean ± sem of seeds")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main():
    global RUNS_BASE, RUNS
    ap = argparse.ArgumentParser()
    ap.add_argument("--qs-sizes", type=int, nargs="*", default=[32, 64, 128])
    ap.add_argument("--qs-avalanches", type=int, default=20000)
    ap.add_argument("--creep-seeds", type=int, default=5)
    ap.add_argument("--creep-L", type=int, default=32)
    ap.add_argument("--thermal-seeds", type=int, default=3)
    ap.add_argument("--thermal-L", type=int, default=32)
    ap.add_argument("--runs", type=Path, default=RUNS_BASE,
                    help="directory of the flow-curve sweeps (flow_curve2d, flow_curve2d_transient1); the runs made "
                    "here go to RUNS/rheology (default: runs)")
    ap.add_argument("--out", type=Path, default=OUT, help="where rheology.json and rheology.png go (default: docs/figures)")
    a = ap.parse_args()
    RUNS_BASE, RUNS = a.runs.resolve(), a.runs.resolve() / "rheology"
    a.out.mkdir(parents=True, exist_ok=True)
    fc = flow_curve(a.qs_sizes, a.qs_avalanches)
    fl = flow_curve([], 0, name="flow_curve2d_transient1", with_qs=False)
    cr = creep(a.creep_seeds, a.creep_L)
    th = thermal(a.thermal_seeds, a.thermal_L)
    res = {"flow_curve": {str(k): v for k, v in fc.items()}, "flow_curve_transient1": {str(k): v for k, v in fl.items()},
           "creep": {str(k): {kk: vv for kk, vv in v.items() if kk != "curves"} for k, v in cr.items()},
           "creep_L": a.creep_L, "creep_seeds": a.creep_seeds,
           "thermal": {str(k): v for k, v in th.items()}, "thermal_L": a.thermal_L, "thermal_seeds": a.thermal_seeds}
    (a.out / "rheology.json").write_text(json.dumps(res, indent=1))
    plot(fc, fl, cr, th, a.creep_L, a.thermal_L, a.out / "rheology.png")
    def pm(v, digits=4):
        return f"{v[0]:.{digits}f} ± {v[1]:.{digits}f}"

    print(f"| sweep | L | seeds | Σy (HB) | β | A | χ²/dof | Σ(γ̇ = 1e-4) | quasistatic, strain {WINDOW[0]:g}–{WINDOW[1]:g} "
          f"| quasistatic, strain ≥ {LATE:g} | quasistatic time average, strain ≥ {LATE:g} | quasistatic after avalanches (all) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for label, table in (("flow_curve2d (transient 10)", fc), ("flow_curve2d_transient1", fl)):
        for L, d in sorted(table.items()):
            f = d.get("fit")
            if f is None:
                continue
            q = fc.get(L, {}).get("quasistatic")
            qw = pm(q["window"]) if q and "transient1" in label else "—"
            ql = pm(q["late"]) if q else "—"
            qa = pm(q["after"]) if q else "—"
            qt = pm(q["time_avg_late"]) if q else "—"
            print(f"| {label} | {L} | {d['seeds']} | {pm(f['sigma_y'])} | {pm(f['beta'], 2)} | {pm(f['A'], 3)} | "
                  f"{f['chi2']:.1f}/{f['dof']} | {d['stress'][0]:.4f} ± {d['sem'][0]:.4f} | {qw} | {ql} | {qt} | {qa} |")
    print("\n| Σ imposed | arrested (of seeds) | arrest strain | arrest time | steady strain rate |")
    print("|---|---|---|---|---|")
    for s, d in sorted(cr.items()):
        n = sum(d["arrested"])
        ast = [v for v in d["arrest_strain"] if v is not None]
        at = [v for v in d["arrest_time"] if v is not None]
        rate = f"{d['rate'][0]:.4f} ± {d['rate'][1]:.4f}" if d["rate"] else "—"
        print(f"| {s} | {n}/{len(d['arrested'])} | {np.mean(ast):.3f} | {np.mean(at):.1f} | {rate} |" if ast
              else f"| {s} | 0/{len(d['arrested'])} | — | — | {rate} |")
    print("\n| T | steady strain rate |")
    print("|---|---|")
    for T, (r, e) in sorted(th.items()):
        print(f"| {T} | {r:.3g} ± {e:.2g} |")


if __name__ == "__main__":
    main()
