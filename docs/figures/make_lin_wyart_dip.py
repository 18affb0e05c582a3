"""Is θ(Σ) of the Lin–Wyart arrested states non-monotonic? The low-Σ part of ``make_lin_wyart_theta.py`` with
many more seeds.

``make_lin_wyart_theta.py`` (48 seeds per Σ) finds θ(Σ) rising from Σ ≈ 0.3 to Σ_Y by 8.9 combined errors, and a
drop between Σ = 0.1 and 0.3 of only 1.2: it cannot tell a dip from noise. Here the same quenches (N = 10⁴,
w = 0.5, the same windows and maximum-likelihood θ with its jackknife error over the seeds; seeds 1…48 are the
states of that script) are run at Σ = 0.1 … 0.4 with ``--seeds`` seeds each (default 320: a drop of the size
seen would then be about 3 combined errors). ``shape_of_theta`` of that script gives the verdict: the largest
rise and drop in combined errors, non-monotonic when both exceed 3. Runs are cached as in that script
(``runs/lin_wyart_theta/``). Writes ``docs/figures/lin_wyart_dip.json`` and ``docs/figures/lin_wyart_dip.png``.

    NUMBA_NUM_THREADS=1 python docs/figures/make_lin_wyart_dip.py            # ~35 min on one core
    NUMBA_NUM_THREADS=1 python docs/figures/make_lin_wyart_dip.py --quick    # a smoke test, N = 1000, 8 seeds
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import make_lin_wyart_theta as lw  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a smoke test (writes into runs/lin_wyart_theta/)")
    ap.add_argument("--n", type=int, default=10000)
    ap.add_argument("--sigmas", type=float, nargs="+", default=[0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4])
    ap.add_argument("--seeds", type=int, default=320)
    ap.add_argument("--w", type=float, default=0.5)
    ap.add_argument("--cap", type=float, default=4.0)
    a = ap.parse_args()
    if a.quick:
        a.n, a.sigmas, a.seeds = 1000, [0.1, 0.3], 8
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    lw.CACHE.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    rows, _ = lw.run_quench(a, a.n, a.sigmas, a.w, list(range(1, a.seeds + 1)))
    keys = [f"theta_{lo:g}_{hi:g}" for lo, hi in lw.WINDOWS]
    out = {"model": "Lin–Wyart eq. 8, A = 0.1, mu = 1, M_N = N, x_reset = 1, zero-sum kicks; arrested states of a quench",
           "N": a.n, "w": a.w, "seeds": a.seeds, "rows": rows,
           "shape": {k: lw.shape_of_theta(rows, k) for k in keys if sum(1 for r in rows if r.get(k) and r[k][1]) >= 3},
           "window": "theta_0.001_0.1", "minutes": round((time.time() - t0) / 60, 1)}
    dest = lw.CACHE if a.quick else HERE
    (dest / "lin_wyart_dip.json").write_text(json.dumps(out, indent=1) + "\n")
    figure(out, keys, dest)
    s = out["shape"].get(out["window"], {})
    print(f"done in {out['minutes']} min; {out['window']}: largest rise {s.get('max_rise_sigma')}σ, "
          f"largest drop {s.get('max_drop_sigma')}σ, non-monotonic {s.get('non_monotonic')}")


def figure(out: dict, keys: list[str], dest: Path) -> None:
    """θ against Σ in each window, with the jackknife errors."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for k, mk in zip(keys, "osd^v", strict=False):
        q = [r for r in out["rows"] if r.get(k) and r[k][1] is not None]
        ax.errorbar([r["Sigma"] for r in q], [r[k][0] for r in q], [r[k][1] for r in q], fmt=mk + "-", ms=4, capsize=2,
                    label=f"[{k.split('_')[1]}, {k.split('_')[2]}]" + (" (the table's)" if k == out["window"] else ""))
    ax.axhline(0, color="k", lw=0.5)
    ax.set(xlabel="Σ", ylabel="θ (maximum likelihood, jackknife error)",
           title=f"Lin–Wyart arrested states, N = {out['N']}, {out['seeds']} seeds per Σ")
    ax.legend(fontsize=7, title="window of x", title_fontsize=7)
    fig.tight_layout()
    fig.savefig(dest / "lin_wyart_dip.png", dpi=100)


if __name__ == "__main__":
    main()
