"""Where the compiled loops spend their time: a sampling profile (Linux ``perf``) of load + relax, per function.

    python benchmarks/profile_loop.py --L 1024 --schemes local --state runs/.../shape1024x1024_seed1.h5
    python benchmarks/profile_loop.py --L 16 --schemes exact,euler --avalanches 30000

numba's compiled functions have no symbols that ``perf`` can read, so the run is made in a child process under
``perf record -k 1`` with an empty numba cache (every loop compiled afresh, which takes a minute or two, so that
each function's machine code is known), and the child writes the address of every compiled function and the
monotonic-clock window of each scheme's timed avalanches; the samples in a window are then attributed to the
function whose code holds their address (functions inlined into another count as that one), or else to the
shared library they fell in (LAPACK for the block spectra, libpython for the Python around the loops, numba's
runtime ``NRT_incref``/``NRT_decref`` for reference counts of arrays). Per scheme: the avalanches' CPU time, the
counters, and the share of each function. The avalanches are those of the state given (a run file's
checkpoint: a steady state) or of a run after a transient to strain 0.5. Sampling at 999 Hz: a share of a
few % over a few thousand samples is resolved to about ±0.5 %. Rows are merged into
benchmarks/results/profile_loop.json (one per scheme, dimension, size and whether a state was given), which
docs/performance.md renders (``python benchmarks/speed_vs_error.py --render``).
"""
from __future__ import annotations

import argparse
import bisect
import collections
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
OUT = Path(__file__).resolve().parent / "results" / "profile_loop.json"


def demangle(name: str) -> str:
    """``_ZN11epframework6engine5local11add_columnsB4v224...`` → ``epframework.engine.local.add_columns``."""
    if not name.startswith("_ZN"):
        return name
    parts, i = [], 3
    while i < len(name) and name[i].isdigit():
        j = i
        while name[j].isdigit():
            j += 1
        n = int(name[i:j])
        parts.append(name[j:j + n])
        i = j + n
    return ".".join(p.replace("_3c", "<").replace("_3e", ">") for p in parts) or name


def child(a) -> None:
    import gc

    import numba
    from common import Driven, scene

    snap = None
    if a.state:
        import h5py

        with h5py.File(a.state, "r") as f:
            snap = {k: f["checkpoint/state/" + k][...] for k in ("sigma", "sigma0", "eps", "threshold", "active")}
    windows, rows = [], []
    for s in a.schemes.split(","):
        d = Driven(scene((a.L,) * a.dim, scheme=s, dt=a.dt))
        if snap is not None:
            for k, v in snap.items():
                if k in d.state:
                    d.state[k][...] = v.reshape(d.state[k].shape)
        else:
            d.to_strain(0.5)
        for _ in range(3):  # warm-up
            d.step()
        av = getattr(d.sim.rule.scheme, "av", None)
        c0 = dict(av.counts) if av is not None else {}
        e0 = float(d.state["eps"].sum())
        t0, m0 = time.process_time(), time.monotonic()
        for _ in range(a.avalanches):
            d.step()
        windows.append([s, m0, time.monotonic()])
        cpu = time.process_time() - t0
        per = {k: (av.counts[k] - c0[k]) / a.avalanches for k in c0}
        rows.append({"scheme": s, "cpu_s": cpu, "us_per_avalanche": 1e6 * cpu / a.avalanches,
                     "plastic_strain_per_avalanche": (float(d.state["eps"].sum()) - e0) / a.avalanches,
                     "counters_per_avalanche": per})
    addrs = {}
    for o in gc.get_objects():
        if isinstance(o, numba.core.dispatcher.Dispatcher):
            for cres in o.overloads.values():
                lib = cres.library
                for fn in lib._final_module.functions:
                    if fn.is_declaration:
                        continue
                    try:
                        p = lib.get_pointer_to_function(fn.name)
                    except Exception:  # noqa: BLE001 (a symbol the engine does not export)
                        continue
                    if p:
                        addrs[fn.name] = p
    json.dump({"windows": windows, "rows": rows, "addrs": addrs}, open(a.child, "w"))


