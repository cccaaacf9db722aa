"""A run killed with SIGKILL and resumed ends exactly like an uninterrupted run."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from pycrush.io.store import read_table

pytestmark = pytest.mark.lammps
BIN = Path(sys.executable).parent


def _summary(run_dir):
    return json.loads((run_dir / "summary.json").read_text())["stages"]["compress"]


def test_sigkill_then_resume_matches_uninterrupted(tmp_path, breakage_run):
    cfg = Path(__file__).parent.parent / "data" / "tiny_breakage.toml"
    run_dir = tmp_path / "killed"
    cmd = [str(BIN / "pycrush"), "run", str(cfg), "-o", str(run_dir), "-q"]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ckpt = run_dir / "checkpoint.json"
    deadline = time.time() + 120
    while time.time() < deadline:
        if ckpt.is_file():
            try:
                st = json.loads(ckpt.read_text())
            except json.JSONDecodeError:   # never happens with atomic writes; would fail below
                st = {}
            if st.get("stage") == "compress" and st.get("next_target", 0) >= 2:
                break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert json.loads(ckpt.read_text())["next_target"] < 3, "the run finished before the kill"
    res = subprocess.run(cmd + ["--resume"], env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    full, resumed = _summary(breakage_run["run_dir"]), _summary(run_dir)
    assert resumed["events"] == full["events"] and resumed["particles"] == full["particles"]
    a = breakage_run["comp"]
    b = read_table(run_dir / "results.h5", "compression")
    assert np.array_equal(a["particles"], b["particles"])
    assert np.allclose(a["stress_vertical"], b["stress_vertical"], rtol=1e-12)
    # a finished run resumes to nothing
    again = subprocess.run(cmd + ["--resume"], env=env, capture_output=True, text=True, timeout=60)
    assert again.returncode == 0 and "already complete" in again.stdout


def test_resume_with_another_config_is_refused(tmp_path, breakage_run, capsys):
    from pycrush.cli import main
    other = tmp_path / "other.toml"
    src = (Path(__file__).parent.parent / "data" / "tiny_breakage.toml").read_text()
    other.write_text(src.replace("seed = 5", "seed = 6"))
    assert main(["run", str(other), "-o", str(breakage_run["run_dir"]), "--resume"]) == 2
    assert "differs from the configuration" in capsys.readouterr().err
