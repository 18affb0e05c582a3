"""Is the prepared steady state the same as the long-transient one? The 2D Picard FSS campaign prepared by a
quench from flow (configs/sweeps/fss_picard2d_prepared.yaml, its run records in
docs/figures/records/fss_picard2d_prepared/) against the cold-start campaign with a transient of 60
(docs/figures/paper_results.json, key ``fss_picard2d_paper``), size by size.

    python docs/figures/make_prepared_comparison.py            # table + figure + JSON from the records
    ep fss runs/fss_picard2d_prepared --save-records docs/figures/records/fss_picard2d_prepared   # the records
    NUMBA_NUM_THREADS=1 python docs/figures/make_prepared_comparison.py --flow 64 128 256 512 1024   # the flow scan

Per quantity and size: ``z = (prepared − reference) / √(σ_p² + σ_r²)`` with each campaign's own errors (the
spread between seeds, as ``ep fss`` gives them); the agreement test is ``|z| < 3`` for each and, over all, the
χ² = Σ z² with its p-value (the quantities are not independent, <x_min> and P(x) share the histogram, so the
χ² is indicative). Quantities: <x_min>, P0, P(<x_min>), θ on the fixed window [10 <x_min>, 0.1] and θ by
the principled window (``theta_w``), the mean avalanche size and the cutoff S_c = <S²>/<S>, and the density
P(x) averaged over windows of x (below the plateau crossover, and decades above it). The flow stress is
compared with the cold-start transient runs of docs/figures/transient_2d.json past a strain of 30 (all sites
had yielded there at L = 64 and 128; one seed, error by blocks of the stress snapshots). The spread of the
plastic strain (``eps_cv``) and its plane share are listed, not tested: they describe where the strain
went over the whole history (its soft-mode components wander freely, epframework/fss.py), not the state.

``--flow L...`` measures the preparation itself: the strain rate driver at γ̇ = 0.1 from a cold start, the
fraction of sites never yielded against the loaded strain and the CPU time, per L
(docs/figures/prepared_flow.json).

Writes docs/figures/prepared_comparison.json, docs/figures/prepared_comparison.png and the table between
``<!-- prepared:begin -->`` and ``<!-- prepared:end -->`` in docs/paper_results.md.
"""
from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
RECORDS = HERE / "records" / "fss_picard2d_prepared"
REFERENCE_KEY = "fss_picard2d_paper"
Z_MAX = 3.0
SCALARS = [("xmin", "<x_min>"), ("P0", "P0"), ("P_xmin", "P(<x_min>)"), ("theta", "θ [10<x_min>, 0.1]"),
           ("theta_w", "θ (window)"), ("S_mean", "<S>"), ("S_c", "S_c")]
#: windows of x for the density, in units of <x_min> (the first) or absolute (the others)
WINDOWS = [("x in [0.05, 0.5] <x_min>", 0.05, 0.5, True), ("x in [2, 10] <x_min>", 2.0, 10.0, True),
           ("x in [0.003, 0.03]", 0.003, 0.03, False), ("x in [0.03, 0.3]", 0.03, 0.3, False)]


def window_density(row: dict, lo: float, hi: float) -> tuple[float, float]:
    """The density of a table row's pooled P(x) averaged over the bins whose centres lie in [lo, hi] (bin widths
    from the log-spaced centres), with the error from the bins' errors (added as independent)."""
    x, p, e = (np.asarray(row[k], dtype=float) for k in ("x", "P", "P_err"))
    r = x[1] / x[0]
    w = x * (math.sqrt(r) - 1.0 / math.sqrt(r))
    sel = (x >= lo) & (x <= hi) & np.isfinite(p) & np.isfinite(e)
    if not sel.any():
        return float("nan"), float("nan")
    W = w[sel].sum()
    return float((p[sel] * w[sel]).sum() / W), float(math.sqrt(((e[sel] * w[sel]) ** 2).sum()) / W)


def reference_flow_stress(L: int, strain_from: float = 30.0) -> tuple[float, float] | None:
    """Mean stress of the cold-start run of transient_2d.json at size L past ``strain_from`` (every site had
    yielded), with the block sem of its snapshots; None if that run did not get there with every site yielded."""
    from epframework.analysis import block_sem

    path = HERE / "transient_2d.json"
    if not path.exists():
        return None
    for r in json.loads(path.read_text()):
        if r["L"] == L:
            rows = [q for q in r["rows"] if q["strain"] >= strain_from]
            if len(rows) < 20 or any(q["never_yielded"] > 0 for q in rows):
                return None
            s = np.array([q["stress"] for q in rows])
            return float(s.mean()), block_sem(s, 5)
    return None


