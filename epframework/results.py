"""The Python API for users: run a scene, open a run file, look at its results in numpy or xarray.

``import epframework as ep`` gives :func:`epframework.run`, :func:`epframework.open`,
:func:`epframework.sweep` and :func:`epframework.fss`, thin wrappers over this module, over
:mod:`epframework.sweep` and over :mod:`epframework.fss`. Documentation: ``docs/api.md``.
"""
from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .errors import SceneError

INDEX = "avalanche"


def _scene_data(scene: Any) -> tuple[dict, Path | None]:
    """A scene given as a path, a YAML string or a mapping → (mapping, directory it came from)."""
    import yaml

    from .config import read_scene_dict

    if isinstance(scene, Mapping):
        return json.loads(json.dumps(dict(scene))), None
    if isinstance(scene, Path) or (isinstance(scene, str) and "\n" not in scene and
                                   (scene.strip().endswith((".yaml", ".yml")) or Path(scene).is_file())):
        return read_scene_dict(scene), Path(scene).parent
    if isinstance(scene, str):
        try:
            data = yaml.safe_load(scene)
        except yaml.YAMLError as e:
            raise SceneError(f"scene: malformed YAML ({' '.join(str(e).split())})") from None
        if not isinstance(data, dict):
            raise SceneError(f"scene: a scene must be a mapping of sections (or a path to a .yaml file), "
                             f"got {type(data).__name__}")
        return data, None
    if hasattr(scene, "model_dump"):  # an already validated scene
        return json.loads(scene.to_json()), None
    raise SceneError(f"scene: give a path, a YAML string or a dict, got {type(scene).__name__}")


def _apply_overrides(data: dict, overrides: Mapping[str, Any] | list[str] | tuple[str, ...] | None) -> None:
    from .config import parse_override, set_dotted

    if not overrides:
        return
    items = overrides.items() if isinstance(overrides, Mapping) else (parse_override(t) for t in overrides)
    for key, value in items:
        set_dotted(data, key, value)


def run(scene: Any, overrides: Mapping[str, Any] | list[str] | None = None, output: str | Path | None = None,
        *, force: bool = False, progress: bool = False) -> Result:
    """Run a scene and return its :class:`Result`.

    ``scene``: a path to a YAML file, a YAML string or a dict (the sections of ``docs/config.md``).
    ``overrides``: ``{"lattice.shape": [32, 32], "seed": 1}`` or ``["lattice.shape=[32,32]"]`` (the
    ``--set`` of ``ep run``). ``output``: the run file; by default a new file in a temporary directory
    (the scene's ``output.path`` is used only by ``ep run``). An existing ``output`` is refused unless
    ``force``. ``progress``: print a progress line every ``output.progress_every_s`` seconds.
    """
    from .config import validate_scene
    from .simulation import Simulation

    data, _ = _scene_data(scene)
    _apply_overrides(data, overrides)
    sc = validate_scene(data)
    if output is None:
        output = Path(tempfile.mkdtemp(prefix="ep-run-")) / "run.h5"
    prog = None
    if progress:
        from .cli import _progress_for

        prog = _progress_for(sc)
    sim = Simulation(sc)
    try:
        path = sim.run(output=str(output), force=force, progress=prog, handle_signals=False)
    finally:
        if prog is not None:
            prog.close()
    return Result(path)


def open_run(path: str | Path) -> Result:
    """The :class:`Result` of the run file ``path`` (finished or a checkpoint); ``ep.open``."""
    from .storage import read_run

    with read_run(path):
        pass
    return Result(path)


def _dim_name(ds: Any, axis: int, name: str) -> str:
    """The name of the dimension scale attached to an axis of ``ds`` (``<name>_dim<axis>`` if none)."""
    scales = ds.dims[axis]
    if len(scales):
        return scales[0].name.split("/")[-1]
    return f"{name}_dim{axis}"


