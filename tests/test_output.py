"""The run file describes itself (units, descriptions, named dimensions, the shared avalanche index,
the lattice-shaped state, the library versions), and files of the previous format still open."""
import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from epframework.config import load_scene
from epframework.layout import is_scale
from epframework.report import summarize_run
from epframework.simulation import Simulation, resume_run

ROOT = Path(__file__).parent.parent
DATA = Path(__file__).parent / "data"
SMALL = ["lattice.shape=[16,8]", "driver.avalanches=200", "driver.transient_strain=0.3", "numerics.dt=0.05",
         "numerics.recompute_every=50", "seed=2"]


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("out") / "r.h5"
    Simulation(load_scene(ROOT / "configs/picard2d.yaml", SMALL)).run(output=str(p), handle_signals=False)
    return p


def _groups(f):
    out = ["numerics", "checkpoint/state"] + [f"observables/{k}" for k in f["observables"]]
    return [g for g in out if g in f]


def test_every_dataset_has_units_and_description(run_file):
    missing = []
    with h5py.File(run_file) as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and not (is_scale(obj) and b"not a netCDF variable" in
                                                      bytes(obj.attrs.get("NAME", b""))):
                for a in ("units", "description"):
                    if a not in obj.attrs:
                        missing.append(f"{name}: {a}")
        f.visititems(visit)
    assert not missing, missing


def test_xarray_reads_named_dimensions(run_file):
    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    with h5py.File(run_file) as f:
        groups = _groups(f)
    for g in groups:
        # no phony_dims argument: h5netcdf raises on any dataset without named dimensions
        ds = xr.open_dataset(run_file, engine="h5netcdf", group=g)
        assert not any(d.startswith("phony_dim") for d in ds.sizes), (g, dict(ds.sizes))
        for v in ds.variables.values():
            assert "units" in v.attrs and "description" in v.attrs, (g, v.name)
    xm = xr.open_dataset(run_file, engine="h5netcdf", group="observables/xmin")
    assert xm["x_min"].dims == ("avalanche",) and xm["x_min"].attrs["units"] == "mu"
    st = xr.open_dataset(run_file, engine="h5netcdf", group="checkpoint/state")
    assert st["sigma"].dims == ("x", "y") and st["sigma"].shape == (16, 8)


def test_time_series_share_the_avalanche_index(run_file):
    with h5py.File(run_file) as f:
        stress = f["observables/stress"]
        idx_all = stress["avalanche"][()]
        idx_x = f["observables/xmin/avalanche"][()]
        assert np.array_equal(idx_all, np.arange(idx_all.size))  # every avalanche, transient included
        assert idx_x.size == 200 and np.array_equal(idx_x, f["observables/avalanches/avalanche"][()])
        # the measured avalanches are exactly those flagged steady in the stress series
        assert np.array_equal(idx_x, np.flatnonzero(stress["steady"][()]))
        assert idx_all.size == int(f["checkpoint"].attrs["avalanches"])


@pytest.mark.slow
def test_state_is_stored_in_the_lattice_shape_and_resumes(tmp_path):
    p = tmp_path / "p.h5"
    sc = load_scene(ROOT / "configs/picard2d.yaml", [*SMALL, "output.checkpoint_every_avalanches=40"])

    class Stop(Exception):
        pass

    def stop(sim):
        if sim.state.counters["avalanches"] >= 100:
            raise Stop

    with pytest.raises(Stop):
        Simulation(sc).run(output=str(p), progress=stop, handle_signals=False)
    with h5py.File(p) as f:
        assert f["checkpoint/state/sigma"].shape == (16, 8)
        assert not f.attrs["complete"]
    resume_run(p)
    ref = tmp_path / "ref.h5"
    Simulation(sc).run(output=str(ref), handle_signals=False)
    with h5py.File(p) as a, h5py.File(ref) as b:
        for k in ("observables/xmin/x_min", "observables/xmin/avalanche", "observables/stress/stress",
                  "checkpoint/state/sigma"):
            assert np.array_equal(a[k][()], b[k][()]), k


def test_versions_include_the_libraries_and_the_fft_backend(run_file):
    with h5py.File(run_file) as f:
        v = json.loads(f.attrs["versions"])
    for k in ("numpy", "scipy", "numba", "pyfftw", "h5py", "pydantic"):
        assert isinstance(v[k], str) and v[k][0].isdigit(), (k, v.get(k))
    assert v["fft_backend"] in ("pyfftw", "scipy")


@pytest.mark.parametrize("name", ["format1_complete.h5", "format1_partial.h5"])
def test_files_of_the_previous_format_still_open(name, tmp_path):
    """Fixtures written by the code before the self-describing layout (flat state, no labels)."""
    p = tmp_path / name
    shutil.copy(DATA / name, p)
    with h5py.File(p) as f:
        assert f.attrs["format"] == "epframework-run/1"
        assert f["checkpoint/state/sigma"].ndim == 1
        complete = bool(f.attrs["complete"])
    info = summarize_run(str(p))
    assert info["observables"]["xmin"]["count"] > 0
    if complete:
        assert resume_run(p) is None
        return
    sim = resume_run(p)
    assert sim is not None and int(sim.state.counters["measured"]) == 300
    # written before numerics.scheme existed: it ran Euler and resumes with Euler, not today's default
    assert sim.ctx.numerics.scheme == "euler"
    with h5py.File(p) as f:
        assert f["numerics"].attrs["scheme"] == "euler"
    info = summarize_run(str(p))
    assert info["complete"] and info["observables"]["xmin"]["count"] == 300