def prepared_extras(records: list[dict]) -> dict[tuple, dict]:
    """Per size, from the records: flow stress (mean over seeds, spread error), eps_cv, the strains (preparation,
    measurement start, total) and the wall time per run."""
    groups: dict[tuple, list[dict]] = {}
    for r in records:
        groups.setdefault(tuple(json.loads(r["scene"])["lattice"]["shape"]), []).append(r)
    out = {}
    for shape, rs in groups.items():
        s = np.array([r["stress_mean"] for r in rs], dtype=float)
        se = np.array([r["stress_err"] for r in rs], dtype=float)
        err = float(s.std(ddof=1) / math.sqrt(s.size)) if s.size >= 2 else float(se[0])
        out[shape] = {"stress": float(s.mean()), "stress_err": err,
                      "eps_cv": float(np.mean([r["eps_cv"] for r in rs])),
                      "plane_share": float(np.max([r["plane_share"] for r in rs])),
                      "prepare_strain": float(np.mean([r["prepare_strain"] for r in rs])),
                      "transient_after_prepare": [float(r["steady_strain"] - r["prepare_strain"]) for r in rs],
                      "measured_strain": [float(r["strain"] - r["steady_strain"]) for r in rs],
                      "wall_s": [float(r["wall_s"]) for r in rs], "seeds": len(rs)}
    return out


def compare(records_dir: Path = RECORDS) -> dict:
    """The comparison table: per size and quantity the two values, their errors and z; the χ² over all."""
    from scipy.stats import chi2

    from epframework.fss import read_record, sweep_table

    table = sweep_table(records_dir)
    records = [read_record(p) for p in sorted(records_dir.glob("*.run.json"))]
    extras = prepared_extras(records)
    ref = {tuple(s["shape"]): s for s in json.loads((HERE / "paper_results.json").read_text())[REFERENCE_KEY]["sizes"]}
    rows, zs = [], []
    for s in table["sizes"]:
        shape = tuple(s["shape"])
        if shape not in ref:
            continue
        r = ref[shape]
        q = []
        # fewer than 3 prepared seeds: one seed's errors are Poisson and block errors of correlated snapshots
        # (lower bounds), two seeds' spread has one degree of freedom: listed, not tested
        enough = s["seeds"] >= 3

        def add(name, a, ea, b, eb, tested=True, q=q, enough=enough):
            z = (a - b) / math.hypot(ea, eb) if all(map(math.isfinite, (a, ea, b, eb))) and math.hypot(ea, eb) > 0 \
                else float("nan")
            tested = tested and enough and math.isfinite(z)
            q.append({"quantity": name, "prepared": a, "prepared_err": ea, "reference": b, "reference_err": eb,
                      "z": z, "tested": tested})
            if tested:
                zs.append(z)

        for key, name in SCALARS:
            add(name, s.get(key, float("nan")), s.get(key + "_err", float("nan")),
                r.get(key, float("nan")), r.get(key + "_err", float("nan")))
        for name, lo, hi, rel in WINDOWS:
            a = window_density(s, lo * s["xmin"] if rel else lo, hi * s["xmin"] if rel else hi)
            b = window_density(r, lo * r["xmin"] if rel else lo, hi * r["xmin"] if rel else hi)
            add(f"P({name})", *a, *b)
        ex = extras.get(shape, {})
        fs = reference_flow_stress(shape[0]) if len(shape) == 2 and shape[0] == shape[1] else None
        add("flow stress", ex.get("stress", float("nan")), ex.get("stress_err", float("nan")),
            *(fs if fs else (float("nan"), float("nan"))))
        add("plane share (max over seeds)", ex.get("plane_share", float("nan")), float("nan"),
            r.get("plane_share_max", float("nan")), float("nan"), tested=False)
        rows.append({"shape": list(shape), "seeds": s["seeds"], "reference_seeds": r["seeds"], "quantities": q,
                     "prepared": {k: v for k, v in ex.items() if k != "stress"},
                     "never_yielded_since_preparation_max": s["never_yielded_max"],
                     "xmin_seed_chi2": s["xmin_seed_chi2"]})
    x2 = float(np.sum(np.square(zs)))
    return {"sizes": rows, "chi2": x2, "dof": len(zs), "p": float(chi2.sf(x2, len(zs))) if zs else float("nan"),
            "max_abs_z": float(np.max(np.abs(zs))) if zs else float("nan"), "z_max_allowed": Z_MAX,
            "reference": f"paper_results.json:{REFERENCE_KEY} (cold start, transient strain 60)"}


def fmt(v: float, e: float) -> str:
    if not math.isfinite(v):
        return "—"
    if not math.isfinite(e) or e <= 0:
        return f"{v:.4g}"
    d = max(0, 1 - int(math.floor(math.log10(e))))
    return f"{v:.{d}f} ± {e:.{d}f}" if d <= 8 else f"{v:.3e} ± {e:.1e}"


