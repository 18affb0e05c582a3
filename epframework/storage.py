"""HDF5 output: one file per run, readable with plain h5py (layout in ``docs/output.md``).

::

    /                    attrs: scene (validated JSON), versions (JSON), seed, format, created
    /observables/<name>  attrs: plugin, config (JSON); 1-d resizable datasets (one value per event)
                         and fixed arrays (accumulated histograms)
    /numerics            datasets resync_avalanche, resync_drift (one row per exact recomputation
                         of the stress); attrs: dtype, recompute_every, drift_max, resync_s and the
                         rule's engine statistics (fft_threshold, columns, fft_steps, fft_calls)
    /timing              attrs: wall_s, steps, avalanches, measured
"""
from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from .errors import RunError

FORMAT = "epframework-run/1"


class Recorder:
    """An observable's handle on its HDF5 group. Per-event values are buffered and appended to
    resizable datasets on :meth:`flush`; :meth:`write` replaces a whole array."""

    def __init__(self, group: h5py.Group):
        self.group = group
        self._buf: dict[str, list] = {}
        self._dtypes: dict[str, np.dtype] = {}

    def append(self, name: str, value: Any, dtype: Any = np.float64) -> None:
        if name not in self._buf:
            self._buf[name] = []
            self._dtypes[name] = np.dtype(dtype)
        self._buf[name].append(value)

    def write(self, name: str, array: Any) -> None:
        array = np.asarray(array)
        if name in self.group:
            del self.group[name]
        self.group.create_dataset(name, data=array)

    def flush(self) -> None:
        for name, values in self._buf.items():
            if not values:
                continue
            data = np.asarray(values, dtype=self._dtypes[name])
            if name not in self.group:
                self.group.create_dataset(name, data=data, maxshape=(None,), chunks=(min(max(len(data), 1024), 65536),))
            else:
                ds = self.group[name]
                n = ds.shape[0]
                ds.resize((n + len(data),))
                ds[n:] = data
            values.clear()

    def lengths(self) -> dict[str, int]:
        return {k: self.group[k].shape[0] for k in self.group if self.group[k].maxshape == (None,)}


class RunWriter:
    """Creates the run file and hands out one :class:`Recorder` per observable."""

    def __init__(self, path: str | Path, scene_json: str, versions: dict[str, Any], seed: int, force: bool = False):
        self.path = Path(path)
        if self.path.exists() and not force:
            raise RunError(f"{self.path}: exists; pass --force to overwrite it")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.file = h5py.File(self.path, "w")
        except OSError as e:
            raise RunError(f"{self.path}: cannot create output file: {e}") from None
        self.file.attrs["format"] = FORMAT
        self.file.attrs["scene"] = scene_json
        self.file.attrs["versions"] = json.dumps(versions)
        self.file.attrs["seed"] = int(seed)
        self.file.attrs["created"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        self.obs_group = self.file.create_group("observables")
        self.recorders: list[Recorder] = []

    def recorder(self, name: str, plugin: str, config_json: str) -> Recorder:
        if name in self.obs_group:
            raise RunError(f"observables: two observables write to the group {name!r}")
        g = self.obs_group.create_group(name)
        g.attrs["plugin"] = plugin
        g.attrs["config"] = config_json
        rec = Recorder(g)
        self.recorders.append(rec)
        return rec

    def numerics(self) -> Recorder:
        """The recorder of the ``/numerics`` group (drift records, engine statistics)."""
        if not hasattr(self, "_numerics"):
            self._numerics = Recorder(self.file.require_group("numerics"))
            self.recorders.append(self._numerics)
        return self._numerics

    def flush(self) -> None:
        for rec in self.recorders:
            rec.flush()
        self.file.flush()

    def set_timing(self, **values: Any) -> None:
        g = self.file.require_group("timing")
        for k, v in values.items():
            g.attrs[k] = v

    def close(self) -> None:
        if self.file.id.valid:
            self.flush()
            self.file.close()


def read_run(path: str | Path) -> h5py.File:
    path = Path(path)
    if not path.exists():
        raise RunError(f"{path}: no such file")
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise RunError(f"{path}: not a readable HDF5 run file: {e}") from None
    if f.attrs.get("format") != FORMAT:
        f.close()
        raise RunError(f"{path}: not an epframework run file (format attribute missing)")
    return f