class Result:
    """The results of one run, read from its run file (see ``docs/output.md``)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._observables: dict[str, dict[str, np.ndarray]] | None = None

    def __repr__(self) -> str:
        return f"Result({str(self.path)!r})"

    def _file(self):
        from .storage import read_run

        return read_run(self.path)

    @property
    def scene(self) -> dict[str, Any]:
        """The validated scene the run was made with (a dict)."""
        with self._file() as f:
            return json.loads(f.attrs["scene"])

    @property
    def complete(self) -> bool:
        """Whether the run finished (False: the file holds a checkpoint; continue with ``ep run --resume``)."""
        with self._file() as f:
            return bool(f.attrs.get("complete", True))

    @property
    def observables(self) -> dict[str, dict[str, np.ndarray]]:
        """Every observable's datasets as numpy arrays: ``r.observables["xmin"]["x_min"]``."""
        if self._observables is None:
            from .layout import NOT_A_VARIABLE

            out: dict[str, dict[str, np.ndarray]] = {}
            with self._file() as f:
                for name, g in f["observables"].items():
                    out[name] = {k: ds[()] for k, ds in g.items()
                                 if NOT_A_VARIABLE.encode() not in bytes(ds.attrs.get("NAME", b""))}
            self._observables = out
        return self._observables

    def summary(self) -> dict[str, Any]:
        """The numbers ``ep show`` prints, with error bars: the same object as ``ep show RUN --json``."""
        from .report import summarize_run

        info = summarize_run(str(self.path))
        warning = (info.get("steady") or {}).get("warning")
        if warning and info.get("complete", True):
            import warnings

            from .steady import SteadyStateWarning

            warnings.warn(f"{self.path}: {warning}", SteadyStateWarning, stacklevel=2)
        return info

    def to_xarray(self) -> Any:
        """The run as an ``xarray.Dataset`` with named dimensions, coordinates, units and descriptions.

        Dimensions: ``avalanche`` (every avalanche, transient included; series recorded only for
        measured avalanches are NaN in the transient), the histogram bins ``log_bin`` and ``lin_bin``
        (coordinates: bin centres; ``P`` and ``P_err`` are the density on the log bins), the lattice
        ``x, y[, z]`` (``site`` for walkers; the last checkpointed state) and ``resync_avalanche``.
        A dataset name that two groups share is prefixed by its group (``stress_steps``).
        Attributes: scene (JSON), seed, versions (JSON), complete.
        """
        import xarray as xr

        from .layout import NOT_A_VARIABLE, lattice_dims

        with self._file() as f:
            attrs = {"scene": f.attrs["scene"], "seed": int(f.attrs["seed"]), "versions": f.attrs["versions"],
                     "complete": int(bool(f.attrs.get("complete", True))), "path": str(self.path)}
            scene = json.loads(f.attrs["scene"])
            shape = tuple(scene["lattice"]["shape"])
            variables: dict[tuple[str, str], xr.DataArray] = {}

            def meta(ds) -> dict[str, str]:
                return {k: str(ds.attrs[k]) for k in ("units", "description") if k in ds.attrs} or \
                    {"units": "unknown", "description": f"{ds.name} (file without descriptions)"}

            n_all = int(f["checkpoint"].attrs["avalanches"]) if "checkpoint" in f else None
            steady = None
            if "observables" in f and "stress" in f["observables"] and "steady" in f["observables/stress"]:
                steady = np.flatnonzero(f["observables/stress/steady"][()])
            for gname, g in f.get("observables", {}).items():
                series = {k: ds for k, ds in g.items() if ds.maxshape == (None,) and k != INDEX}
                index = g[INDEX][()] if INDEX in g else None
                for k, ds in series.items():
                    v = ds[()]
                    idx = index
                    if idx is None or idx.size != v.size:  # older files: no index
                        if n_all is not None and v.size == n_all:
                            idx = np.arange(v.size)
                        elif steady is not None and v.size == steady.size:
                            idx = steady
                        else:
                            variables[(gname, k)] = xr.DataArray(v, dims=(f"{gname}_{k}_row",), attrs=meta(ds))
                            continue
                    variables[(gname, k)] = xr.DataArray(v, dims=(INDEX,), coords={INDEX: idx}, attrs=meta(ds))
                for k, ds in g.items():
                    if k in series or k == INDEX or ds.maxshape == (None,) or \
                            NOT_A_VARIABLE.encode() in bytes(ds.attrs.get("NAME", b"")):
                        continue
                    if k in ("log_bin", "lin_bin", "log_edges", "lin_edges"):
                        continue  # coordinates, set below
                    dims = tuple(_dim_name(ds, a, k) for a in range(ds.ndim))
                    variables[(gname, k)] = xr.DataArray(ds[()], dims=dims, attrs=meta(ds))
                if "log_counts" in g and "samples" in g:
                    self._histogram(g, gname, variables, meta)
            if "checkpoint" in f and "state" in f["checkpoint"]:
                st = f["checkpoint/state"]
                names = [k for k, ds in st.items() if "CLASS" not in ds.attrs]
                dims = lattice_dims(shape, set(names))
                n = int(np.prod(shape))
                for k in names:
                    v = st[k][()]
                    if v.size == n:
                        v = v.reshape(shape)
                        variables[("state", k)] = xr.DataArray(
                            v, dims=dims, coords={d: np.arange(m) for d, m in zip(dims, shape)}, attrs=meta(st[k]))
            if "numerics" in f and "resync_drift" in f["numerics"]:
                g = f["numerics"]
                variables[("numerics", "resync_drift")] = xr.DataArray(
                    g["resync_drift"][()], dims=("resync_avalanche",),
                    coords={"resync_avalanche": g["resync_avalanche"][()]}, attrs=meta(g["resync_drift"]))
        counts: dict[str, int] = {}
        for _, k in variables:
            counts[k] = counts.get(k, 0) + 1
        data = {(k if counts[k] == 1 else f"{g}_{k}"): v for (g, k), v in variables.items()}
        ds = xr.merge([v.rename(k) for k, v in data.items()], join="outer", combine_attrs="drop_conflicts",
                      compat="no_conflicts")
        for k, v in data.items():  # merge may drop attributes of reindexed variables
            ds[k].attrs = dict(v.attrs)
        if INDEX in ds.coords:
            ds[INDEX].attrs = {"units": "1", "description": "avalanche number (0-based, transient included)"}
        if "resync_avalanche" in ds.coords:
            ds["resync_avalanche"].attrs = {"units": "1", "description": "avalanche count of each exact recomputation"}
        for d in lattice_dims(shape, set(ds.data_vars)):
            if d in ds.coords:
                ds[d].attrs = {"units": "1", "description": f"lattice coordinate along {d} (site index)"}
        ds.attrs = attrs
        return ds

    @staticmethod
    def _histogram(g, gname: str, variables: dict, meta) -> None:
        import xarray as xr

        from .analysis import density

        total = float(g["samples"][0])
        for kind in ("log", "lin"):
            edges, counts = g[f"{kind}_edges"][()], g[f"{kind}_counts"][()]
            centre = np.sqrt(edges[1:] * edges[:-1]) if kind == "log" else 0.5 * (edges[1:] + edges[:-1])
            coords = {f"{kind}_bin": (f"{kind}_bin", centre, {"units": "mu", "description": f"centre of the {kind} bins of x"})}
            variables[(gname, f"{kind}_counts")] = xr.DataArray(counts, dims=(f"{kind}_bin",), coords=coords,
                                                                attrs=meta(g[f"{kind}_counts"]))
            variables[(gname, f"{kind}_edges")] = xr.DataArray(edges, dims=(f"{kind}_edge",),
                                                               attrs=meta(g[f"{kind}_edges"]))
        le, lc = g["log_edges"][()], g["log_counts"][()]
        c = {"log_bin": variables[(gname, "log_counts")].log_bin}
        variables[(gname, "P")] = xr.DataArray(density(lc, le, total), dims=("log_bin",), coords=c, attrs={
            "units": "1/mu", "description": "P(x): density of the x_i on the log bins (all measured configurations)"})
        variables[(gname, "P_err")] = xr.DataArray(density(np.sqrt(lc), le, total), dims=("log_bin",), coords=c, attrs={
            "units": "1/mu", "description": "Poisson error of P(x) (a lower bound: the x_i are correlated)"})


