"""A third-party observable feeds ``ep fss`` through ``Observable.fss_inputs``: the core knows no dataset name."""
from typing import Literal

import h5py
import numpy as np
import pytest

import epframework as ep
from epframework.api import FSS_XMIN, Observable, PluginConfig
from epframework.registry import get_registry


class LowestConfig(PluginConfig):
    name: Literal["lowest_distance_test"] = "lowest_distance_test"


class Lowest(Observable):
    """x_min before each load, under a name of its own."""

    Config = LowestConfig

    def start(self, ctx, rec):
        super().start(ctx, rec)
        rec.describe("lowest", "mu", "x_min before the load")

    def after_load(self, state, load):
        self.rec.append("lowest", load.x_min)

    @classmethod
    def fss_inputs(cls, data):
        return {FSS_XMIN: np.asarray(data["lowest"][()], float)} if "lowest" in data else {}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    get_registry().add(Lowest, source="tests/test_observable_interface.py")
    d = tmp_path_factory.mktemp("third_party")
    for seed in (1, 2):
        ep.run({"lattice": {"shape": [8, 8]}, "kernel": {"name": "eshelby"}, "rule": {"name": "picard"},
                "driver": {"name": "quasistatic", "avalanches": 80, "transient_strain": 0.2},
                "observables": [{"name": "lowest_distance_test"}, {"name": "distance_histogram"}], "seed": seed},
               output=d / f"s{seed}.h5")
    return d


def test_ep_fss_reads_a_third_party_observable(runs):
    from epframework.fss import save_records, sweep_table

    table = sweep_table(runs)
    row = table["sizes"][0]
    means = []
    for p in sorted(runs.glob("*.h5")):
        with h5py.File(p) as f:
            assert "xmin" not in f["observables"]
            means.append(float(np.mean(f["observables/lowest_distance_test/lowest"][()])))
    assert row["seeds"] == 2 and row["xmin"] == pytest.approx(np.mean(means), rel=1e-12)
    assert np.isfinite(row["P0"])
    save_records(runs, runs / "rec")
    assert sweep_table(runs / "rec")["sizes"][0]["xmin"] == row["xmin"]
    info = ep.open(sorted(runs.glob("*.h5"))[0]).summary()
    assert "distance_metrics" in info and np.isfinite(info["distance_metrics"]["P0"]["value"])