def markdown(res: dict) -> str:
    out = []
    for s in res["sizes"]:
        p = s["prepared"]
        out.append(f"**L = {s['shape'][0]}** ({s['seeds']} prepared seeds, transient after the preparation "
                   f"{', '.join(f'{t:.1f}' for t in p['transient_after_prepare'])}; reference {s['reference_seeds']} "
                   f"seeds)\n")
        out.append("| quantity | prepared | transient 60 | z |")
        out.append("|---|---|---|---|")
        for q in s["quantities"]:
            z = f"{q['z']:+.2f}" if q["tested"] else (f"({q['z']:+.2f}, not tested)" if math.isfinite(q["z"])
                                                        else "(not tested)")
            out.append(f"| {q['quantity']} | {fmt(q['prepared'], q['prepared_err'])} | "
                       f"{fmt(q['reference'], q['reference_err'])} | {z} |")
        out.append("")
    out.append(f"Over all tested quantities: χ² = {res['chi2']:.1f} for {res['dof']} values (p = {res['p']:.2g}), "
               f"largest |z| = {res['max_abs_z']:.2f} (test: every |z| < {res['z_max_allowed']:g}).")
    return "\n".join(out)


def plot(res: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    names = [q["quantity"] for q in res["sizes"][0]["quantities"] if math.isfinite(q["z"]) or q["tested"]]
    for i, s in enumerate(res["sizes"]):
        for tested in (True, False):  # filled: tested; open: listed only (one seed: lower-bound errors)
            qs = [q for q in s["quantities"] if q["quantity"] in names and math.isfinite(q["z"]) and q["tested"] == tested]
            ax.plot([q["z"] for q in qs], [names.index(q["quantity"]) + 0.15 * i for q in qs], "o",
                    color=f"C{i}", mfc=f"C{i}" if tested else "none",
                    label=f"L = {s['shape'][0]}" + ("" if tested else " (not tested)") if qs else None)
    ax.set_yticks(np.arange(len(names)), names, fontsize=7)
    ax.axvspan(-Z_MAX, Z_MAX, color="0.9")
    ax.axvline(0, color="k", lw=0.5)
    ax.set_xlabel("z = (prepared − transient 60) / combined error")
    ax.set_title(f"2D Picard: prepared vs long transient (χ² = {res['chi2']:.1f} / {res['dof']}, p = {res['p']:.2g})",
                 fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=130)


def flow_scan(sizes: list[int], strain: float = 6.0, rate: float = 0.1, every: float = 0.25) -> list[dict]:
    """The preparation's flow from a cold start (configs/picard2d.yaml at size L, driver strain_rate): per
    segment the fraction of sites never yielded, and the CPU time of the flow."""
    from epframework.config import load_scene
    from epframework.simulation import Simulation

    out = []
    for L in sizes:
        path = ROOT / "runs" / "prepared_flow" / f"L{L}.h5"
        path.parent.mkdir(parents=True, exist_ok=True)
        scene = load_scene(ROOT / "configs" / "picard2d.yaml",
                           [f"lattice.shape=[{L}, {L}]", "observables=[]", f"output.path={path}",
                            f"driver={{name: strain_rate, rate: {rate}, transient_strain: 0, strain: {strain}, "
                            f"sample_strain: {every}}}", "numerics.scheme=euler"])
        rows = []
        t0 = time.process_time()

        def progress(sim, rows=rows, t0=t0):
            st = sim.state
            rows.append({"strain": float(st.counters["strain"]), "never_yielded": float(np.mean(st["eps"] == 0.0)),
                         "stress": float(np.mean(st["sigma"], dtype=np.float64)), "cpu_s": time.process_time() - t0})

        Simulation(scene).run(force=True, progress=progress, checkpoint_every_s=0, handle_signals=False)
        zero = next((q["strain"] for q in rows if q["never_yielded"] == 0.0), None)
        out.append({"L": L, "rate": rate, "rows": rows, "all_yielded_at": zero, "cpu_s": rows[-1]["cpu_s"]})
        print(f"L = {L}: every site yielded at strain {zero}, CPU {rows[-1]['cpu_s']:.1f} s for a strain of {strain}",
              flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--records", type=Path, default=RECORDS)
    ap.add_argument("--flow", type=int, nargs="*", default=None, help="run the flow scan at these L instead")
    a = ap.parse_args()
    if a.flow:
        path = HERE / "prepared_flow.json"
        old = {r["L"]: r for r in json.loads(path.read_text())} if path.exists() else {}
        old.update({r["L"]: r for r in flow_scan(a.flow)})
        path.write_text(json.dumps([old[k] for k in sorted(old)], indent=1))
        return
    res = compare(a.records)
    (HERE / "prepared_comparison.json").write_text(json.dumps(res, indent=1, allow_nan=True))
    plot(res, HERE / "prepared_comparison.png")
    md = markdown(res)
    doc = ROOT / "docs" / "paper_results.md"
    text = doc.read_text()
    b, e = "<!-- prepared:begin -->", "<!-- prepared:end -->"
    if b in text and e in text:
        text = text[: text.index(b) + len(b)] + "\n" + md + "\n" + text[text.index(e):]
        doc.write_text(text)
    print(md)


if __name__ == "__main__":
    main()
