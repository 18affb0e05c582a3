"""Sweeps (grid runs, resume) and the finite-size-scaling analysis."""
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from epframework.errors import SceneError
from epframework.fss import run_metrics, sweep_table
from epframework.sweep import dry_run, plan, run_sweep

ROOT = Path(__file__).parent.parent


def write_sweep(tmp_path, grid, **extra):
    sweep = {"scene": str(ROOT / "configs" / "picard2d.yaml"),
             "set": {"driver.avalanches": 400, "driver.transient_strain": 1.0},
             "grid": grid, "output_dir": str(tmp_path / "out"), **extra}
    tmp_path.mkdir(parents=True, exist_ok=True)
    p = tmp_path / "sweep.yaml"
    p.write_text(yaml.safe_dump(sweep))
    return p


@pytest.mark.slow
def test_sweep_runs_resumes_and_analyses(tmp_path):
    p = write_sweep(tmp_path, {"lattice.shape": [[8, 8], [16, 16]], "seed": [1, 2]})
    msgs = []
    runs = run_sweep(p, jobs=1, echo=msgs.append)
    assert len(runs) == 4 and all(Path(r["path"]).exists() for r in runs)
    assert json.loads((tmp_path / "out" / "sweep.json").read_text())["runs"][0]["values"]
    # an interrupted sweep resumes: a missing run is redone, the others are skipped; a run interrupted
    # midway (its .partial holds a checkpoint) continues from it and ends bit-identical
    import shutil

    from epframework.config import scene_from_json
    from epframework.simulation import Simulation

    last = Path(runs[-1]["path"])
    ref = tmp_path / "ref.h5"
    shutil.copy(last, ref)
    last.unlink()
    partial = Path(str(last) + ".partial")

    class Stop(BaseException):
        pass

    def stop(sim):
        if sim.state.counters["avalanches"] == 250:
            raise Stop

    scene = scene_from_json(runs[-1]["scene"].to_json())
    with pytest.raises(Stop):
        Simulation(scene).run(output=str(partial), force=True, progress=stop, checkpoint_every_avalanches=100)
    assert partial.exists()
    msgs.clear()
    run_sweep(p, jobs=1, echo=msgs.append)
    assert "3 already done, 1 to run" in msgs[0]
    assert not partial.exists()
    import h5py

    with h5py.File(last) as f, h5py.File(ref) as g:
        assert json.loads(f.attrs["sessions"])[-1]["from_avalanche"] == 200  # it was resumed
        for k in ("xmin/x_min", "avalanches/size", "stress/stress"):
            assert np.array_equal(f["observables/" + k][()], g["observables/" + k][()])
    # a finished run made with another scene is never silently reused (a longer measurement of the same scene
    # extends it: test_raising_driver_avalanches_extends_the_complete_points; a shorter one is another scene)
    for other in ({"driver.avalanches": 400, "driver.transient_strain": 1.5}, {"driver.avalanches": 300,
                                                                             "driver.transient_strain": 1.0}):
        p2 = write_sweep(tmp_path, {"lattice.shape": [[8, 8], [16, 16]], "seed": [1, 2]}, set=other)
        with pytest.raises(SceneError, match="exists but was made with another scene"):
            run_sweep(p2, jobs=1, echo=msgs.append)
    write_sweep(tmp_path, {"lattice.shape": [[8, 8], [16, 16]], "seed": [1, 2]})  # the sweep the table reads
    t = sweep_table(tmp_path / "out")
    assert [s["N"] for s in t["sizes"]] == [64, 256]
    s = t["sizes"][1]
    assert s["seeds"] == 2 and s["avalanches"] == 800
    # <x_min> decreases with N, as it must; the fit exists and is negative
    assert t["sizes"][0]["xmin"] > s["xmin"] and t["fits"]["xmin"]["exponent"] < 0
    # the per-run metrics agree with the stored series
    import h5py

    with h5py.File(runs[0]["path"]) as f:
        assert run_metrics(runs[0]["path"])["xmin"] == pytest.approx(f["observables/xmin/x_min"][()].mean())
    r = subprocess.run([sys.executable, "-m", "epframework.cli", "fss", str(tmp_path / "out"), "--json",
                        "--plot", str(tmp_path / "f.png")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "f.png").stat().st_size > 1000
    assert "fits" in json.loads(r.stdout)


@pytest.mark.slow
def test_never_yielded_is_the_fraction_of_sites_with_zero_plastic_strain(tmp_path):
    """A run stopped early keeps sites that never yielded; a long one has none; the table takes the largest."""
    import h5py
    from conftest import picard_scene

    from epframework.config import validate_scene
    from epframework.simulation import Simulation

    fr = {}
    for name, aval in (("short", 3), ("long", 4000)):
        path = tmp_path / name / "r.h5"
        path.parent.mkdir()
        Simulation(validate_scene(picard_scene(shape=(16, 16), avalanches=aval, transient=0.0, path=path))).run()
        with h5py.File(path) as f:
            want = float(np.mean(f["checkpoint/state/eps"][()] == 0.0))
        fr[name] = run_metrics(path)["never_yielded"]
        assert fr[name] == want
        assert sweep_table(path.parent)["sizes"][0]["never_yielded_max"] == want
    assert fr["short"] > 0.5 and fr["long"] == 0.0


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(2, 9), min_size=2, max_size=3), st.integers(0, 2), st.integers(0, 2**31),
       st.floats(1e-6, 1e6), st.floats(-1e3, 1e3))
