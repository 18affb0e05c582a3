"""Speed against error of the time step, the precision and the propagation method.

    python benchmarks/speed_vs_error.py            # ~10-15 min on 2 cores; writes results/speed_vs_error.json
    python benchmarks/speed_vs_error.py --render   # only rewrite docs/performance.md from the JSON files
    python benchmarks/speed_vs_error.py --exact    # ~2 min: (re)measure only the exact scheme's rows

2D Picard, Eshelby kernel (κ = 1), L = 32 (N = 1024), one seed. For each dt the run goes to a loaded
strain of 2 (steady state at this size) and then measures M avalanches: after each one x_min (of the
next load), the mean stress and F = fraction of sites with x < 0.05 divided by 0.05 (P(x) averaged
over [0, 0.05], the low-x region the paper is about), plus a histogram of all x for an L1 distance
between P(x) curves. Error bars: block-averaged standard errors. The reference is dt = 0.005,
float64; the dt → 0 limit is a weighted linear fit in dt (forward Euler is first order) of the
points dt ≤ 0.05. Timing: wall time of the engine (load + relax) per 1000 steady avalanches,
measured in the same process; columns-only (fft_threshold huge) and FFT-only (fft_threshold 0)
get timing-only runs (their physics equals auto's to round-off, tests/test_engine.py).
The exact continuous-time scheme (``numerics.scheme: exact``) gets the same measurement (float64 and
float32, same seed and number of avalanches) plus, in the same process, a timing-only Euler run at
dt = 0.01 so that its speed is also given as a ratio measured at the same machine load.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, Driven, scene  # noqa: E402

from epframework.analysis import block_sem  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
DOC = ROOT / "docs" / "performance.md"
L = 32
DTS = [0.2, 0.1, 0.05, 0.02, 0.01]
REF_DT = 0.005
XCUT = 0.05
BINS = np.linspace(0.0, 1.0, 201)


def measure(dt, dtype, fft_threshold, m, transient=2.0, seed=1, scheme="euler"):
    d = Driven(scene((L, L), dt=dt, dtype=dtype, fft_threshold=fft_threshold, seed=seed, scheme=scheme))
    d.to_strain(transient)
    st = d.state
    xm = np.empty(m)
    stress = np.empty(m)
    low = np.empty(m)
    hist = np.zeros(BINS.size - 1)
    t_engine = 0.0
    steps = 0
    for i in range(m):
        t0 = time.perf_counter()
        load, ev = d.step()
        t_engine += time.perf_counter() - t0
        steps += ev.steps
        x = (st["threshold"] - st["sigma"]).astype(np.float64)
        xm[i] = load.x_min
        stress[i] = st["sigma"].mean(dtype=np.float64)
        low[i] = np.count_nonzero(x < XCUT) / (x.size * XCUT)
        hist += np.histogram(x, BINS)[0]
    out = {"dt": dt, "dtype": dtype, "scheme": scheme, "fft_threshold": fft_threshold, "avalanches": m,
           "s_per_1000": 1000 * t_engine / m, "steps_per_avalanche": steps / m}
    for name, v in (("xmin", xm), ("stress", stress), ("p_low", low)):
        out[name] = {"mean": float(v.mean()), "sem": block_sem(v)}
    out["p_hist"] = (hist / (hist.sum() * np.diff(BINS))).tolist()
    return out


def timing_only(dt, fft_threshold, m):
    d = Driven(scene((L, L), dt=dt, fft_threshold=fft_threshold))
    d.to_strain(2.0)
    t, steps, cols, ffts = d.timed(m)
    return {"dt": dt, "fft_threshold": fft_threshold, "avalanches": m, "s_per_1000": 1000 * t / m,
            "steps_per_avalanche": steps / m, "fft_steps": ffts}


def run(m, m_timing):
    res = {"L": L, "seed": 1, "ref_dt": REF_DT, "runs": [], "timing": []}
    t0 = time.perf_counter()
    for dt in [REF_DT] + DTS:
        for dtype in ("float64", "float32"):
            if dt == REF_DT and dtype == "float32":
                continue
            r = measure(dt, dtype, "auto", m)
            res["runs"].append(r)
            print(f"dt={dt:<6} {dtype}: <x_min> {r['xmin']['mean']:.5g} ± {r['xmin']['sem']:.2g}  "
                  f"{r['s_per_1000']:.2f} s/1000  [{time.perf_counter() - t0:.0f} s]", flush=True)
    for dt in DTS:
        for thr in (10**9, 0, "auto"):
            r = timing_only(dt, thr, m_timing)
            res["timing"].append(r)
            print(f"timing dt={dt} fft_threshold={thr}: {r['s_per_1000']:.2f} s/1000", flush=True)
    res["wall_s"] = time.perf_counter() - t0
    return res


# --------------------------------------------------------------------------- analysis
def analyse(res):
    ref = next(r for r in res["runs"] if r["dt"] == res["ref_dt"])
    rows = []
    for r in res["runs"]:
        row = {"dt": r["dt"], "dtype": r["dtype"], "s_per_1000": r["s_per_1000"],
               "steps": r["steps_per_avalanche"]}
        for k in ("xmin", "stress", "p_low"):
            d = r[k]["mean"] - ref[k]["mean"]
            e = math.hypot(r[k]["sem"], ref[k]["sem"]) if r is not ref else r[k]["sem"]
            row[k] = (r[k]["mean"], r[k]["sem"], d / ref[k]["mean"], e / ref[k]["mean"])
        p, q = np.asarray(r["p_hist"]), np.asarray(ref["p_hist"])
        row["p_l1"] = float(np.sum(np.abs(p - q)) * (BINS[1] - BINS[0]))
        rows.append(row)
    # dt → 0 limit: weighted linear fit in dt over dt ≤ 0.05 (float64)
    limits = {}
    pts = [r for r in res["runs"] if r["dtype"] == "float64" and r["dt"] <= 0.05]
    for k in ("xmin", "stress", "p_low"):
        x = np.array([r["dt"] for r in pts])
        y = np.array([r[k]["mean"] for r in pts])
        w = 1.0 / np.array([r[k]["sem"] for r in pts])
        A = np.vstack([np.ones_like(x), x]).T * w[:, None]
        coef, *_ = np.linalg.lstsq(A, y * w, rcond=None)
        cov = np.linalg.inv(A.T @ A)
        chi2 = float(np.sum((A @ coef - y * w) ** 2)) / max(len(x) - 2, 1)
        limits[k] = {"value": float(coef[0]), "err": float(math.sqrt(cov[0, 0] * max(chi2, 1.0))),
                     "slope": float(coef[1]), "slope_err": float(math.sqrt(cov[1, 1] * max(chi2, 1.0)))}
    for row in rows:
        for k in ("xmin", "stress", "p_low"):
            lim = limits[k]
            # systematic error of dt from the fitted slope (the statistical noise of one run cancels)
            row[k + "_bias"] = (lim["slope"] * row["dt"] / lim["value"], lim["slope_err"] * row["dt"] / abs(lim["value"]))
    return rows, limits


def measure_exact(m, m_timing):
    out = {"runs": [measure(0.01, dtype, "auto", m, scheme="exact") for dtype in ("float64", "float32")]}
    t = timing_only(0.01, "auto", m_timing)
    d = Driven(scene((L, L), scheme="exact"))
    d.to_strain(2.0)
    te, events, _, _ = d.timed(m_timing)
    out["same_run_timing"] = {"avalanches": m_timing, "euler_0.01_s_per_1000": t["s_per_1000"],
                              "exact_s_per_1000": 1000 * te / m_timing, "exact_events_per_aval": events / m_timing}
    return out


def exact_rows(res, limits):
    """Rows of the exact scheme against the reference run and against the fitted dt → 0 limit."""
    ref = next(r for r in res["runs"] if r["dt"] == res["ref_dt"])
    rows = []
    for r in res.get("exact", {}).get("runs", []):
        row = {"dt": "exact", "dtype": r["dtype"], "s_per_1000": r["s_per_1000"], "steps": r["steps_per_avalanche"]}
        for k in ("xmin", "stress", "p_low"):
            d = r[k]["mean"] - ref[k]["mean"]
            row[k] = (r[k]["mean"], r[k]["sem"], d / ref[k]["mean"], math.hypot(r[k]["sem"], ref[k]["sem"]) / ref[k]["mean"])
            lim = limits[k]
            row[k + "_limit"] = ((r[k]["mean"] - lim["value"]) / lim["value"], math.hypot(r[k]["sem"], lim["err"]) / lim["value"])
        p, q = np.asarray(r["p_hist"]), np.asarray(ref["p_hist"])
        row["p_l1"] = float(np.sum(np.abs(p - q)) * (BINS[1] - BINS[0]))
        rows.append(row)
    return rows


def choose_dt(rows):
    """Cheapest float64 dt whose fitted bias of ⟨x_min⟩, flow stress and P(low x) is within 1%
    of the dt → 0 limit (at the fitted slope's central value)."""
    ok = [r for r in rows if r["dtype"] == "float64" and r["dt"] in DTS
          and all(abs(r[k + "_bias"][0]) <= 0.01 for k in ("xmin", "stress", "p_low"))]
    return max(ok, key=lambda r: r["dt"]) if ok else None


def pct(v, e):
    return f"{100 * v:+.2f} ± {100 * e:.2f}"


def default_scheme_section(res, limits, b) -> list[str]:
    """The paragraph that says which scheme is the default and why, from the measured rows."""
    erows = [r for r in exact_rows(res, limits) if r["dtype"] == "float64"] if "exact" in res else []
    if not erows or not b:
        return ["## Default scheme", "", "The exact scheme has not been measured here: the default "
                "(`numerics.scheme: auto`) still resolves to it where it applies (docs/architecture.md).", ""]
    e = erows[0]
    per = [(r["speedup_per_size_vs_euler_0.01"], r["speedup_per_size_vs_euler_0.05"]) for r in b["rows"]]
    lo1, hi1 = min(p[0] for p in per), max(p[0] for p in per)
    lo5, hi5 = min(p[1] for p in per), max(p[1] for p in per)
    verdict = "faster than both at every size" if lo5 > 1 else "not faster than Euler dt = 0.05 at every size"
    return ["## Default scheme", "",
            "`numerics.scheme: auto` (the default) runs the exact continuous-time scheme for the quasistatic "
            "Picard family and forward Euler elsewhere (time-driven drivers, laws the exact scheme does not "
            "integrate; docs/architecture.md). The measurements below are why: per unit of plastic strain the "
            f"exact scheme is {lo1:.1f}–{hi1:.1f}× faster than Euler at dt = 0.01 and {lo5:.1f}–{hi5:.1f}× "
            f"faster than at dt = 0.05 ({len(per)} sizes, 2D and 3D: {verdict}), and it has no dt bias: against "
            f"the fitted dt → 0 limit of Euler at L = {res['L']}, ⟨x_min⟩ {pct(*e['xmin_limit'])}%, flow stress "
            f"{pct(*e['stress_limit'])}%, P(x<0.05) {pct(*e['p_low_limit'])}% (float64), while Euler at "
            "dt = 0.01 is biased by the amounts in the table of the dt → 0 limit below. Under a strain rate or "
            "an imposed stress `numerics.scheme: exact` can be asked for: its speed against Euler's dt bias "
            "there is in docs/rheology.md.", ""]


def exact_bench_section(b):
    lines = ["", "### The exact scheme against Euler, per avalanche", "",
             "From `python benchmarks/bench_exact.py` (benchmarks/results/bench_exact.json): 2D Picard, "
             "Eshelby κ = 1, and 3D at L = 16, 32; per size, one process: the exact scheme runs the transient, "
             "its state is copied into two Euler runs (dt = 0.01 and 0.05), and the three run M avalanches each, "
             "interleaved in 8 chunks. Events: the exact scheme's activations, deactivations and syncs; Euler's "
             "integration steps. ×E = time per avalanche of Euler over the exact scheme's; per size = the same "
             "per unit of plastic strain (each run draws its own avalanches; the size distribution is broad, "
             "±size is the relative standard error of the exact run's mean avalanche size). "
             f"Total {b['wall_s'] / 60:.0f} min on the 2-core machine shared with other jobs (load average 2.5 "
             "to 6 during the run): the ratios compare runs made at the same time (two runs of the whole benchmark, "
             "at different loads, differed by up to about 30 % in them); absolute times are inflated by the load. "
             "Transients (loaded strain reached): "
             + ", ".join(f"{r['dim']}D L={r['L']}: {r['transient_strain']:.2f}" for r in b["rows"] if "transient_asked" in r)
             + ".", "",
             "| system | L | M | exact ms/aval | events/aval | µs/event | proposals/aval | Euler 0.01 ms/aval | "
             "steps/aval | Euler 0.05 ms/aval | steps/aval | ×E 0.01 | ×E 0.05 | ×E 0.01 per size | "
             "×E 0.05 per size | ±size |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in b["rows"]:
        e, a1, a5 = r["exact"], r["euler_0.01"], r["euler_0.05"]
        lines.append(f"| {r['dim']}D | {r['L']} | {r['avalanches']} | {e['ms_per_aval']:.3g} | {e['events_per_aval']:.1f} | "
                     f"{e['us_per_event']:.1f} | {e['proposals_per_aval']:.0f} | {a1['ms_per_aval']:.3g} | "
                     f"{a1['events_per_aval']:.0f} | {a5['ms_per_aval']:.3g} | {a5['events_per_aval']:.0f} | "
                     f"{r['speedup_vs_euler_0.01']:.1f} | {r['speedup_vs_euler_0.05']:.2f} | "
                     f"{r['speedup_per_size_vs_euler_0.01']:.1f} | {r['speedup_per_size_vs_euler_0.05']:.2f} | "
                     f"{100 * e['size_rel_sem']:.0f}% |")
    t = next((r for r in b["rows"] if r["dim"] == 2 and r["L"] == 256), None)
    if t:
        a = t["speedup_per_size_vs_euler_0.01"]
        c = t["speedup_per_size_vs_euler_0.05"]
        lines += ["", f"Targets at L = 256 (per unit of plastic strain): ≥ 5× faster than Euler dt = 0.01 — {a:.1f}×, "
                  f"{'reached' if a >= 5 else 'not reached'}; faster than Euler dt = 0.05 — {c:.2f}×, "
                  f"{'reached' if c > 1 else 'not reached'}; its dt bias is zero (table above)."]
    return lines


def local_scale_section(b):
    """The local scheme against the exact scheme (benchmarks/bench_scale.py)."""
    lines = ["", "### The local scheme against the exact scheme, by size", "",
             "From `python benchmarks/bench_scale.py` (benchmarks/results/bench_scale.json): 2D Picard, Eshelby "
             "κ = 1, and 3D; per size, one process: the state of a steady-state run (`--state RUN.h5`, named in "
             "the column state: a campaign's run file) or, where none is named, of a transient of the local scheme (capped in "
             "wall time: the loaded strain reached is in the table) is copied into a run of the exact scheme and "
             "a fresh run of the local scheme, and the two "
             "run M avalanches each, interleaved in 4 chunks. Times are CPU times of the process (the 2-core "
             "machine was shared and loaded, by how much for each row is in the notes: wall times were up to "
             "2–10× longer and erratic). "
             "passes = ms per avalanche over one compiled read+write of the stress at that size (floor µs, "
             "measured in the same process); × = exact over local, per avalanche and per unit of plastic strain "
             "(the two draw different avalanches; at small M the mean sizes differ by tens of %). Local counters "
             "per avalanche: relists (candidate listings), boxes visited, columns added to σ.", "",
             "| system | L | state | M | strain | floor µs | exact ms/aval | passes | S | local ms/aval | passes | S | "
             "relists | boxes | columns | × per aval | × per strain | peak MiB |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in b.get("rows", []):
        e, lo = r["exact"], r["local"]
        c = lo["counts_per_aval"]
        lines.append(f"| {r['dim']}D | {r['L']} | {r.get('state') or 'transient'} | {r['avalanches']} | "
                     f"{r['transient_strain']:.2f} | "
                     f"{r['floor_pass_us']:.1f} | {e['ms_per_aval']:.3g} | {e['floor_passes_per_aval']:.0f} | "
                     f"{e['mean_size']:.1f} | {lo['ms_per_aval']:.3g} | {lo['floor_passes_per_aval']:.0f} | "
                     f"{lo['mean_size']:.1f} | {c['relists']:.0f} | {c['nodes']:.0f} | {c['columns']:.0f} | "
                     f"{r['speedup']:.1f} | {r['speedup_per_strain']:.1f} | {r['peak_rss_mib']:.0f} |")
    if b.get("notes"):
        lines += ["", f"Notes: {b['notes']}"]
    for m in b.get("memory", []):
        if "peak_rss_mib" in m:
            lines += ["", f"Memory at {m['dim']}D L = {m['L']} (N = {m['N']}): a local run built and three avalanches "
                      f"from its initial state peak at {m['peak_rss_mib']:.0f} MiB resident (the local scheme's work "
                      f"bundle: {m['work_bundle_mib']:.0f} MiB)."]
    bd = [r for r in b.get("rows", []) if r["local"].get("breakdown")]
    if bd:
        lines += ["", "Where the local scheme's time goes (rows measured from a steady state, `--state`): its counters per "
                  "avalanche times the pieces timed alone on the same state: the tree's builds (one per avalanche "
                  "and one per sync; one pass over σ and the thresholds), the columns (each inactive source's strain "
                  "added to σ once; timed as 8 columns in one pass less the same pass without them), and the rest "
                  "(the listings' descents, proposals and the block spectra); ms per avalanche, and in floor passes "
                  "(one tree build, one column).", "",
                  "| system | L | local ms/aval | syncs | trees ms | columns | columns ms | rest ms | tree passes | "
                  "column passes |", "|---|---|---|---|---|---|---|---|---|---|"]
        for r in bd:
            lo = r["local"]
            x, c = lo["breakdown"], lo["counts_per_aval"]
            lines.append(f"| {r['dim']}D | {r['L']} | {lo['ms_per_aval']:.3g} | {c['syncs']:.1f} | "
                         f"{x['trees_ms_per_aval']:.3g} ({100 * x['trees_ms_per_aval'] / lo['ms_per_aval']:.0f}%) | "
                         f"{c['columns']:.0f} | {x['columns_ms_per_aval']:.3g} "
                         f"({100 * x['columns_ms_per_aval'] / lo['ms_per_aval']:.0f}%) | "
                         f"{x['rest_ms_per_aval']:.3g} ({100 * x['rest_ms_per_aval'] / lo['ms_per_aval']:.0f}%) | "
                         f"{x['tree_passes']:.1f} | {x['column_passes']:.1f} |")
    if b.get("limits"):
        lines += ["", b["limits"]]
    if b.get("far_rows"):
        lines += ["", "The far field deferred across avalanches (`numerics.far_patch`, experimental; "
                  "`python benchmarks/bench_scale.py --sizes 2:L --state RUN.h5 --far R --far-sources F`): the same "
                  "state copied into the exact scheme, the local scheme and the local scheme with `far_patch: R` and "
                  "`far_sources: F`, M avalanches each, interleaved; CPU ms per avalanche; boxes visited and sites "
                  "tested by the listings per avalanche; local / far = how much faster the deferral is (below 1: "
                  "slower).", "",
                  "| system | L | state | M | R | F | exact ms | local ms | far ms | local / far | boxes local | "
                  "boxes far | tests local | tests far | near columns | settles | code |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in b["far_rows"]:
            lo, lf = r["local"], r["local_far"]
            c, f = lo["counts_per_aval"], lf["counts_per_aval"]
            lines.append(f"| {r['dim']}D | {r['L']} | {r.get('state') or 'transient'} | {r['avalanches']} | "
                         f"{lf['far_patch']} | {lf['far_sources']} | {r['exact']['ms_per_aval']:.3g} | "
                         f"{lo['ms_per_aval']:.3g} | {lf['ms_per_aval']:.3g} | {r['far_over_local']:.2f} | "
                         f"{c['nodes']:.0f} | {f['nodes']:.0f} | {c['leaf_tests']:.0f} | {f['leaf_tests']:.0f} | "
                         f"{f['near_columns']:.1f} | {f.get('far_flushes', 0.0):.2f} | {r.get('commit', '?')} |")
        if b.get("far_notes"):
            lines += ["", b["far_notes"]]
    if b.get("ep_run"):
        runs = b["ep_run"]
        base = "base_exact_s" in runs[0]
        start = next((r for r in runs if "start_s" in r), None)
        lines += ["", "`ep run` end to end (build, transient to strain 1, observables xmin, avalanches, stress, "
                  "output), wall time of the process, same scene under each scheme (`auto`, the default, runs "
                  f"exact here), the least of {runs[0].get('repeats', 1)} runs of each, interleaved"
                  + (f" with those of the code of {b.get('ep_run_baseline_commit')} (base)" if base else "")
                  + f", code of {b.get('ep_run_commit', '?')}"
                  + (f"; the start alone (one avalanche, no transient) took {start['start_s']:.2f} s"
                     + (f" against {start['base_start_s']:.2f} s before" if base else "") if start else "")
                  + ":", "",
                  "| L | avalanches | local s | exact s | Euler dt = 0.05 s | Euler / exact | Euler / local |"
                  + (" exact: base / this | Euler: base / this |" if base else ""),
                  "|---|---|---|---|---|---|---|" + ("---|---|" if base else "")]
        for r in runs:
            lines.append(f"| {r['L']} | {r['avalanches']} | {r['local_s']:.1f} | {r['exact_s']:.1f} | {r['euler_s']:.1f} | "
                         f"{r['euler_s'] / r['exact_s']:.2f} | {r['euler_over_local']:.2f} |"
                         + (f" {r['exact_base_over_this']:.2f} | {r['euler_base_over_this']:.2f} |" if base else ""))
        if b.get("ep_run_notes"):
            lines += ["", b["ep_run_notes"]]
    if b.get("ep_run_observables"):
        runs = b["ep_run_observables"]
        base = "base_all_ms_per_aval" in runs[0]
        lines += ["", "`ep run` per avalanche at large L (`python benchmarks/bench_scale.py --ep-run-observables"
                  + (" --baseline DIR`" if base else "`") + f", code of {b.get('ep_run_observables_commit', '?')}"
                  + (" against the code of the baseline, interleaved" if base else "")
                  + "): the scene of the ep run rows under the local scheme from a cold start (no transient), with "
                  "the default scene's observables (xmin, P(x) after every avalanche, avalanches, stress) and without "
                  "P(x); (t(M) − t(1)) / (M − 1) of the subprocess's CPU time (user + system), the least of "
                  f"{runs[0].get('repeats', 1)} runs. P(x) = the difference of the two.", "",
                  "| L | M | all ms/aval | without P(x) | P(x) ms/aval |"
                  + (" base: all | base: P(x) | all: base / this |" if base else ""),
                  "|---|---|---|---|---|" + ("---|---|---|" if base else "")]
        for r in runs:
            lines.append(f"| {r['L']} | {r['avalanches']} | {r['all_ms_per_aval']:.2f} | {r['no_px_ms_per_aval']:.2f} | "
                         f"{r['px_ms_per_aval']:.2f} |"
                         + (f" {r['base_all_ms_per_aval']:.2f} | {r['base_px_ms_per_aval']:.2f} | "
                            f"{r['all_base_over_this']:.2f} |" if base else ""))
        if b.get("ep_run_observables_notes"):
            lines += ["", b["ep_run_observables_notes"]]
    return lines


def _short(name: str) -> str:
    """A function's name in the profile table: the module path of the engine dropped, a generated loop named by
    its template."""
    import re

    name = re.sub(r"^_ep_(\w+?)_template_[0-9a-f]+\.", r"\1 loop: ", name)
    name = name.replace("epframework.engine.", "").replace("libscipy_openblas", "LAPACK (openblas)")
    return re.sub(r"(-[0-9a-f]{8})?\.so[.0-9]*$|\.cpython-311-x86_64-linux-gnu\.so$", "", name)


def profile_section(p):
    """Where the compiled loops spend their time (benchmarks/profile_loop.py)."""
    lines = ["", "### Where the time goes, sampled", "",
             "From `python benchmarks/profile_loop.py` (benchmarks/results/profile_loop.json): load + relax of M "
             "avalanches sampled by Linux `perf` (999 Hz, CPU time of the process; the 2-core machine shared with a "
             "campaign), each sample attributed to the compiled function whose code holds it (what numba inlined "
             "into a function counts as that function) or to the library it fell in: LAPACK (the block spectra), "
             "libpython (the Python around the loops), `NRT_incref`/`NRT_decref` (numba's reference counts of arrays). "
             "The state is a campaign's steady state where one is named, else a run after a transient to strain 0.5. "
             "Shares of at least 2 %:", "",
             "| scheme | system | L | state | M | ms/aval | S | samples | shares |", "|---|---|---|---|---|---|---|---|---|"]
    for r in p["rows"]:
        top = ", ".join(f"{_short(k)} {100 * v:.0f}%" for k, v in r["shares"].items() if v >= 0.02)
        state = Path(r["state"]).name if r["state"] else "transient"
        lines.append(f"| {r['scheme']} | {r['dim']}D | {r['L']} | {state} | {r['avalanches']} | "
                     f"{r['us_per_avalanche'] / 1e3:.3g} | {r['plastic_strain_per_avalanche']:.1f} | {r['samples']} | "
                     f"{top} |")
    if p.get("notes"):
        lines += ["", p["notes"]]
    return lines


def event_section(b):
    """The event-driven scheme against the frozen loop of a column pass then a scan, per failure."""
    rows = [r for r in b["rows"] if r["rule"] == "event_driven" and "engine_us_per_failure" in r]
    lines = ["", "### The event-driven scheme, per failure", "",
             "From `python benchmarks/bench.py --engine --parts event` (benchmarks/results/bench_engine_event.json): "
             "rule `event_driven` (random order, imposed strain) on 2D L × L, after a transient of failures per site "
             "(0.5 at L = 512, else 1), the same avalanches replayed chunk by chunk from a snapshot with the engine's "
             "loop and with the frozen loop `tests/frozen_event_loop.py`, best CPU time of 5 interleaved replays "
             "(the two are bit-identical, so they run the same failures). The frozen loop pays per failure one pass "
             "that adds the kernel column and one scan of the lattice for the unstable sites; the engine lists the "
             "unstable sites in the column's own pass, row by row while the row is in cache (a branch-free count, "
             "then a listing of the rare rows with one), so each failure streams σ, the thresholds and the kernel "
             "once. Before that fusion the engine's loop and the frozen one took the same time (×1.00–1.04, "
             "docs/architecture.md). At L = 64, where σ, the thresholds and the kernel (32 KiB each) stay in cache, "
             "the fusion saves nothing; the saving grows as the arrays leave the caches. A failure still costs one "
             "O(N) pass: the column of its stress drop is added to every site at once.", "",
             "| L | avalanches | failures | engine µs/failure | frozen µs/failure | engine / frozen |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['L']} | {r['avalanches']} | {r['steps']} | {r['engine_us_per_failure']:.1f} | "
                     f"{r['old_us_per_failure']:.1f} | {r['ratio']:.2f} |")
    la = b.get("load_average")
    lines += ["", f"{b['note']}." + (f" Load average {la[0]:.1f} at the start and {la[1]:.1f} at the end, on "
                                     f"{b['cpus']} cores." if la else "")]
    return lines


def render(res, bench=None, bench_exact=None, bench_scale=None, bench_event=None, profile=None):
    rows, limits = analyse(res)
    best = choose_dt(rows)
    lines = ["# Performance", "",
             "Generated by `python benchmarks/speed_vs_error.py` (results in `benchmarks/results/`); "
             "the benchmark table comes from `python benchmarks/bench.py`. Do not edit by hand.", ""]
    lines += default_scheme_section(res, limits, bench_exact)
    if bench:
        lines += bench_section(bench)
    lines += [
        "## Speed against error", "",
        f"2D Picard, Eshelby κ = 1, L = {res['L']} (N = {res['L'] ** 2}), seed {res['seed']}, transient to "
        f"loaded strain 2, then {res['runs'][0]['avalanches']} measured avalanches per run "
        f"(total {res['wall_s'] / 60:.1f} min). Reference: dt = {res['ref_dt']}, float64. "
        "`P(x<0.05)` is P(x) averaged over [0, 0.05]; `L1(P)` is ∫|P − P_ref| dx on [0, 1] "
        "(its noise floor is the value two statistically equivalent runs give). "
        "Errors are block-averaged standard errors; relative differences are (run − reference)/reference.", "",
        "| dt | dtype | s / 1000 aval | steps/aval | ⟨x_min⟩ | Δ⟨x_min⟩ % | Δ flow stress % | Δ P(x<0.05) % | L1(P) |",
        "|---|---|---|---|---|---|---|---|---|"]
    erows = exact_rows(res, limits)
    for r in sorted(rows, key=lambda r: (r["dtype"], -r["dt"])) + erows:
        lines.append(f"| {r['dt']} | {r['dtype']} | {r['s_per_1000']:.2f} | {r['steps']:.0f} | "
                     f"{r['xmin'][0]:.5f} ± {r['xmin'][1]:.5f} | {pct(*r['xmin'][2:])} | {pct(*r['stress'][2:])} | "
                     f"{pct(*r['p_low'][2:])} | {r['p_l1']:.4f} |")
    if erows:
        e = res["exact"]
        t = e["same_run_timing"]
        lines += ["", f"Rows `exact`: the continuous-time scheme (`numerics.scheme: exact`, no time step; steps/aval = "
                  f"its events: activations, deactivations and syncs), same scene, seed and number of avalanches, "
                  f"measured later than the Euler rows (`--exact`), so its s / 1000 aval is not comparable to theirs; "
                  f"in one process at the same load it took {t['exact_s_per_1000']:.2f} s / 1000 avalanches against "
                  f"{t['euler_0.01_s_per_1000']:.2f} for Euler dt = 0.01 "
                  f"({t['euler_0.01_s_per_1000'] / t['exact_s_per_1000']:.1f}× faster; {t['avalanches']} avalanches each). "
                  "Against the fitted dt → 0 limit below (relative difference ± combined error): "
                  + "; ".join(f"{r['dtype']}: ⟨x_min⟩ {pct(*r['xmin_limit'])}%, flow stress {pct(*r['stress_limit'])}%, "
                              f"P(x<0.05) {pct(*r['p_low_limit'])}%" for r in erows) + "."]
    if bench_exact:
        lines += exact_bench_section(bench_exact)
    if bench_scale:
        lines += local_scale_section(bench_scale)
    if profile:
        lines += profile_section(profile)
    if bench_event:
        lines += event_section(bench_event)
    lines += ["", "### The dt → 0 limit", "",
              "Weighted linear fit `value(dt) = value(0) + slope·dt` of the float64 runs with dt ≤ 0.05 "
              "(forward Euler is first order); the bias of a dt is `slope·dt / value(0)` — it uses all "
              "runs, so it is less noisy than one run's difference to the reference.", "",
              "| observable | dt → 0 | slope | bias at dt=0.2 | 0.1 | 0.05 | 0.02 | 0.01 |", "|---|---|---|---|---|---|---|---|"]
    f64 = {r["dt"]: r for r in rows if r["dtype"] == "float64"}
    names = {"xmin": "⟨x_min⟩", "stress": "flow stress", "p_low": "P(x<0.05)"}
    for k in ("xmin", "stress", "p_low"):
        lim = limits[k]
        lines.append(f"| {names[k]} | {lim['value']:.5g} ± {lim['err']:.2g} | {lim['slope']:.3g} ± {lim['slope_err']:.2g} | "
                     + " | ".join(pct(*f64[dt][k + "_bias"]) for dt in DTS) + " |")
    lines += ["", "### Propagation variants (timing only; same physics to round-off)", "",
              "| dt | columns only (s/1000) | FFT only (s/1000) | auto (s/1000) | FFT only / auto |", "|---|---|---|---|---|"]
    t = {(r["dt"], str(r["fft_threshold"])): r for r in res["timing"]}
    for dt in DTS:
        c, f, a = t[(dt, str(10**9))], t[(dt, "0")], t[(dt, "auto")]
        lines.append(f"| {dt} | {c['s_per_1000']:.2f} | {f['s_per_1000']:.2f} | {a['s_per_1000']:.2f} | "
                     f"{f['s_per_1000'] / a['s_per_1000']:.1f} |")
    f32 = {r["dt"]: r for r in rows if r["dtype"] == "float32"}
    lines += ["", "### float32 against float64", "",
              "| dt | Δ⟨x_min⟩ % (f32 − f64)/f64 | Δ flow stress % | time f32 / f64 |", "|---|---|---|---|"]
    for dt in DTS:
        a, b = f64[dt], f32[dt]
        dx = (b["xmin"][0] - a["xmin"][0]) / a["xmin"][0]
        ex = math.hypot(a["xmin"][1], b["xmin"][1]) / a["xmin"][0]
        ds = (b["stress"][0] - a["stress"][0]) / a["stress"][0]
        es = math.hypot(a["stress"][1], b["stress"][1]) / a["stress"][0]
        lines.append(f"| {dt} | {pct(dx, ex)} | {pct(ds, es)} | {b['s_per_1000'] / a['s_per_1000']:.2f} |")
    lines += ["", "### Default dt", ""]
    if best is not None:
        lines.append(f"**dt = {best['dt']}**: the cheapest dt whose fitted bias of ⟨x_min⟩, flow stress and "
                     f"P(x<0.05) is within 1% of the dt → 0 limit "
                     f"(⟨x_min⟩ {pct(*best['xmin_bias'])}%, flow stress {pct(*best['stress_bias'])}%, "
                     f"P(x<0.05) {pct(*best['p_low_bias'])}%; {best['s_per_1000']:.2f} s per 1000 avalanches at L = {res['L']}).")
    else:
        lines.append("No dt in the list is within 1% of the dt → 0 limit on all three observables.")
    lines += ["", "Resolution: the statistical error of ⟨x_min⟩ in one run is "
              f"{100 * f64[0.05]['xmin'][1] / f64[0.05]['xmin'][0]:.2f}% and of the fitted dt → 0 limit "
              f"{100 * limits['xmin']['err'] / limits['xmin']['value']:.2f}%, so biases below about that level are "
              "not resolved; the bias of a dt comes from the fitted slope, whose error is given above.", ""]
    return "\n".join(lines), best


def bench_section(b):
    lines = ["## Benchmark (2D and 3D Picard, quasistatic steady state)", "", b.get("note", ""), "",
             "The development machine (2 cores) is shared with other jobs: the ratios of repeated runs varied "
             "by up to about 30%, the per-step costs more; every ratio below compares numbers taken in the "
             "same process, one size right after the other.", "",
             "| system | L | N | aval/s | µs/step | columns/step | FFT steps/aval | peak MiB | ×numpy (a) | µs/step 1 site | floor µs | ×floor (b) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in b["rows"]:
        a = f"{r['speedup_vs_numpy']:.1f}" if r.get("speedup_vs_numpy") else "–"
        lines.append(f"| {r['dim']}D | {r['L']} | {r['N']} | {r['aval_per_s']:.1f} | {r['us_per_step']:.1f} | "
                     f"{r['columns_per_step']:.2f} | {r['fft_per_aval']:.2f} | {r['peak_mib']:.1f} | {a} | "
                     f"{r['us_per_step_one_site']:.2f} | {r['floor_us']:.2f} | {r['one_site_over_floor']:.2f} |")
    t = next((r for r in b["rows"] if r["dim"] == 2 and r["L"] == 256), None)
    if t:
        a_ok = "reached" if t["speedup_vs_numpy"] >= 10 else "not reached"
        b_ok = "reached" if t["one_site_over_floor"] <= 3 else "not reached"
        lines += ["", f"Targets at L = 256 (2D steady state): ≥ 10× faster per avalanche than the numpy baseline — "
                  f"{t['speedup_vs_numpy']:.0f}×, {a_ok}; µs per step with one active site ≤ 3× the memory floor — "
                  f"{t['one_site_over_floor']:.2f}×, {b_ok}.",
                  "",
                  "What limits it: with few active sites a step is one sweep over the stress array that also "
                  "streams the kernel (three arrays: read σ, write σ, read G) while the floor moves two, so the "
                  "ideal ratio is about 1.5; every further active site adds one kernel sweep on the same σ row; "
                  "the unstable-site listing and the switching pass cost little because only listed sites are "
                  "visited. In steady state a step has a few active sites (columns/step) and some avalanches "
                  "pass the FFT crossover; the numpy baseline pays a full FFT pair and ~10 array passes per "
                  "step whatever the activity, hence the gap. At L = 512 the arrays (2 MiB each) leave the L2 "
                  "cache, and both the floor and the column sweeps become bound by L3 bandwidth."]
    sc = b.get("scaling")
    if sc:
        lines += ["", f"Cost per avalanche against N (2D, L = {sc['L'][0]}…{sc['L'][-1]}): "
                  f"∝ N^{sc['exponent_avalanche']:.2f} (per step ∝ N^{sc['exponent_step']:.2f}, "
                  f"steps per avalanche ∝ N^{sc['exponent_steps']:.2f})."]
    lines.append("")
    return lines


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--avalanches", type=int, default=40_000)
    ap.add_argument("--timing-avalanches", type=int, default=2000)
    ap.add_argument("--render", action="store_true", help="only rewrite docs/performance.md")
    ap.add_argument("--exact", action="store_true", help="only (re)measure the exact scheme's rows")
    a = ap.parse_args()
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / "speed_vs_error.json"
    old = json.loads(path.read_text()) if path.exists() else {}
    if a.exact:
        old["exact"] = measure_exact(old["runs"][0]["avalanches"], 20_000)
        path.write_text(json.dumps(old))
    elif not a.render:
        res = run(a.avalanches, a.timing_avalanches)
        if "exact" in old:  # kept: measured by --exact
            res["exact"] = old["exact"]
        path.write_text(json.dumps(res))
    res = json.loads(path.read_text())
    bpath = RESULTS / "bench.json"
    bench = json.loads(bpath.read_text()) if bpath.exists() else None
    epath = RESULTS / "bench_exact.json"
    bench_exact = json.loads(epath.read_text()) if epath.exists() else None
    spath = RESULTS / "bench_scale.json"
    bench_scale = json.loads(spath.read_text()) if spath.exists() else None
    vpath = RESULTS / "bench_engine_event.json"
    bench_event = json.loads(vpath.read_text()) if vpath.exists() else None
    ppath = RESULTS / "profile_loop.json"
    profile = json.loads(ppath.read_text()) if ppath.exists() else None
    text, best = render(res, bench, bench_exact, bench_scale, bench_event, profile)
    DOC.write_text(text)
    print(f"wrote {DOC}; chosen dt: {best['dt'] if best else None}")


if __name__ == "__main__":
    main()
