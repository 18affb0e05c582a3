"""How long a lattice scene's transient is: the fraction of sites that never yielded, the spread of the
plastic strain and the mean stress against the loaded strain, from a cold start, for several L.

    NUMBA_NUM_THREADS=1 python docs/figures/make_transient_2d.py [--sizes 64 128 256] [--strain 60 60 30]
    NUMBA_NUM_THREADS=1 python docs/figures/make_transient_2d.py --scene configs/cubic3d.yaml --dim 3 \
        --tag cubic3d --sizes 12 16 --strain 400 400 --every 5

Each size runs the scene (default `configs/picard2d.yaml`; an L^dim box, seed 1, the default exact scheme)
with no transient and records, every `--every` units of loaded strain, the fraction of sites whose plastic
strain is still exactly 0 (they never yielded), the coefficient of variation of the plastic strain over
sites, the mean stress and ``plane_share`` (:func:`epframework.analysis.plane_share`: the largest, over the
axes, share of the variance of the plastic strain carried by its means over the planes — lines in 2D —
perpendicular to that axis; 1 when the plastic strain is a band of whole planes). Writes
docs/figures/transient_TAG.json, docs/figures/transient_TAG.png and the table between the markers
``<!-- transient:begin/end -->`` (tag 2d) or ``<!-- transient-TAG:begin/end -->`` in docs/paper_results.md
(``--render``: only the figure and the table, from the JSON).
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


class Done(Exception):
    """Raised by the progress callback when the run has reached the strain asked for."""


def trace(L: int, strain_max: float, every: float, seed: int = 1, scene_file: Path = ROOT / "configs" / "picard2d.yaml",
          dim: int = 2, tag: str = "2d") -> dict:
    """One cold-start run of size L up to ``strain_max``: one row per window of ``every`` units of strain."""
    from epframework.analysis import plane_share
    from epframework.config import load_scene
    from epframework.simulation import Simulation

    out = ROOT / "runs" / f"transient{tag}" / f"L{L}.h5"
    out.parent.mkdir(parents=True, exist_ok=True)
    scene = load_scene(scene_file,
                       [f"lattice.shape={[L] * dim}", "driver.transient_strain=0", "driver.avalanches=100000000",
                        "driver.prepare=null", "driver.transient_all_yielded=false",  # a cold start
                        f"seed={seed}", f"output.path={out}", "observables=[]"])
    rows: list[dict] = []
    acc = {"next": every, "t0": time.perf_counter()}

    def progress(sim):
        st = sim.state
        c = st.counters
        gamma = float(c["strain"])
        if gamma >= acc["next"]:
            eps = st["eps"]
            rows.append({"strain": gamma, "avalanches": int(c["avalanches"]),
                         "never_yielded": float(np.mean(eps == 0.0)),
                         "plane_share": plane_share(np.asarray(eps, dtype=np.float64).reshape([L] * dim)),
                         "eps_cv": float(np.std(eps) / max(np.mean(eps), 1e-300)),
                         "stress": float(np.mean(st["sigma"], dtype=np.float64)),
                         "wall_s": time.perf_counter() - acc["t0"]})
            acc["next"] += every
            print(f"L={L} strain {gamma:.2f}: never yielded {rows[-1]['never_yielded']:.4f}, "
                  f"plane share {rows[-1]['plane_share']:.3f}, "
                  f"eps cv {rows[-1]['eps_cv']:.3f}, stress {rows[-1]['stress']:.4f}, {rows[-1]['wall_s']:.0f} s",
                  flush=True)
            if gamma >= strain_max:
                raise Done

    sim = Simulation(scene)
    try:
        sim.run(force=True, progress=progress, checkpoint_every_s=0, handle_signals=False)
    except Done:
        pass
    return {"L": L, "seed": seed, "every": every, "rows": rows}


def plot(results: list[dict], path: Path, title: str) -> None:
    """Never-yielded fraction and the spread of the plastic strain against loaded strain, one line per L."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    for r in results:
        g = [row["strain"] for row in r["rows"]]
        ax[0].plot(g, [row["never_yielded"] for row in r["rows"]], ".-", label=f"L = {r['L']}")
        ax[1].plot(g, [row["eps_cv"] for row in r["rows"]], ".-", label=f"L = {r['L']}")
    ax[0].set_xlabel("loaded strain")
    ax[0].set_ylabel("fraction of sites never yielded")
    ax[1].set_xlabel("loaded strain")
    ax[1].set_ylabel("std(ε) / mean(ε) over sites")
    for a in ax:
        a.legend()
        a.set_xscale("log")
    ax[1].set_yscale("log")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def table(results: list[dict]) -> str:
    """Markdown: per L, the fraction never yielded at a few strains and the first strain at which it is 0."""
    top = max((row["strain"] for r in results for row in r["rows"]), default=0.0)
    marks = [m for m in (3.0, 10.0, 20.0, 30.0, 60.0, 100.0, 200.0, 400.0, 800.0) if m <= max(top, 60.0) + 1e-9]
    lines = ["| L | " + " | ".join(f"never yielded at strain {m:g}" for m in marks) + " | strain when every site has "
             "yielded | plane share at the end |", "|---|" + "---|" * (len(marks) + 2)]
    for r in results:
        rows = r["rows"]
        cells = []
        for m in marks:
            at = [row for row in rows if row["strain"] >= m]
            cells.append(f"{100 * at[0]['never_yielded']:.2f}%" if at and at[0]["strain"] <= 1.1 * m else "—")
        zero = next((row["strain"] for row in rows if row["never_yielded"] == 0.0), None)
        last = rows[-1]["strain"] if rows else 0.0
        cells.append(f"{zero:.1f}" if zero is not None else f"> {last:.0f}")
        share = rows[-1].get("plane_share") if rows else None
        cells.append("—" if share is None else f"{share:.3f}")
        lines.append(f"| {r['L']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def fill_doc(results: list[dict], tag: str) -> None:
    """Write the table between the transient markers of docs/paper_results.md."""
    doc = ROOT / "docs" / "paper_results.md"
    text = doc.read_text()
    mark = "transient" if tag == "2d" else f"transient-{tag}"
    begin, end = f"<!-- {mark}:begin -->", f"<!-- {mark}:end -->"
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    doc.write_text(head + begin + "\n" + table(results) + "\n" + end + tail)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="*", default=[64, 128, 256])
    ap.add_argument("--strain", type=float, nargs="*", default=[60.0, 60.0, 30.0])
    ap.add_argument("--every", type=float, default=0.5)
    ap.add_argument("--scene", type=Path, default=ROOT / "configs" / "picard2d.yaml")
    ap.add_argument("--dim", type=int, default=2, choices=(2, 3))
    ap.add_argument("--tag", default="2d", help="names the JSON, the PNG and the table's markers")
    ap.add_argument("--render", action="store_true", help="only redo the figure and the table from the JSON")
    a = ap.parse_args()
    out = ROOT / "docs" / "figures" / f"transient_{a.tag}.json"
    if a.render:
        results = json.loads(out.read_text())
    else:
        results = [trace(L, s, a.every, scene_file=a.scene.resolve(), dim=a.dim, tag=a.tag)
                   for L, s in zip(a.sizes, a.strain, strict=True)]
        out.write_text(json.dumps(results, indent=1))
    fill_doc(results, a.tag)
    from epframework.config import load_scene

    title = f"{load_scene(a.scene).description}, cold start, seed 1"
    png = ROOT / "docs" / "figures" / f"transient_{a.tag}.png"
    plot(results, png, title)
    print(f"{'read' if a.render else 'wrote'} {out}; wrote {png} and the table in docs/paper_results.md")


if __name__ == "__main__":
    main()
