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
