"""Transient check from a finished run: the number of avalanches per bin of loaded strain (transient
included, from the ``stress`` observable's ``strain`` series). Once the state is steady the count per bin
is flat within its Poisson error; a cold start shows fewer avalanches per unit strain.

    python docs/figures/avalanche_rate.py runs/fss_cubic3d_32_paper/shape32x32x32_seed1.h5 [...] [--bin 20]

(used for the 32³ soft-axes runs in docs/paper_results.md: flat within 0.5 % from a strain of 80 on)
"""
from __future__ import annotations

import argparse

import h5py
import numpy as np


def counts(path: str, width: float) -> tuple[np.ndarray, np.ndarray]:
    """Avalanches per strain bin of ``width``: (left edges, counts); the last, partial bin is dropped."""
    with h5py.File(path, "r") as f:
        strain = f["observables/stress/strain"][()]
    edges = np.arange(0.0, float(strain[-1]) - width + 1e-12, width)
    c, _ = np.histogram(strain, np.append(edges, edges[-1] + width))
    return edges, c


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--bin", type=float, default=20.0, help="strain per bin")
    a = ap.parse_args()
    for path in a.runs:
        edges, c = counts(path, a.bin)
        late = c[len(c) // 2:].mean()  # the second half of the run as the steady reference
        print(path)
        for e, n in zip(edges, c, strict=True):
            print(f"  strain {e:7.1f} … {e + a.bin:7.1f}: {n:8d}  ({100 * (n / late - 1):+.1f} % of the second half's "
                  f"mean, Poisson ± {100 / np.sqrt(late):.1f} %)")


if __name__ == "__main__":
    main()