def sweep(sweep: str | Path | Mapping[str, Any], jobs: int | None = None, quiet: bool = True) -> list[Result]:
    """Run a sweep (a sweep YAML file, or its contents as a dict) and return the :class:`Result` of each run.

    Finished runs are skipped and interrupted ones resumed, as with ``ep sweep``. A dict's relative
    ``scene`` and ``output_dir`` are taken relative to the working directory.
    """
    import yaml

    from .sweep import run_sweep

    if isinstance(sweep, Mapping):
        d = dict(sweep)
        if "scene" in d:
            d["scene"] = str(Path(d["scene"]).resolve())
        tmp = Path(tempfile.mkdtemp(prefix="ep-sweep-")) / "sweep.yaml"
        tmp.write_text(yaml.safe_dump(d))
        sweep = tmp
    runs = run_sweep(sweep, jobs=jobs, echo=(lambda m: None) if quiet else print)
    out = []
    for r in runs:
        res = Result(r["path"])
        res.values = r["values"]
        out.append(res)
    return out


def fss(directory: str | Path, plot: str | Path | None = None, title: str | None = None, **kw: Any) -> dict[str, Any]:
    """The finite-size-scaling table of a sweep directory (the object of ``ep fss DIR --json``).

    With ``plot`` the figure is written there (``epframework/figures.py``; ``title`` above it, by default
    what the sweep varied). Keywords go to
    :func:`epframework.fss.sweep_table` (``theta_range``, ``p0_window``).
    """
    from .fss import sweep_table

    table = sweep_table(directory, **kw)
    from .steady import SteadyStateWarning, table_warning

    warning = table_warning(table)
    if warning:
        import warnings

        warnings.warn(f"{directory}: {warning}", SteadyStateWarning, stacklevel=2)
    if plot is not None:
        from .figures import fss_figure

        fss_figure(table, plot, title=title)
    return table
