"""A run killed with SIGKILL and resumed ends exactly like an uninterrupted run.

The kill is deterministic (no timer): the run kills itself with SIGKILL when it reaches
snapshot 3, after checkpoint 2 - a process that dies without any cleanup, as kill -9 does.
Both paths then continue from the same checkpoint files, so the comparison is bit for bit
on any machine (the trajectory itself may differ between machines; both paths differ alike).
"""
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np

from pycrush.io.store import read_table

BIN = Path(sys.executable).parent
CFG = Path(__file__).parent.parent / "data" / "tiny_breakage.toml"

KILLER = textwrap.dedent("""
    import os, signal, sys
    from pycrush.run import driver
    from pycrush.run.hooks import Hook

    class Kill(Hook):
        name = "kill"
        def at_snapshot(self, ctx, snap):
            if snap.index == 3:
                os.kill(os.getpid(), signal.SIGKILL)

    real = driver.Driver.__init__
    def init(self, *a, hooks=None, **kw):
        real(self, *a, hooks=[Kill()] + list(hooks or []), **kw)
    driver.Driver.__init__ = init
    from pycrush.cli import main
    sys.exit(main(sys.argv[1:]))
""")


def _summary(run_dir):
    return json.loads((run_dir / "summary.json").read_text())


def test_sigkill_then_resume_matches_uninterrupted(tmp_path, breakage_run):
    env = dict(os.environ, OMP_NUM_THREADS="1")
    run_dir = tmp_path / "killed"
    killed = subprocess.run([sys.executable, "-c", KILLER, "run", str(CFG), "-o", str(run_dir), "-q"],
                            env=env, capture_output=True, text=True, timeout=600)
    assert killed.returncode == -9, killed.stderr
    state = json.loads((run_dir / "checkpoint.json").read_text())
    assert state["snapshot"] == 2 and not _summary(run_dir)["complete"]
    cmd = [str(BIN / "pycrush"), "run", str(CFG), "-o", str(run_dir), "-q"]
    res = subprocess.run(cmd + ["--resume"], env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    full, resumed = _summary(breakage_run["run_dir"]), _summary(run_dir)
    assert resumed["complete"]
    assert resumed["events"] == full["events"]
    assert resumed["stages"]["compress"]["particles"] == full["stages"]["compress"]["particles"]
    for table in ("compression", "events"):
        a = read_table(breakage_run["run_dir"] / "results.h5", table)
        b = read_table(run_dir / "results.h5", table)
        for k in a:
            if k != "wall_time":
                np.testing.assert_array_equal(a[k], b[k], err_msg=f"{table}/{k}")
    # a finished run resumes to nothing
    again = subprocess.run(cmd + ["--resume"], env=env, capture_output=True, text=True, timeout=60)
    assert again.returncode == 0 and "already complete" in again.stdout


def test_resume_says_where_it_continues(tmp_path, breakage_run, capfd):
    """(the killed run of the test above is not shared: a second, in-process interruption)"""
    import shutil
    from pycrush.cli import main
    run_dir = tmp_path / "copy"
    shutil.copytree(breakage_run["run_dir"], run_dir)
    # pretend the run stopped after snapshot 1: its checkpoint is the one written there
    summary = _summary(run_dir)
    summary["complete"] = False
    (run_dir / "summary.json").write_text(json.dumps(summary))
    # (the restart of snapshot 1 is gone: only the last is kept, so resume from the last)
    assert main(["run", str(CFG), "-o", str(run_dir), "--resume"]) == 0
    err = capfd.readouterr()
    assert "resuming tiny_breakage from snapshot 3" in err.out + err.err


def test_resume_with_another_config_is_refused(tmp_path, breakage_run, capsys):
    from pycrush.cli import main
    other = tmp_path / "other.toml"
    other.write_text(CFG.read_text().replace("seed = 5", "seed = 6"))
    assert main(["run", str(other), "-o", str(breakage_run["run_dir"]), "--resume"]) == 2
    assert "differs from the configuration" in capsys.readouterr().err