def test_plane_share_is_one_for_a_band_of_planes_and_scale_free(shape, axis, seed, scale, offset):
    """A field constant on the planes perpendicular to one axis has share 1; an affine change of the field
    leaves the share unchanged; a field with no plane structure (zero plane means) has share 0; a constant
    field has none."""
    from epframework.analysis import plane_share

    axis %= len(shape)
    rng = np.random.default_rng(seed)
    prof = rng.normal(size=shape[axis])
    if np.ptp(prof) < 1e-6:
        return
    band = np.broadcast_to(prof.reshape([-1 if a == axis else 1 for a in range(len(shape))]), shape)
    assert plane_share(band) == pytest.approx(1.0, abs=1e-9)
    f = rng.normal(size=shape)
    assert plane_share(scale * f + offset) == pytest.approx(plane_share(f), rel=1e-6, abs=1e-9)
    assert 0.0 <= plane_share(f) <= 1.0 + 1e-12
    chk = np.indices(shape).sum(axis=0) % 2 * 2.0 - 1.0  # a checkerboard: every plane mean is 0 for even sides
    if all(n % 2 == 0 for n in shape):
        assert plane_share(chk) == pytest.approx(0.0, abs=1e-12)
    assert np.isnan(plane_share(np.full(shape, 3.0)))
    assert np.isnan(plane_share(np.arange(5.0)))


def test_plane_share_of_a_run_is_that_of_its_final_plastic_strain(tmp_path):
    """``run_metrics`` reports plane_share of the stored final plastic strain, ``sweep_table`` the largest."""
    import h5py
    from conftest import picard_scene

    from epframework.analysis import plane_share
    from epframework.config import validate_scene
    from epframework.simulation import Simulation

    path = tmp_path / "r.h5"
    Simulation(validate_scene(picard_scene(shape=(16, 8), avalanches=300, transient=0.0, path=path))).run()
    with h5py.File(path) as f:
        want = plane_share(f["checkpoint/state/eps"][()].reshape(16, 8))
    assert 0.0 < want <= 1.0
    assert run_metrics(path)["plane_share"] == want
    assert sweep_table(tmp_path)["sizes"][0]["plane_share_max"] == want


def test_density_errors_are_the_seed_spread_or_poisson_whichever_is_larger():
    from epframework.fss import density_errors

    edges = np.array([1.0, 2.0, 3.0, 4.0])
    counts = np.array([100.0, 400.0, 0.0])
    samples = 10.0
    poisson = np.sqrt(counts) / samples
    assert np.array_equal(density_errors(counts / samples, counts, samples, edges, []), poisson)
    seeds = [np.array([10.0, 40.0, 0.0]), np.array([10.0, 40.0, 0.0])]  # identical seeds: spread 0 → Poisson
    assert np.array_equal(density_errors(counts / samples, counts, samples, edges, seeds), poisson)
    seeds = [np.array([0.0, 40.0, 0.0]), np.array([20.0, 40.0, 0.0])]  # spread 10/√2 in bin 0 > Poisson 1
    e = density_errors(counts / samples, counts, samples, edges, seeds)
    assert e[0] == pytest.approx(np.std([0.0, 20.0], ddof=1) / np.sqrt(2)) and e[1] == poisson[1]


def test_window_density_is_exact_on_a_uniform_histogram():
    from epframework.fss import _window

    edges = np.logspace(-4, 0, 41)
    counts = 1000.0 * np.diff(edges)  # uniform density 1000/samples
    d, _ = _window(edges, counts, 1.0, 1e-3, 1e-1)
    assert d == pytest.approx(1000.0)


def test_sweep_errors_name_the_run(tmp_path):
    p = write_sweep(tmp_path, {"numerics.dt": [0.05, -1.0]})
    with pytest.raises(SceneError, match=r"run dt-1.0: numerics.dt: Input should be greater than 0"):
        plan(p)
    p = write_sweep(tmp_path, {"seed": [1]}, colour="red")
    with pytest.raises(SceneError, match="colour: Extra inputs are not permitted"):
        plan(p)


@pytest.mark.slow
def test_avalanche_exponents_recover_a_known_distribution():
    """Synthetic sizes with P(S) ∝ S^-τ up to a cutoff ∝ L^d_f: τ, d_f and d α = d − d_f(2 − τ) come back."""
    from epframework.fss import avalanche_exponents

    rng = np.random.default_rng(5)
    tau, df, d = 1.3, 1.0, 2
    data = []
    for L in (16, 32, 64, 128):
        smin, smax = 0.01, 5.0 * L**df
        u = rng.uniform(size=200_000)
        a = 1.0 - tau  # inverse CDF of the truncated power law on [smin, smax]
        s = (smin**a + u * (smax**a - smin**a)) ** (1.0 / a)
        data.append((L * L, d, s))
    out = avalanche_exponents(data)
    assert abs(out["tau"] - tau) < max(0.03, 3 * out["tau_err"])
    assert abs(out["d_f"] - df) < 0.05
    assert abs(out["d_alpha"] - out["d_minus_df_2_minus_tau"]) < 0.1


def strict_loads(text):
    def refuse(c):
        raise ValueError(f"non-standard JSON constant {c}")
    return json.loads(text, parse_constant=refuse)


