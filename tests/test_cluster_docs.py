"""docs/cluster.md followed as written: the SLURM job-array script, run with bash and the variables SLURM
sets, signalled before its "time limit", requeued (a stand-in scontrol), and run again."""
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import pytest
from reliability_helpers import cli_env
from test_sweep_dask import SET, checkpoint_at, write_sweep

pytestmark = pytest.mark.slow  # the array script, in subprocesses

ROOT = Path(__file__).parent.parent


def array_script() -> str:
    text = (ROOT / "docs" / "cluster.md").read_text()
    m = re.search(r"<!-- slurm-array-script[^>]*-->\s*```bash\n(.*?)```", text, re.S)
    assert m, "the script block of docs/cluster.md"
    return m.group(1)


def test_the_documented_slurm_array_script_checkpoints_requeues_and_resumes(tmp_path):
    script = tmp_path / "fss.sbatch"
    script.write_text(array_script())
    p = write_sweep(tmp_path, grid={"seed": [1, 2]}, set_={**SET, "lattice.shape": [16, 16], "driver.avalanches": 4000})
    bin_ = tmp_path / "bin"
    bin_.mkdir()
    calls = tmp_path / "scontrol.calls"
    (bin_ / "scontrol").write_text(f"#!/bin/sh\necho \"$@\" >> {calls}\n")
    (bin_ / "scontrol").chmod(0o755)
    (bin_ / "ep").write_text(f"#!/bin/sh\nexec {sys.executable} -m epframework.cli \"$@\"\n")
    (bin_ / "ep").chmod(0o755)
    env = {**cli_env(), "PATH": f"{bin_}{os.pathsep}{os.environ['PATH']}", "SWEEP": str(p),
           "SLURM_ARRAY_TASK_ID": "1", "SLURM_JOB_ID": "4242_1"}
    part = tmp_path / "out" / "seed2.h5.partial"
    proc = subprocess.Popen(["bash", str(script)], env=env, cwd=tmp_path, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    while checkpoint_at(part) < 200 and proc.poll() is None and time.monotonic() - t0 < 120:
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGUSR1)  # what --signal=B:USR1@300 does: the batch shell only
    rc = proc.wait(timeout=60)
    err = proc.stderr.read()
    assert rc == 143, err
    assert calls.read_text().split() == ["requeue", "4242_1"]
    at = checkpoint_at(part)
    assert at >= 200 and not (tmp_path / "out" / "seed2.h5").exists()
    # the requeued task: the same script, no signal
    r = subprocess.run(["bash", str(script)], env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    with h5py.File(tmp_path / "out" / "seed2.h5") as f:
        assert [s["from_avalanche"] for s in json.loads(f.attrs["sessions"])] == [0, at]
        assert f.attrs["complete"]
    assert calls.read_text().split() == ["requeue", "4242_1"]  # not requeued again
    assert not (tmp_path / "out" / "seed1.h5").exists()  # only its own point
