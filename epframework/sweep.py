"""Sweeps: one scene run over a grid of overrides (sizes × seeds ...), in parallel, resumable.

A sweep file (YAML)::

    scene: picard2d.yaml              # relative to the sweep file
    set: {driver.avalanches: 5000}    # overrides applied to every run
    grid:                             # cartesian product of dotted keys
      lattice.shape: [[16, 16], [32, 32], [64, 64]]
      seed: [1, 2, 3]
    output_dir: runs/fss_picard2d     # relative to the working directory
    jobs: 2                           # worker processes

``ep sweep FILE`` validates every run before starting any, then runs them; a run's file appears under
its final name only when the run is complete, so an interrupted sweep resumes by running again (finished
runs are skipped, a run that was under way continues from its last checkpoint in ``NAME.h5.partial``). ``sweep.json`` in the output directory lists the runs and their grid values.
"""
from __future__ import annotations

import itertools
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any, Callable

from pydantic import Field, PositiveInt, ValidationError

from .config import CoreConfig, format_validation_error, read_scene_dict, set_dotted, validate_scene
from .errors import SceneError


class SweepConfig(CoreConfig):
    scene: str = Field(description="scene file, relative to the sweep file")
    grid: dict[str, list[Any]] = Field(default_factory=dict, description="dotted key → values (cartesian product)")
    set: dict[str, Any] = Field(default_factory=dict, description="dotted key → value for every run")
    output_dir: str = Field(description="directory of the run files")
    jobs: PositiveInt = 1


def _fmt(v: Any) -> str:
    if isinstance(v, (list, tuple)):
        return "x".join(_fmt(x) for x in v)
    return str(v).replace("/", "-").replace(" ", "")


def run_name(values: dict[str, Any]) -> str:
    return "_".join(f"{k.split('.')[-1]}{_fmt(v)}" for k, v in values.items()) or "run"


def plan(path: str | Path, overrides: dict[str, Any] | None = None) -> tuple[SweepConfig, list[dict[str, Any]]]:
    """Read and validate a sweep; return it and the list of runs (name, grid values, validated scene)."""
    path = Path(path)
    data = read_scene_dict(path)
    try:
        sweep = SweepConfig.model_validate(data)
    except ValidationError as e:
        raise SceneError(f"{path}: {format_validation_error(e)}") from None
    base = read_scene_dict(path.parent / sweep.scene)
    for k, v in {**sweep.set, **(overrides or {})}.items():
        set_dotted(base, k, v)
    keys = list(sweep.grid)
    runs = []
    for combo in itertools.product(*[sweep.grid[k] for k in keys]):
        values = dict(zip(keys, combo))
        data = json.loads(json.dumps(base))
        for k, v in values.items():
            set_dotted(data, k, v)
        name = run_name(values)
        try:
            scene = validate_scene(data)
        except SceneError as e:
            raise SceneError(f"{path}: run {name}: {e}") from None
        runs.append({"name": name, "values": values, "scene": scene,
                     "path": str(Path(sweep.output_dir) / f"{name}.h5")})
    names = [r["name"] for r in runs]
    if len(set(names)) != len(names):
        raise SceneError(f"{path}: grid values give clashing run names")
    return sweep, runs


def _run_one(scene_json: str, path: str) -> tuple[str, float]:
    """Run one point of the sweep into ``PATH.partial`` and rename it when complete. A ``.partial`` left
    by an interrupted sweep holds the run's last checkpoint: it is resumed (bit-identically) when it was
    made with the same scene, and started again otherwise."""
    from .config import scene_from_json
    from .simulation import Simulation, resume_run

    scene = scene_from_json(scene_json)
    tmp = path + ".partial"
    t0 = time.perf_counter()
    resumed = False
    if Path(tmp).exists():
        try:
            if _stored_scene(Path(tmp)) == json.loads(scene.to_json()):
                resume_run(tmp)
                resumed = True
        except Exception:  # an unreadable or foreign partial file is simply redone
            resumed = False
    if not resumed:
        Simulation(scene).run(output=tmp, force=True)
    os.replace(tmp, path)  # the final name exists only for complete runs
    return path, time.perf_counter() - t0


def _stored_scene(path: Path) -> Any:
    from .storage import read_run

    with read_run(path) as f:
        stored = json.loads(f.attrs["scene"])
    # through today's models: keys added since (with their defaults) do not make an old run different
    try:
        return json.loads(validate_scene(stored).to_json())
    except SceneError:
        return stored


def run_sweep(path: str | Path, jobs: int | None = None, echo: Callable[[str], None] = print) -> list[dict[str, Any]]:
    sweep, runs = plan(path)
    out = Path(sweep.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    manifest = {"sweep": str(path), "scene": sweep.scene, "grid": sweep.grid, "set": sweep.set,
                "runs": [{"name": r["name"], "values": r["values"], "path": Path(r["path"]).name} for r in runs]}
    (out / "sweep.json").write_text(json.dumps(manifest, indent=1))
    todo = []
    for r in runs:
        p = Path(r["path"])
        if not p.exists():
            todo.append(r)
            continue
        if _stored_scene(p) != json.loads(r["scene"].to_json()):
            raise SceneError(f"{p}: exists but was made with another scene than the sweep now gives "
                             f"(remove it, or set another output_dir)")
    echo(f"[ep sweep] {len(runs)} runs, {len(runs) - len(todo)} already done, {len(todo)} to run in {out}")
    jobs = jobs or sweep.jobs
    if jobs == 1:
        for i, r in enumerate(todo, 1):
            _, dt = _run_one(r["scene"].to_json(), r["path"])
            echo(f"[ep sweep] {i}/{len(todo)} {r['name']} ({dt:.1f} s)")
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futs = {pool.submit(_run_one, r["scene"].to_json(), r["path"]): r for r in todo}
            for i, fut in enumerate(as_completed(futs), 1):
                _, dt = fut.result()
                echo(f"[ep sweep] {i}/{len(todo)} {futs[fut]['name']} ({dt:.1f} s)")
    return runs
