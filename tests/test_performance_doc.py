"""docs/performance.md is generated from the committed benchmark results (benchmarks/results/*.json) by
`python benchmarks/speed_vs_error.py --render`: rendering them again gives the committed page, so the page
cannot drift from its numbers (or be edited by hand and lose the edit at the next run)."""
import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _module():
    spec = importlib.util.spec_from_file_location("speed_vs_error", ROOT / "benchmarks" / "speed_vs_error.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_committed_results_render_the_committed_page():
    sve = _module()
    res = sve.RESULTS

    def load(name):
        p = res / name
        return json.loads(p.read_text()) if p.exists() else None

    text, _ = sve.render(load("speed_vs_error.json"), load("bench.json"), load("bench_exact.json"),
                         load("bench_scale.json"), load("bench_engine_event.json"), load("profile_loop.json"))
    page = (ROOT / "docs" / "performance.md").read_text()
    assert text == page, "docs/performance.md differs from its render: run python benchmarks/speed_vs_error.py --render"


def test_every_row_of_the_scale_breakdown_adds_up():
    """The breakdown's three parts sum to the measured time per avalanche (the rest is the difference,
    so a part measured larger than the whole would show as a negative rest)."""
    b = json.loads((ROOT / "benchmarks" / "results" / "bench_scale.json").read_text())
    rows = [r for r in b["rows"] if r["local"].get("breakdown")]
    assert rows
    for r in rows:
        x, ms = r["local"]["breakdown"], r["local"]["ms_per_aval"]
        assert min(x["trees_ms_per_aval"], x["columns_ms_per_aval"], x["rest_ms_per_aval"]) > 0.0, r["L"]
        assert abs(x["trees_ms_per_aval"] + x["columns_ms_per_aval"] + x["rest_ms_per_aval"] - ms) < 1e-9 * ms


def test_every_profile_row_is_a_whole_sample():
    """Each sampled profile's shares are fractions of its samples that add up to one, from a non-empty window."""
    rows = json.loads((ROOT / "benchmarks" / "results" / "profile_loop.json").read_text())["rows"]
    assert rows
    for r in rows:
        assert r["samples"] > 100, r["scheme"]
        assert abs(sum(r["shares"].values()) - 1.0) < 1e-9, r["scheme"]
        assert all(0.0 < v <= 1.0 for v in r["shares"].values())


def test_the_profiler_names_numbas_functions():
    """benchmarks/profile_loop.py reads numba's mangled names back into dotted paths (what its table shows)."""
    spec = importlib.util.spec_from_file_location("profile_loop", ROOT / "benchmarks" / "profile_loop.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    name = ("_ZN11epframework6engine5local11add_columnsB4v224B40c8tJTIeFIjxB2IKSgI4CrvSCKg1MMfAwK4LIaQIAE5ArrayIdLi1E1C7"
            "mutable7alignedE")
    assert mod.demangle(name) == "epframework.engine.local.add_columns"
    assert mod.demangle("_ZN7cpython11epframework6engine5exact9sync_passB3v1E") == "cpython.epframework.engine.exact.sync_pass"
    assert mod.demangle("NRT_incref") == "NRT_incref"
    assert _module()._short("_ep_local_template_a41a972c041a72a0bb4e.avalanche") == "local loop: avalanche"
