"""Tiny runs of every protocol for the tests of ``ep plot`` and ``ep table`` (tests/test_plot.py,
tests/test_table.py): a quasistatic 8×8 run, a quasistatic size sweep (8×8, 12×12), a strain-rate sweep
over 2 rates × 1 size × 2 seeds, an imposed-stress (creep) run and sweep over 2 stresses, and a thermal
sweep over 2 temperatures. Built once per session (the second module reuses the directory)."""
from pathlib import Path

import yaml

LATTICE = {"shape": [8, 8], "initial_stress": "compatible"}
QS = {"lattice": {"shape": [8, 8]}, "kernel": {"name": "eshelby"}, "rule": {"name": "picard"},
      "driver": {"name": "quasistatic", "avalanches": 300, "transient_strain": 0.2},
      "observables": [{"name": "xmin"}, {"name": "distance_histogram"}, {"name": "avalanches"}, {"name": "stress"}],
      "seed": 1}
FLOW = {"lattice": {**LATTICE, "initial_std": 0.1}, "kernel": {"name": "eshelby"}, "rule": {"name": "picard"},
        "driver": {"name": "strain_rate", "rate": 0.1, "strain": 1.0, "transient_strain": 1.5, "sample_strain": 0.02},
        "observables": [{"name": "flow"}], "numerics": {"dt": 0.05}, "seed": 1}
CREEP = {"lattice": {**LATTICE, "initial_std": 0.3}, "kernel": {"name": "eshelby", "kappa": 0.0},
         "rule": {"name": "picard"},
         "driver": {"name": "stress", "stress": 0.6, "duration": 20.0, "sample_time": 0.5, "transient_time": 2.0},
         "observables": [{"name": "flow"}], "numerics": {"dt": 0.05}, "seed": 1}
THERMAL = {"lattice": {**LATTICE, "initial_std": 0.1}, "kernel": {"name": "eshelby_normalized", "mode": "stress"},
           "rule": {"name": "thermal", "temperature": 0.1, "threshold_mean": 1.0, "threshold_std": 0.3,
                    "noise_std": 0.01},
           "driver": {"name": "stress", "stress": 0.5, "duration": 20.0, "sample_time": 1.0, "transient_time": 5.0},
           "observables": [{"name": "flow"}], "seed": 1}


def _sweep(root: Path, name: str, scene: dict, grid: dict) -> Path:
    import epframework as ep

    (root / f"{name}.yaml").write_text(yaml.safe_dump(scene))
    out = root / name
    ep.sweep({"scene": str(root / f"{name}.yaml"), "grid": grid, "output_dir": str(out), "jobs": 1}, jobs=1,
             quiet=True)
    return out


def make_runs(root: Path) -> dict[str, Path]:
    """The runs under ``root`` (made once: a finished marker file says they are there)."""
    import epframework as ep

    paths = {"qs": root / "qs.h5", "creep_run": root / "creep.h5", "fss": root / "fss", "flow": root / "flow",
             "creep": root / "creep", "thermal": root / "thermal"}
    if (root / "done").exists():
        return paths
    root.mkdir(parents=True, exist_ok=True)
    ep.run(QS, output=paths["qs"], progress=False)
    ep.run(CREEP, output=paths["creep_run"], progress=False)
    _sweep(root, "fss", {**QS, "driver": {**QS["driver"], "avalanches": 200}}, {"lattice.shape": [[8, 8], [12, 12]]})
    _sweep(root, "flow", FLOW, {"driver.rate": [0.1, 0.2], "seed": [1, 2]})  # whole steps of dt per segment
    _sweep(root, "creep", CREEP, {"driver.stress": [0.4, 0.9]})
    _sweep(root, "thermal", THERMAL, {"rule.temperature": [0.05, 0.2]})
    (root / "done").write_text("")
    return paths
