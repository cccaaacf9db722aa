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


KILL_BETWEEN = textwrap.dedent("""
    import os, signal, sys
    from pycrush.run import driver

    real = driver.Driver.checkpoint
    def checkpoint(self, stage, snapshot=None, part=0):
        real(self, stage, snapshot, part)
        if stage == "compress" and snapshot == 1 and part == 2:
            os.kill(os.getpid(), signal.SIGKILL)
    driver.Driver.checkpoint = checkpoint
    from pycrush.cli import main
    sys.exit(main(sys.argv[1:]))
""")


def test_a_run_killed_between_snapshots_resumes_from_there(tmp_path):
    """[compression].checkpoint_interval_mm: checkpoints inside a snapshot interval, at marks
    of the plate displacement (never of the clock). Killed right after the second checkpoint
    between snapshots 1 and 2 (0.5 mm; the tiny run's events come from 0.47 mm on, so the
    breakage state crosses the kill) and resumed, the run ends exactly as the same
    configuration run without interruption. The resumed folder's config.toml is made to look
    written by an older pycrush (one key fewer): the resume takes the key's default."""
    env = dict(os.environ, OMP_NUM_THREADS="1")
    cfg = tmp_path / "tiny_breakage_ck.toml"
    cfg.write_text(CFG.read_text().replace("snapshot_interval_mm = 0.3",
                                           "snapshot_interval_mm = 0.3\ncheckpoint_interval_mm = 0.1"))
    cmd = [str(BIN / "pycrush"), "run", str(cfg), "-q"]
    full = subprocess.run(cmd + ["-o", str(tmp_path / "full")], env=env, capture_output=True,
                          text=True, timeout=600)
    assert full.returncode == 0, full.stderr
    run_dir = tmp_path / "killed"
    killed = subprocess.run([sys.executable, "-c", KILL_BETWEEN, "run", str(cfg), "-o", str(run_dir), "-q"],
                            env=env, capture_output=True, text=True, timeout=600)
    assert killed.returncode == -9, killed.stderr
    state = json.loads((run_dir / "checkpoint.json").read_text())
    assert (state["snapshot"], state["part"]) == (1, 2)
    assert state["restart"] == "checkpoint.compress.0001.002.restart"
    assert sorted(p.name for p in run_dir.glob("*.restart")) == [state["restart"]]
    saved = run_dir / "config.toml"
    lines = saved.read_text().splitlines()
    older = [l for l in lines if not l.startswith("return_escaped_max")]
    assert len(older) == len(lines) - 1
    saved.write_text("\n".join(older) + "\n")
    res = subprocess.run(cmd[:-1] + ["-o", str(run_dir), "--resume"], env=env, capture_output=True,
                         text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    assert "from snapshot 1 (checkpoint 2 after it)" in res.stdout + res.stderr
    a_sum, b_sum = _summary(tmp_path / "full"), _summary(run_dir)
    assert b_sum["complete"] and b_sum["events"] == a_sum["events"]
    events = read_table(run_dir / "results.h5", "events")
    assert (events["displacement"] > 0.5e-3 - 1e-9).sum() >= 5    # breakage after the kill
    for table in ("compression", "events", "record"):
        a = read_table(tmp_path / "full" / "results.h5", table)
        b = read_table(run_dir / "results.h5", table)
        for k in a:
            if k != "wall_time":
                np.testing.assert_array_equal(a[k], b[k], err_msg=f"{table}/{k}")