@pytest.fixture(scope="module")
def kappa_dir(tmp_path_factory):
    """Runs over κ × shapes × seeds, an interrupted run and a file that is not a run, in one directory."""
    tmp = tmp_path_factory.mktemp("kappa")
    sweep = {"scene": str(ROOT / "configs" / "picard2d.yaml"),
             "set": {"driver.avalanches": 300, "driver.transient_strain": 0.5, "numerics.dt": 0.05},
             "grid": {"kernel.kappa": [0.5, 2.0], "lattice.shape": [[8, 8], [12, 12]], "seed": [1, 2]},
             "output_dir": str(tmp / "out")}
    p = tmp / "sweep.yaml"
    p.write_text(yaml.safe_dump(sweep))
    runs = run_sweep(p, jobs=1, echo=lambda m: None)
    from epframework.config import scene_from_json
    from epframework.simulation import Simulation

    class Stop(BaseException):
        pass

    def stop(sim):
        if sim.state.counters["avalanches"] == 120:
            raise Stop

    scene = scene_from_json(runs[0]["scene"].to_json())
    with pytest.raises(Stop):
        Simulation(scene).run(output=str(tmp / "out" / "interrupted.h5"), progress=stop, checkpoint_every_avalanches=50)
    (tmp / "out" / "garbage.h5").write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(range(256)) * 4)
    return tmp / "out", runs


@pytest.mark.slow
def test_fss_refuses_to_pool_different_kappa_in_one_line(kappa_dir):
    out, _ = kappa_dir
    with pytest.raises(Exception, match=r"runs differ in kernel.kappa \(kernel.kappa = 0.5, 2.0\): refusing to pool"):
        sweep_table(out)
    r = subprocess.run([sys.executable, "-m", "epframework.cli", "fss", str(out)], capture_output=True, text=True)
    assert r.returncode == 2
    errors = [x for x in r.stderr.splitlines() if x.startswith("error:")]
    assert len(errors) == 1 and "kernel.kappa" in errors[0] and "--by kernel.kappa" in errors[0]
    assert "Traceback" not in r.stderr


