"""Cost estimate of the paper-scale campaigns from a short timed run of each campaign's largest point.

For every ``configs/sweeps/*_paper.yaml`` the two largest lattices with at most ``--max-n`` sites (seed 1,
one thread) are run three times each, with a transient strain ``t1 = min(campaign's, --transient)``: once with 1
measured avalanche (time ``A``), with transient ``2 t1`` and 1 avalanche (time ``C``) and with transient
``2 t1`` and ``--avalanches`` more (time ``B``), all times from the run's own clock (``/timing``):
``(C − A) / t1`` is the cost per unit of transient strain, ``(B − C) / --avalanches`` the cost per
avalanche after a transient ``2 t1``. Both are extrapolated to
every point of the campaign as powers of N fitted through the two sizes, and a point costs
``transient_strain × (A/t1)(N) + avalanches × cost_per_avalanche(N)``. Not measured: whether the avalanches after ``t1`` are steady (in 3D they are
not yet), and the other load on the machine makes the wall times noisy: treat the numbers as good to a factor of about 2.

    NUMBA_NUM_THREADS=1 python docs/figures/time_paper_points.py  # writes docs/figures/paper_cost.json
"""
from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import h5py
import yaml

ROOT = Path(__file__).resolve().parents[2]


def points(sweep: dict) -> list[dict]:
    keys = list(sweep["grid"])
    return [dict(zip(keys, v, strict=True)) for v in itertools.product(*(sweep["grid"][k] for k in keys))]


def measure(timed, shape: tuple, t1: float, n_av: int, name: str) -> tuple[int, float, float]:
    """(N, seconds per unit of transient strain, seconds per avalanche) of one lattice from three runs."""
    wall_a = timed(shape, 1, t1)
    wall_b = timed(shape, n_av + 1, 2 * t1)
    wall_c = timed(shape, 1, 2 * t1)
    if not (wall_c > wall_a and wall_b > wall_c):
        raise RuntimeError(f"{name} {list(shape)}: timings {wall_a:.2f}, {wall_c:.2f}, {wall_b:.2f} s not increasing "
                           "(runs too short for the noise: raise --transient / --avalanches)")
    return math.prod(shape), (wall_c - wall_a) / t1, (wall_b - wall_c) / n_av


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--avalanches", type=int, default=500)
    ap.add_argument("--transient", type=float, default=1.0)
    ap.add_argument("--max-n", type=int, default=16384, help="time the two largest sizes with at most this many sites")
    ap.add_argument("--only", default="", help="substring of the sweep file names to time")
    ap.add_argument("--out", default=str(ROOT / "docs/figures/paper_cost.json"))
    a = ap.parse_args()
    out = {}
    for f in sorted((ROOT / "configs/sweeps").glob("*_paper.yaml")):
        if a.only not in f.name or "1024" in f.name:  # the optional L = 1024 point: see fss_picard2d_paper
            continue
        sweep = yaml.safe_load(f.read_text())
        pts = points(sweep)
        shapes = sorted({tuple(p["lattice.shape"]) for p in pts}, key=math.prod)
        timed_shapes = [s for s in shapes if math.prod(s) <= a.max_n][-2:]
        if len(timed_shapes) < 2:
            print(f.name, "needs two sizes with N <= --max-n")
            continue
        scene = (f.parent / sweep["scene"]).resolve()
        sets = dict(sweep.get("set", {}))
        full_trans = float(sets.get("driver.transient_strain", 0.0))
        n_meas = int(sets.get("driver.avalanches", 0))
        t1 = min(full_trans, a.transient)

        def timed(shape: tuple, n_av: int, strain: float, scene: Path = scene, sets: dict = sets, f: Path = f) -> float:
            with tempfile.TemporaryDirectory() as tmp:
                cmd = [sys.executable, "-m", "epframework.cli", "run", str(scene), "-q", "-o", str(Path(tmp) / "t.h5"),
                       "--set", f"lattice.shape={json.dumps(list(shape))}", "--set", "seed=1",
                       "--set", f"driver.avalanches={n_av}", "--set", f"driver.transient_strain={strain}"]
                cmd += [x for k, v in sets.items() if k not in ("driver.avalanches", "driver.transient_strain")
                        for x in ("--set", f"{k}={v}")]
                r = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "NUMBA_NUM_THREADS": "1"})
                if r.returncode != 0:
                    raise RuntimeError(f"{f.name}: {r.stderr.strip()[-300:]}")
                with h5py.File(Path(tmp) / "t.h5") as g:  # the run's own clock (no start-up)
                    return float(g["timing"].attrs["wall_s"])

        meas = []
        try:
            meas = [measure(timed, shape, t1, a.avalanches, f.name) for shape in timed_shapes]
            out[f.name] = estimate(meas, timed_shapes, full_trans, n_meas, pts, shapes)
        except RuntimeError as exc:
            out[f.name] = {"error": str(exc)}
        print(f.name, json.dumps(out[f.name]))
        prev = json.loads(Path(a.out).read_text()) if Path(a.out).exists() else {}
        prev.update(out)
        Path(a.out).write_text(json.dumps(prev, indent=1) + "\n")


def estimate(meas, timed_shapes, full_trans: float, n_meas: int, pts: list[dict], shapes: list) -> dict:
    """Extrapolate the two timed sizes to every point of the campaign as powers of N."""
    (n1, tr1, av1), (n2, tr2, av2) = meas
    b_tr = math.log(tr2 / tr1) / math.log(n2 / n1)  # cost per unit transient strain ~ N^b_tr
    b_av = math.log(av2 / av1) / math.log(n2 / n1)  # cost per steady avalanche ~ N^b_av

    def cost(n: int) -> float:
        return tr2 * (n / n2) ** b_tr * full_trans + av2 * (n / n2) ** b_av * n_meas

    total = sum(cost(math.prod(p["lattice.shape"])) for p in pts)
    return {"timed": [list(s) for s in timed_shapes], "s_per_unit_strain": [tr1, tr2],
            "s_per_steady_avalanche": [av1, av2], "exponent_transient": b_tr, "exponent_avalanche": b_av,
            "largest": list(shapes[-1]), "largest_point_cpu_h": cost(math.prod(shapes[-1])) / 3600,
            "campaign_cpu_h": total / 3600, "points": len(pts)}


if __name__ == "__main__":
    main()