def attribute(data: Path, info: dict) -> dict:
    """Share of each function (or shared library) of the samples in each scheme's window."""
    items = sorted((p, n) for n, p in info["addrs"].items())
    starts = [p for p, _ in items]
    out = subprocess.run(["perf", "script", "-i", str(data), "-F", "time,ip,dso"], capture_output=True,
                         text=True, check=True).stdout
    counts = {w[0]: collections.Counter() for w in info["windows"]}
    reach = collections.defaultdict(int)  # the farthest sample from each function's start
    for line in out.splitlines():
        f = line.split()
        if len(f) < 2:
            continue
        t = float(f[0].rstrip(":"))
        s = next((w[0] for w in info["windows"] if w[1] <= t <= w[2]), None)
        if s is None:
            continue
        ip = int(f[1], 16)
        dso = " ".join(f[2:]).strip("()")
        k = bisect.bisect_right(starts, ip) - 1
        if k >= 0 and ("perf-" in dso or "unknown" in dso) and ip - starts[k] < 1 << 20:
            counts[s][demangle(items[k][1])] += 1
            reach[demangle(items[k][1])] = max(reach[demangle(items[k][1])], ip - starts[k])
        else:
            counts[s][Path(dso).name or dso] += 1
    return counts, dict(reach)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--L", type=int, default=1024)
    ap.add_argument("--dim", type=int, default=2)
    ap.add_argument("--schemes", default="local", help="comma-separated: local, exact, euler")
    ap.add_argument("--dt", type=float, default=0.05, help="Euler's time step")
    ap.add_argument("--state", default="", help="a run file with a checkpoint (a steady state) of the same lattice")
    ap.add_argument("--avalanches", type=int, default=300)
    ap.add_argument("--top", type=int, default=12)
    ap.add_argument("--json", default=str(OUT), help="merge the rows into this file (default: %(default)s)")
    ap.add_argument("--child", default="", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        child(a)
        return
    if shutil.which("perf") is None:
        raise SystemExit("profile_loop.py needs Linux perf (apt install linux-perf); none on PATH")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp / "numba")}
        args = [x for x in sys.argv[1:] if x]
        r = subprocess.run(["perf", "record", "-q", "-k", "1", "-F", "999", "-o", str(tmp / "perf.data"), sys.executable,
                            __file__, *args, "--child", str(tmp / "info.json")], env=env)
        if r.returncode != 0 or not (tmp / "info.json").exists():
            raise SystemExit(f"the profiled run failed (exit {r.returncode}); is perf allowed here "
                             "(/proc/sys/kernel/perf_event_paranoid)?")
        info = json.loads((tmp / "info.json").read_text())
        counts, reach = attribute(tmp / "perf.data", info)
    report = []
    for row in info["rows"]:
        c = counts[row["scheme"]]
        tot = sum(c.values())
        row.update(dim=a.dim, L=a.L, state=a.state, avalanches=a.avalanches, samples=tot,
                   load_average=os.getloadavg()[0], date=time.strftime("%Y-%m-%d"),
                   shares={k: v / tot for k, v in c.most_common()} if tot else {})
        report.append(row)
        per = row["counters_per_avalanche"]
        print(f"{row['scheme']}, {a.dim}D L = {a.L}: {row['us_per_avalanche'] / 1e3:.3f} ms per avalanche (CPU), "
              f"plastic strain {row['plastic_strain_per_avalanche']:.1f} per avalanche, {tot} samples"
              + ("; per avalanche: " + ", ".join(f"{k} {v:.1f}" for k, v in per.items() if v) if per else ""))
        for k, v in list(row["shares"].items())[: a.top]:
            print(f"  {100 * v:5.1f} %  {k}")
    # a sample attributed to a compiled function lies within its code: the farthest from each start, in bytes
    # (a few bytes for NRT_incref/decref, a few kB for a loop), checks that nothing between two functions was
    # attributed to the first
    print("farthest sample from a compiled function's start (bytes):",
          ", ".join(f"{k} {v}" for k, v in sorted(reach.items(), key=lambda kv: -kv[1])))
    if a.json:
        path = Path(a.json)
        old = json.loads(path.read_text())["rows"] if path.exists() else []
        key = lambda r: (r["scheme"], r["dim"], r["L"], bool(r["state"]))  # noqa: E731
        new = {key(r) for r in report}
        rows = [r for r in old if key(r) not in new] + report
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"rows": sorted(rows, key=lambda r: (r["dim"], r["L"], r["scheme"]))}, indent=1))


if __name__ == "__main__":
    main()