@pytest.mark.slow
def test_fss_by_key_separates_series_with_strict_json(kappa_dir):
    out, runs = kappa_dir
    r = subprocess.run([sys.executable, "-m", "epframework.cli", "fss", str(out), "--by", "kernel.kappa", "--json"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    t = strict_loads(r.stdout)  # NaN or Infinity would raise here
    assert [s["values"] for s in t["series"]] == [{"kernel.kappa": 0.5}, {"kernel.kappa": 2.0}]
    for s in t["series"]:
        assert [row["N"] for row in s["sizes"]] == [64, 144] and all(row["seeds"] == 2 for row in s["sizes"])
        assert all(row["xmin_seed_chi2"] is not None for row in s["sizes"])
    # κ changes <x_min> (the identity <x_min> = κ<S>/N): the two series are really different
    a, b = (s["sizes"][0]["xmin"] for s in t["series"])
    assert a != b
    # interrupted and malformed files were skipped, each with one line
    assert any("interrupted.h5: incomplete run (checkpoint at avalanche 100)" in x for x in t["skipped"])
    assert any("garbage.h5: unreadable" in x for x in t["skipped"])
    assert sum("[ep fss]" in x and "skipped" in x for x in r.stderr.splitlines()) == 2
    # --plot: one figure per series; a missing folder is one line
    r = subprocess.run([sys.executable, "-m", "epframework.cli", "fss", str(out), "--by", "kernel.kappa",
                        "--plot", str(out.parent / "f.png")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert (out.parent / "f_kernel.kappa=0.5.png").stat().st_size > 1000
    r = subprocess.run([sys.executable, "-m", "epframework.cli", "fss", str(out), "--plot", "/no/such/dir/f.png"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.strip() == "error: --plot /no/such/dir/f.png: the directory /no/such/dir does not exist"


@pytest.mark.slow
def test_fss_strict_json_writes_null_for_missing_numbers(tmp_path):
    p = write_sweep(tmp_path, {"lattice.shape": [[8, 8]], "seed": [1]})
    run_sweep(p, jobs=1, echo=lambda m: None)
    r = subprocess.run([sys.executable, "-m", "epframework.cli", "fss", str(tmp_path / "out"), "--json"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    t = strict_loads(r.stdout)
    assert t["sizes"][0]["xmin_seed_chi2"] is None  # one seed: undefined, written as null
    assert "NaN" not in r.stdout


@pytest.mark.slow
def test_fss_refuses_to_pool_different_dt(tmp_path):
    """Under the Euler scheme dt is a bias, so runs of different dt are refused as one series (under the exact
    schemes, which ignore dt, they pool: tests/test_fss_trust.py)."""
    p = write_sweep(tmp_path, {"numerics.dt": [0.01, 0.05], "seed": [1, 2]},
                    set={"driver.avalanches": 200, "driver.transient_strain": 0.3, "numerics.scheme": "euler"})
    run_sweep(p, jobs=1, echo=lambda m: None)
    with pytest.raises(Exception, match=r"runs differ in numerics.dt \(numerics.dt = 0.01, 0.05\)"):
        sweep_table(tmp_path / "out")
    t = sweep_table(tmp_path / "out", by=("numerics.dt",))
    assert [s["values"]["numerics.dt"] for s in t["series"]] == [0.01, 0.05]


def test_fss_pools_seeds_through_observable_merge(kappa_dir):
    """The pooled P(x) of a size is the density of the seeds' histogram counts added (the
    distance_histogram's merge), and the pooled sizes are the seeds' series concatenated."""
    import h5py

    out, runs = kappa_dir
    t = sweep_table(out, by=("kernel.kappa",))
    row = t["series"][0]["sizes"][0]
    files = [r["path"] for r in runs if r["values"]["kernel.kappa"] == 0.5 and r["values"]["lattice.shape"] == [8, 8]]
    counts, samples = 0, 0
    for p in files:
        with h5py.File(p) as f:
            g = f["observables/distance_histogram"]
            counts = counts + g["log_counts"][()]
            samples += int(g["samples"][0])
            edges = g["log_edges"][()]
    assert np.allclose(row["P"], counts / (samples * np.diff(edges)), rtol=1e-14, atol=0)


def test_histograms_whose_edges_differ_by_round_off_merge_and_other_bins_are_refused():
    """Records written on other machines: ``np.logspace`` there can give edges one ulp apart (the
    128×128×4 slab's seed from another session did), which is the same binning; edges that differ
    beyond round-off, or in number, are refused."""
    from ep_plugins.observables import DistanceHistogram

    edges = np.logspace(-6, 1, 141)
    lin = np.linspace(0.0, 1.0, 11)

    def group(log_edges, lin_edges=lin, c=1):
        return {"log_edges": log_edges, "lin_edges": lin_edges, "log_counts": np.full(log_edges.size - 1, c),
                "lin_counts": np.full(lin_edges.size - 1, c), "samples": np.array([c])}

    ulp = edges.copy()
    ulp[70:] = np.nextafter(ulp[70:], np.inf)
    out = DistanceHistogram.merge([group(edges), group(ulp, c=2)])
    assert np.array_equal(out["log_edges"], edges) and out["samples"][0] == 3
    assert np.array_equal(out["log_counts"], np.full(140, 3))
    for bad in (edges * (1 + 1e-9), np.logspace(-6, 1, 142)):
        with pytest.raises(ValueError, match="different log_edges"):
            DistanceHistogram.merge([group(edges), group(bad)])
    with pytest.raises(ValueError, match="different lin_edges"):
        DistanceHistogram.merge([group(edges), group(edges, np.linspace(0.0, 1.0, 12))])


@pytest.mark.slow
def test_a_campaign_summary_extended_by_a_later_part_fits_as_one_table(tmp_path):
    """collect_paper_summary.py --extend: joining the stored summary of the smaller sizes with that of a later
    part gives the per-size rows and the fits in N of the table made from all the runs at once."""
    import importlib.util
    import shutil

    spec = importlib.util.spec_from_file_location("collect", ROOT / "docs" / "figures" / "collect_paper_summary.py")
    collect = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(collect)
    p = write_sweep(tmp_path, {"lattice.shape": [[6, 6], [8, 8], [12, 12]], "seed": [1]},
                    set={"driver.avalanches": 200, "driver.transient_strain": 0.5})
    runs = run_sweep(p, jobs=1, echo=lambda m: None)
    parts = {"a": tmp_path / "a", "b": tmp_path / "b"}
    for d in parts.values():
        d.mkdir()
    for r in runs:
        shutil.copy(r["path"], parts["b" if "12x12" in r["path"] else "a"])
    whole = sweep_table(tmp_path / "out")
    old = {**collect.compact(sweep_table(parts["a"])), "campaign": {"source": "a", "runs": 2, "cpu_s": 1.0}}
    joined = collect.extended(old, collect.compact(sweep_table(parts["b"])), "b", [2.5], None)
    assert [r["shape"] for r in joined["sizes"]] == [[6, 6], [8, 8], [12, 12]]
    for k in ("xmin", "P0", "P_xmin", "xmin_P_xmin"):
        assert joined["fits"][k]["exponent"] == pytest.approx(whole["fits"][k]["exponent"], rel=1e-12)
        assert joined["fits"][k]["err"] == pytest.approx(whole["fits"][k]["err"], rel=1e-12)
    assert [r["xmin"] for r in joined["sizes"]] == [r["xmin"] for r in whole["sizes"]]
    assert "theta_w_windows" in joined["sizes"][-1] and "theta_w_windows" not in joined["sizes"][0]
    assert joined["avalanches"]["sizes_used"] == [[6, 6], [8, 8]]
    assert joined["campaign"]["runs"] == 3 and joined["campaign"]["cpu_s"] == 3.5
    assert [q["source"] for q in joined["campaign"]["parts"]] == ["a", "b"]
    again = collect.extended(joined, collect.compact(sweep_table(parts["b"])), "b", [2.5], None)  # a part collected twice
    assert again["campaign"]["runs"] == 3 and again["campaign"]["cpu_s"] == 3.5 and len(again["sizes"]) == 3
    assert again["fits"] == joined["fits"]


def _numbers(table):
    """The table's numbers as strict JSON, without the entries that name files."""
    from epframework.fss import strict_json

    return json.dumps(strict_json({k: v for k, v in table.items() if k not in ("directory", "skipped")}),
                      sort_keys=True, allow_nan=False)


@pytest.mark.slow
def test_run_records_give_the_table_of_the_run_files(tmp_path):
    """A campaign kept as run records (``*.run.json``) tabulates exactly as its ``.h5`` files: every number of
    the table equal, also with some seeds as records and the others as run files; a record next to its own
    run file is left out with one line (it would count twice)."""
    import shutil

    from epframework.fss import RECORD_SUFFIX, read_record, save_records

    p = write_sweep(tmp_path, {"lattice.shape": [[6, 6], [8, 8]], "seed": [1, 2]},
                    set={"driver.avalanches": 200, "driver.transient_strain": 0.5})
    runs = run_sweep(p, jobs=1, echo=lambda m: None)
    whole = sweep_table(tmp_path / "out")
    written = save_records(tmp_path / "out", tmp_path / "rec")
    assert sorted(w.name for w in written) == sorted(Path(r["path"]).stem + RECORD_SUFFIX for r in runs)
    assert _numbers(sweep_table(tmp_path / "rec")) == _numbers(whole)
    from epframework.figures import seed_spread  # the figure's error bars too

    a, b = seed_spread(tmp_path / "rec"), seed_spread(tmp_path / "out")
    assert a.keys() == b.keys() and all(np.array_equal(a[k]["P_err"], b[k]["P_err"], equal_nan=True)
                                        and np.array_equal(a[k]["P_S_err"], b[k]["P_S_err"], equal_nan=True) for k in a)
    assert sweep_table(tmp_path / "rec", theta_range=(0.01, 0.2))["sizes"][0]["theta"] == \
        sweep_table(tmp_path / "out", theta_range=(0.01, 0.2))["sizes"][0]["theta"]
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    for r in runs:
        src = Path(r["path"])
        if "seed1" in src.name:
            shutil.copy(src, mixed)
        else:
            shutil.copy(tmp_path / "rec" / (src.stem + RECORD_SUFFIX), mixed)
    assert _numbers(sweep_table(mixed)) == _numbers(whole)
    shutil.copy(tmp_path / "rec" / (Path(runs[0]["path"]).stem + RECORD_SUFFIX), mixed)
    skipped = []
    assert _numbers(sweep_table(mixed, skipped=skipped)) == _numbers(whole)
    assert len(skipped) == 1 and "which is here too" in skipped[0]
    rec = read_record(written[0])
    assert rec["avalanches"] == 200 and rec["wall_s"] > 0 and np.isfinite(rec["xmin_err"])


@pytest.mark.parametrize("text,why", [
    ("", "not a readable run record"),
    ('{"format": "epframework-run-record-1", "scene": ', "not a readable run record"),
    ("[1, 2]", "not an epframework run record"),
    ('{"format": "other"}', "not an epframework run record"),
    ('{"format": "epframework-run-record-1"}', "malformed run record"),
    ("\udcff", "not a readable run record"),
])
@pytest.mark.slow
def test_a_damaged_run_record_is_skipped_in_one_line(tmp_path, text, why):
    """A truncated, foreign or incomplete record is left out with one line naming it; the other runs still
    count; a directory of damaged records only is refused in one line."""
    from epframework.errors import RunError
    from epframework.fss import save_records

    p = write_sweep(tmp_path, {"lattice.shape": [[6, 6]], "seed": [1]},
                    set={"driver.avalanches": 100, "driver.transient_strain": 0.5})
    run_sweep(p, jobs=1, echo=lambda m: None)
    save_records(tmp_path / "out", tmp_path / "rec")
    bad = tmp_path / "rec" / "bad.run.json"
    bad.write_bytes(text.encode("utf-8", "surrogateescape"))
    skipped = []
    t = sweep_table(tmp_path / "rec", skipped=skipped)
    assert t["sizes"][0]["seeds"] == 1 and len(skipped) == 1
    assert skipped[0].startswith(str(bad)) and why in skipped[0] and "\n" not in skipped[0]
    (tmp_path / "only").mkdir()
    bad.rename(tmp_path / "only" / bad.name)
    with pytest.raises(RunError, match="no complete run files"):
        sweep_table(tmp_path / "only")


def test_a_run_record_with_mistyped_fields_is_skipped(tmp_path):
    """Fields of the wrong type (text for a number, a nested list for the counts, no lattice or no seed in the
    scene, a shape that is not a list of positive integers, no samples, edges that do not fit the counts,
    booleans for counts, nested avalanche sizes) are each one line, not a traceback."""
    from epframework.errors import RunError
    from epframework.fss import read_record, save_records

    p = write_sweep(tmp_path, {"lattice.shape": [[6, 6]], "seed": [1]},
                    set={"driver.avalanches": 100, "driver.transient_strain": 0.5})
    run_sweep(p, jobs=1, echo=lambda m: None)
    good = save_records(tmp_path / "out", tmp_path / "rec")[0]
    base = json.loads(good.read_text())
    edits = [lambda r: r.update(xmin="a lot"), lambda r: r.update(avalanches=None),
             lambda r: r["observables"]["distance_histogram"].update(log_counts=[[1, 2], [3]]),
             lambda r: r["observables"]["distance_histogram"].update(log_counts="many"),
             lambda r: r.update(scene="{}"), lambda r: r.update(observables=[]),
             lambda r: r.update(scene=json.dumps({k: v for k, v in json.loads(r["scene"]).items() if k != "seed"})),
             lambda r: r.update(scene=json.dumps({**json.loads(r["scene"]), "lattice": {"shape": [6, True]}})),
             lambda r: r.update(scene=json.dumps({**json.loads(r["scene"]), "lattice": {"shape": "6x6"}})),
             lambda r: r["observables"]["distance_histogram"].update(samples=[]),
             lambda r: r["observables"]["distance_histogram"].update(log_edges=[1e-6, 1e-5]),
             lambda r: r["observables"]["distance_histogram"].update(log_counts=[True, False]),
             lambda r: r["observables"]["avalanches"].update(size=[[1.0], [2.0]])]
    for i, edit in enumerate(edits):
        r = json.loads(json.dumps(base))
        edit(r)
        f = tmp_path / f"e{i}.run.json"
        f.write_text(json.dumps(r))
        with pytest.raises(RunError, match="malformed run record") as e:
            read_record(f)
        assert "\n" not in str(e.value)


@pytest.mark.slow
def test_ep_fss_saves_records_and_tabulates_them(tmp_path):
    """``ep fss DIR --save-records OUT`` writes one record per complete run, and ``ep fss OUT`` prints the same
    table; the runs' own directory is refused as OUT in one line."""
    p = write_sweep(tmp_path, {"lattice.shape": [[6, 6], [8, 8]], "seed": [1]},
                    set={"driver.avalanches": 150, "driver.transient_strain": 0.5})
    run_sweep(p, jobs=1, echo=lambda m: None)

    def ep(*args):
        return subprocess.run([sys.executable, "-m", "epframework.cli", *args], capture_output=True, text=True)

    a = ep("fss", str(tmp_path / "out"), "--json", "--save-records", str(tmp_path / "rec"))
    assert a.returncode == 0, a.stderr
    assert a.stderr.count("wrote") == 2 and len(list((tmp_path / "rec").glob("*.run.json"))) == 2
    b = ep("fss", str(tmp_path / "rec"), "--json", "--plot", str(tmp_path / "rec.png"))
    assert b.returncode == 0, b.stderr
    assert (tmp_path / "rec.png").stat().st_size > 10000
    assert _numbers(json.loads(b.stdout)) == _numbers(json.loads(a.stdout))
    c = ep("fss", str(tmp_path / "out"), "--save-records", str(tmp_path / "out"))
    assert c.returncode == 2 and c.stderr.count("\n") == 1 and "another directory" in c.stderr


@pytest.mark.slow
def test_a_campaign_kept_as_records_is_summarized_across_sessions(tmp_path, monkeypatch):
    """collect_paper_summary.py --records: seeds run in different sessions (each session starts without the
    earlier ``.h5`` files) are summarized together from their committed records, as one table of all the run
    files, with the runs and CPU time of both sessions."""
    import importlib.util
    import shutil

    spec = importlib.util.spec_from_file_location("collect", ROOT / "docs" / "figures" / "collect_paper_summary.py")
    collect = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(collect)
    root = tmp_path / "repo"
    (root / "configs" / "sweeps").mkdir(parents=True)
    (root / "figs").mkdir()
    sweep = root / "configs" / "sweeps" / "camp.yaml"
    sweep.write_text(yaml.safe_dump({"scene": str(ROOT / "configs" / "picard2d.yaml"),
                                     "set": {"driver.avalanches": 150, "driver.transient_strain": 0.5},
                                     "grid": {"lattice.shape": [[6, 6], [8, 8]], "seed": [1, 2]},
                                     "output_dir": "runs/camp"}))
    monkeypatch.chdir(root)
    runs = run_sweep(sweep, jobs=1, echo=lambda m: None)
    whole = sweep_table(root / "runs" / "camp")
    shutil.move(root / "runs" / "camp", root / "all")
    monkeypatch.setattr(collect, "ROOT", root)
    monkeypatch.setattr(collect, "HERE", root / "figs")
    for seed in (1, 2):  # one session per seed: only that seed's run files are on the machine
        (root / "runs" / "camp").mkdir(parents=True)
        for r in runs:
            if f"seed{seed}" in Path(r["path"]).name:
                shutil.copy(root / "all" / Path(r["path"]).name, root / "runs" / "camp")
        monkeypatch.setattr(sys, "argv", ["collect", str(sweep), "--records"])
        collect.main()
        shutil.rmtree(root / "runs" / "camp")
    assert len(list((root / "figs" / "records" / "camp").glob("*.run.json"))) == 4
    got = json.loads((root / "figs" / "paper_results.json").read_text())["camp"]
    want = json.loads(_numbers(collect.compact(whole)))
    assert json.loads(_numbers({k: got[k] for k in ("sizes", "fits", "avalanches")})) == \
        {k: want[k] for k in ("sizes", "fits", "avalanches")}
    assert got["campaign"]["runs"] == 4 and got["sizes"][0]["seeds"] == 2
    import h5py

    walls = []
    for p in sorted((root / "all").glob("*.h5")):
        with h5py.File(p) as f:
            walls.append(float(f["checkpoint"].attrs["wall_s"]))
    assert got["campaign"]["cpu_s"] == pytest.approx(sum(walls), rel=1e-12)


@settings(max_examples=60, deadline=None)
@given(sizes=st.lists(st.floats(min_value=0.0, allow_nan=False, allow_infinity=False, width=64) | st.just(-0.0),
                      max_size=30),
       counts=st.lists(st.integers(0, 2**62), min_size=1, max_size=20),
       xmin=st.floats(min_value=5e-324, allow_nan=False, allow_infinity=False),
       other=st.floats(allow_nan=True, allow_infinity=True))
def test_a_run_record_round_trips_its_numbers_exactly(tmp_path_factory, sizes, counts, xmin, other):
    """write_record / read_record keep every finite float64 bit for bit (−0.0, subnormals, 1e308 included) and
    integer counts exactly; a non-finite number of an optional field comes back as NaN (strict JSON has no
    inf). Values a run cannot have (x_min NaN, inf or ≤ 0, negative sizes) are refused:
    tests/test_fss_trust.py."""
    import math

    from epframework.fss import RECORD_FORMAT, read_record, write_record

    d = tmp_path_factory.mktemp("rec")
    edges = np.logspace(-6, 0, len(counts) + 1)
    rec = {"format": RECORD_FORMAT, "source": "r.h5", "scene": json.dumps({"lattice": {"shape": [4, 4]}, "seed": 1}),
           "wall_s": 1.5, "avalanches": 7, "xmin": xmin, "xmin_err": 0.0, "xmin_drift": -0.0, "never_yielded": other,
           "plane_share": float("nan"),
           "observables": {"distance_histogram": {"log_edges": edges, "log_counts": np.array(counts, np.int64),
                                                  "samples": np.array([3])},
                           "avalanches": {"size": np.array(sizes, np.float64)}}}
    write_record(rec, d / "r.run.json")
    back = read_record(d / "r.run.json")
    got = back["observables"]["avalanches"]["size"]
    assert got.dtype == np.float64 and got.tobytes() == np.array(sizes, np.float64).tobytes()
    assert np.array_equal(back["observables"]["distance_histogram"]["log_counts"], counts)
    assert back["observables"]["distance_histogram"]["log_edges"].tobytes() == edges.tobytes()
    assert back["xmin"] == xmin
    assert (back["never_yielded"] == other) if math.isfinite(other) else math.isnan(back["never_yielded"])
    assert math.copysign(1.0, back["xmin_drift"]) == -1.0 and math.isnan(back["plane_share"])


def test_the_committed_run_records_give_the_committed_summaries():
    """Every committed directory of quasistatic run records (``docs/figures/records/<sweep>/``, written by ``ep fss
    --save-records``) tabulates to the rows stored for that sweep in ``docs/figures/paper_results.json``: the
    numbers in the docs come from the records. Directories of other record formats (the cyclic-shear campaign's,
    tests/test_cyclic_transition.py) are checked by their own tests."""
    from epframework.fss import RECORD_FORMAT

    def fss_records(d):
        first = next(iter(sorted(d.glob("*.run.json"))), None)
        return first is not None and json.loads(first.read_text()).get("format") == RECORD_FORMAT

    stored = json.loads((ROOT / "docs" / "figures" / "paper_results.json").read_text())
    dirs = sorted(d for d in (ROOT / "docs" / "figures" / "records").glob("*") if d.is_dir() and fss_records(d))
    assert len(dirs) >= 3
    for d in dirs:
        keys = [k for k, s in stored.items()
                if d.name in {Path(q["source"]).stem for q in [s["campaign"], *s["campaign"].get("parts", [])]}]
        assert keys, f"{d}: no summary in paper_results.json comes from this sweep"
        rows = {tuple(r["shape"]): r for r in stored[keys[0]]["sizes"]}
        for r in sweep_table(d)["sizes"]:
            want = rows[tuple(r["shape"])]
            for k in ("seeds", "avalanches", "xmin", "xmin_err", "P0", "P_xmin", "theta", "xmin_seed_chi2",
                      "never_yielded_max", "S_mean"):
                w = float("nan") if want[k] is None else want[k]  # strict JSON: null for NaN (one seed's χ²)
                assert r[k] == pytest.approx(w, rel=1e-12, nan_ok=True), (d.name, r["shape"], k)


def test_a_joined_summary_is_the_table_of_its_parts_records(tmp_path):
    """A summary joined from the records of several campaigns (``collect_paper_summary.py --join``, e.g. the
    prepared 2D campaign at L ≤ 256 and its L = 512 seeds, which the paper table's 2D rows read) is the
    ``ep fss`` table of every record of its parts together: sizes, fits over all of them, τ and d_f."""
    stored = json.loads((ROOT / "docs" / "figures" / "paper_results.json").read_text())
    joined = {k: s for k, s in stored.items() if s["campaign"].get("joined")}
    assert joined, "no joined summary in paper_results.json"
    for key, s in joined.items():
        d = tmp_path / key
        d.mkdir()
        for part in s["campaign"]["joined"]:
            for r in (ROOT / "docs" / "figures" / "records" / part).glob("*.run.json"):
                shutil.copyfile(r, d / f"{part}.{r.name}")
        t = sweep_table(d)
        assert [r["shape"] for r in t["sizes"]] == [r["shape"] for r in s["sizes"]], key
        for got, want in zip(t["sizes"], s["sizes"], strict=True):
            for k in ("seeds", "avalanches", "xmin", "xmin_err", "P0", "P_xmin", "theta", "S_mean"):
                assert got[k] == pytest.approx(want[k], rel=1e-12), (key, got["shape"], k)
        for k, f in s["fits"].items():
            assert t["fits"][k]["exponent"] == pytest.approx(f["exponent"], rel=1e-12), (key, k)
        for k in ("tau", "d_f"):
            assert t["avalanches"][k] == pytest.approx(s["avalanches"][k], rel=1e-12), (key, k)


def test_ep_fss_text_writes_symbols_and_names_its_json_keys():
    """ep fss writes ⟨x_min⟩, P(⟨x_min⟩) and θ with units in its header and fit lines (not the JSON keys
    or an ASCII <x_min> that a page would eat), and names the JSON keys of those columns; on a committed
    records directory (no runs)."""
    from click.testing import CliRunner

    from epframework.cli import main

    out = CliRunner().invoke(main, ["fss", str(ROOT / "docs/figures/records/fss_picard2d_prepared")]).output
    head = out.splitlines()[0]
    assert "⟨x_min⟩ [μ]" in head and "P(⟨x_min⟩) [1/μ]" in head and "θ" in head and "<x_min>" not in out
    assert "⟨x_min⟩ ~ N^(" in out and "P(⟨x_min⟩) ~ N^(" in out and "--json names: xmin, P0, P_xmin, theta" in out
    assert "avalanches: τ = " in out


def test_a_directory_without_a_manifest_is_titled_by_its_scene_not_its_name():
    """ep plot DIR of run records (no sweep.json): the figure's title is the scene's description with the
    sizes and seeds, not the directory's internal name."""
    from epframework.figures import sweep_title

    t = sweep_title(ROOT / "docs/figures/records/fss_picard2d_prepared")
    assert t == "2D Picard model, Eshelby kernel, quasistatic driving: L = 64×64, 128×128, 256×256; 3 seeds"


@pytest.mark.slow
def test_raising_driver_avalanches_extends_the_complete_points(tmp_path):
    """A sweep whose driver.avalanches is raised after its points are complete: ep sweep's dry run calls them
    partial, and the sweep lengthens each from its end (resume_run(extend_to=...) on a copy, renamed when done):
    bit for bit the points of a sweep asked for the longer measurement at once, but for one drift check."""
    import h5py

    grid = {"lattice.shape": [[8, 8]], "seed": [1, 2]}
    short = write_sweep(tmp_path / "a", grid, set={"driver.avalanches": 150, "driver.transient_strain": 1.0})
    runs = run_sweep(short, jobs=1, echo=lambda m: None)
    longer = write_sweep(tmp_path / "a", grid, set={"driver.avalanches": 320, "driver.transient_strain": 1.0})
    lines = dry_run(longer)
    assert sum("goes on from its end to 320" in line for line in lines) == 2 and "0 done, 2 partial" in lines[-1]
    # the second point's extension was stopped midway (its copy in PATH.partial holds the longer scene)
    import shutil

    from epframework.simulation import resume_run

    class Stop(BaseException):
        pass

    def stop(sim):
        if sim.state.counters["measured"] == 250:
            raise Stop

    part = Path(runs[1]["path"] + ".partial")
    shutil.copyfile(runs[1]["path"], part)
    with pytest.raises(Stop):
        resume_run(part, extend_to=320, progress=stop, checkpoint_every_avalanches=40)
    with h5py.File(part) as f:
        assert not bool(f.attrs["complete"]) and json.loads(f.attrs["scene"])["driver"]["avalanches"] == 320
    assert "checkpoint at avalanche" in dry_run(longer)[1]
    msgs: list[str] = []
    run_sweep(longer, jobs=1, echo=msgs.append)
    assert "0 already done, 2 to run" in msgs[0], msgs[0]
    assert "2 done, 0 partial" in dry_run(longer)[-1]
    ref = run_sweep(write_sweep(tmp_path / "b", grid, set={"driver.avalanches": 320, "driver.transient_strain": 1.0}),
                    jobs=1, echo=lambda m: None)
    for a, b in zip(runs, ref, strict=True):
        assert not Path(a["path"] + ".partial").exists()
        with h5py.File(a["path"]) as f, h5py.File(b["path"]) as g:
            sessions = json.loads(f.attrs["sessions"])
            assert bool(f.attrs["complete"]) and any(x.get("extended_to") == 320 for x in sessions), sessions
            for k in ("xmin/x_min", "avalanches/size", "stress/stress", "distance_histogram/log_counts"):
                assert np.array_equal(f["observables/" + k][()], g["observables/" + k][()]), k
            assert np.array_equal(f["checkpoint/state/sigma"][()], g["checkpoint/state/sigma"][()])


@pytest.mark.slow
def test_runs_measured_for_different_lengths_pool_and_a_shorter_copy_of_a_run_is_not_another_seed(tmp_path):
    """The number of measured avalanches is not a parameter: seeds measured for 300 and 150 avalanches pool into
    one row (300 + 150), while a copy of seed 1 kept from before it was lengthened — the same trajectory, cut
    shorter — is the same run, skipped in one line, not a third seed."""
    from epframework.simulation import resume_run

    grid = {"lattice.shape": [[8, 8]], "seed": [1, 2]}
    runs = run_sweep(write_sweep(tmp_path, grid, set={"driver.avalanches": 150, "driver.transient_strain": 1.0}),
                     jobs=1, echo=lambda m: None)
    out = tmp_path / "out"
    shutil.copyfile(runs[0]["path"], out / "a_copy_of_seed1_before.h5")
    resume_run(runs[0]["path"], extend_to=300)
    skipped: list[str] = []
    t = sweep_table(out, skipped=skipped)
    assert len(t["sizes"]) == 1 and t["sizes"][0]["seeds"] == 2 and t["sizes"][0]["avalanches"] == 450
    assert len(skipped) == 1 and "measured for fewer avalanches (150 of 300" in skipped[0], skipped
    assert "a_copy_of_seed1_before.h5" in skipped[0] and "\n" not in skipped[0]
