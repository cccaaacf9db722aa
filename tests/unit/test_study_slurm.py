"""A SLURM job that reaches its time limit is requeued by submitit and continues the run from
its last checkpoint (pycrush.study.executors.RunCommand); no cluster needed."""
import pickle

import pytest

from pycrush.study.executors import ExecutorError, RunCommand, SlurmExecutor

FRESH = ["pycrush", "run", "r.toml", "-o", "RUN", "--overwrite", "--from-specimen", "SPEC"]
GO_ON = ["pycrush", "run", "r.toml", "-o", "RUN", "--resume"]


def test_a_requeued_job_resumes_from_the_checkpoint_or_starts_again_without_one(tmp_path):
    pytest.importorskip("submitit")
    log = tmp_path / "run.log"
    job = RunCommand(FRESH, GO_ON, str(tmp_path))
    assert job.next_command() == FRESH                      # nothing written yet: start again
    again = job.checkpoint(str(log))
    assert again.function.cmd == FRESH and again.args == (str(log),)
    (tmp_path / "checkpoint.json").write_text("{}")
    again = job.checkpoint(str(log))
    assert again.function.cmd == GO_ON and again.function.resume == GO_ON
    assert again.function.checkpoint(str(log)).function.cmd == GO_ON    # and so on, each time
    assert log.read_text().count("requeued, it continues from the run's last checkpoint") == 3
    assert pickle.loads(pickle.dumps(again.function)).cmd == GO_ON   # submitit pickles it
    assert RunCommand(FRESH).next_command() == FRESH


def test_the_slurm_executor_sets_the_requeues_and_refuses_a_negative_count(tmp_path, monkeypatch):
    submitit = pytest.importorskip("submitit")
    # no srun here: submitit's SLURM executor looks for it only to count CPUs
    monkeypatch.setattr(submitit.slurm.slurm.SlurmExecutor, "affinity", classmethod(lambda cls: 1))
    ex = SlurmExecutor(tmp_path, cluster="slurm", time_min=120, requeues=5)
    assert ex.executor._executor.max_num_timeout == 5
    assert ex.executor._executor.parameters["time"] == 120
    assert SlurmExecutor(tmp_path, cluster="local", requeues=2).executor._executor.max_num_timeout == 2
    with pytest.raises(ExecutorError, match=r"--requeues -1: must be >= 0"):
        SlurmExecutor(tmp_path, cluster="slurm", requeues=-1)


def test_a_job_at_its_time_limit_is_requeued_and_resumed_end_to_end(tmp_path):
    """Through submitit's local cluster, which signals a job as SLURM does before its time
    limit: the first command writes a checkpoint and would run for minutes; at the signal
    submitit calls RunCommand.checkpoint, requeues, and the second job runs the resume
    command. (A 12 s limit, the signal 3 s before it.)"""
    pytest.importorskip("submitit")
    import sys
    import time
    run, log = tmp_path / "run", tmp_path / "run.log"
    run.mkdir()
    fresh = [sys.executable, "-c", f"import pathlib, time; pathlib.Path({str(run / 'checkpoint.json')!r})"
             f".write_text('{{}}'); print('fresh start', flush=True); time.sleep(120)"]
    go_on = [sys.executable, "-c", "print('resumed', flush=True)"]
    ex = SlurmExecutor(tmp_path / "submitit", cluster="local", requeues=2)
    ex.executor._executor.update_parameters(timeout_min=0.2, signal_delay_s=3)   # (local only)
    t0 = time.monotonic()
    job = ex.submit(fresh, log, resume=go_on, run_dir=run)
    assert job.result() == 0
    assert time.monotonic() - t0 < 60                    # not the 120 s of the first command
    text = log.read_text()
    assert text.index("fresh start") < text.index("requeued") < text.index("resumed")


def test_a_queued_run_of_a_stopped_study_does_not_start(tmp_path):
    """pycrush study --stop leaves STOP in the study folder: a run whose turn comes after it
    returns EXIT_STOPPED without starting (its log says so), under every executor's command;
    a requeued SLURM job keeps the stop file."""
    import sys
    from pycrush.run.checkpoint import EXIT_STOPPED
    from pycrush.study.executors import run_command
    marker, log, stop = tmp_path / "ran", tmp_path / "run.log", tmp_path / "STOP"
    cmd = [sys.executable, "-c", f"open({str(marker)!r}, 'w')"]
    assert run_command(cmd, str(log), str(stop)) == 0 and marker.is_file()   # no STOP: runs
    marker.unlink()
    stop.write_text("")
    assert run_command(cmd, str(log), str(stop)) == EXIT_STOPPED and not marker.exists()
    assert RunCommand(cmd, stop_file=str(stop))(str(log)) == EXIT_STOPPED and not marker.exists()
    assert log.read_text().count("not started: the study was asked to stop") == 2
    pytest.importorskip("submitit")
    assert RunCommand(cmd, GO_ON, str(tmp_path), str(stop)).checkpoint(str(log)).function.stop_file == str(stop)
