"""Where a study's runs execute: every executor submits the same command per run.

- ``local``: this machine, ``jobs`` runs at a time (separate processes);
- ``dask``: a Dask ``distributed`` scheduler (``--scheduler ADDRESS``), or a LocalCluster of
  ``jobs`` single-threaded workers when no address is given;
- ``slurm``: SLURM through ``submitit`` (``--partition``, ``--time-min``, ranks per run); a
  job that reaches its time limit is requeued (``--requeues``, default 3) and resumes from
  the run's last checkpoint; submitit's ``cluster="local"`` and ``"debug"`` modes run the
  jobs on this machine (for tests).

Each run's command (``pycrush run ...``, under ``mpiexec -n N`` for N ranks) writes its output
to the run's log; a future's result is the command's exit code. The scheduler libraries are
optional: ``pip install -e '.[cluster]'``.
"""
from __future__ import annotations

import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from ..run.checkpoint import EXIT_STOPPED

EXECUTORS = ("local", "dask", "slurm")


class ExecutorError(ValueError):
    """An executor cannot start (a missing library, a bad option): one line."""


def run_command(cmd: list[str], log: str, stop_file: str | None = None) -> int:
    """Run ``cmd`` with its output appended to ``log``; returns the exit code. A queued run
    whose study was asked to stop (``stop_file`` exists when its turn comes) does not start:
    EXIT_STOPPED."""
    with open(log, "a") as fh:
        if stop_file and Path(stop_file).is_file():
            fh.write("pycrush study: not started: the study was asked to stop (--stop); "
                     "--resume starts it\n")
            return EXIT_STOPPED
        return subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT).returncode


class RunCommand:
    """A run's command as a callable job: ``RunCommand(cmd, ...)(log)`` runs it. Under SLURM
    (submitit) it is checkpointable: a job that reaches its time limit (or is preempted) is
    requeued by submitit (``checkpoint`` below, called on SLURM's warning signal) and goes
    on with ``resume`` - ``pycrush run ... --resume`` from the last checkpoint the run wrote
    itself (``[compression].checkpoint_interval_mm`` bounds what is redone) - or, when the
    run had not written one yet, starts again with ``cmd``."""

    def __init__(self, cmd: list[str], resume: list[str] | None = None, run_dir: str | None = None,
                 stop_file: str | None = None):
        self.cmd, self.resume, self.run_dir, self.stop_file = list(cmd), resume, run_dir, stop_file

    def __call__(self, log: str) -> int:
        return run_command(self.cmd, log, self.stop_file)

    def next_command(self) -> list[str]:
        if self.resume and self.run_dir and (Path(self.run_dir) / "checkpoint.json").is_file():
            return list(self.resume)
        return list(self.cmd)

    def checkpoint(self, log: str):
        from submitit.helpers import DelayedSubmission
        with open(log, "a") as fh:
            fh.write("pycrush study: the job reached its time limit or was preempted; requeued, "
                     "it continues from the run's last checkpoint\n")
        return DelayedSubmission(RunCommand(self.next_command(), self.resume, self.run_dir,
                                            self.stop_file), log)


def _need(module: str, executor: str):
    import importlib
    try:
        return importlib.import_module(module)
    except ImportError:
        raise ExecutorError(f"--executor {executor} needs the Python package {module.split('.')[0]!r}: "
                            f"pip install -e '.[cluster]'") from None


class LocalExecutor:
    name = "local"

    def __init__(self, jobs: int = 1, **_):
        self.pool = ThreadPoolExecutor(max_workers=max(1, jobs))

    def submit(self, cmd: list[str], log: Path, stop_file: Path | None = None, **_):
        return self.pool.submit(run_command, cmd, str(log), str(stop_file) if stop_file else None)

    @staticmethod
    def state(future) -> str:
        return "done" if future.done() else "running" if future.running() else "queued"

    def close(self) -> None:
        self.pool.shutdown(wait=True)


class DaskExecutor:
    name = "dask"

    def __init__(self, jobs: int = 1, scheduler: str | None = None, **_):
        distributed = _need("distributed", "dask")
        if scheduler:
            self.cluster = None
            self.client = distributed.Client(scheduler)
        else:
            self.cluster = distributed.LocalCluster(n_workers=max(1, jobs), threads_per_worker=1,
                                                    processes=True, dashboard_address=None)
            self.client = distributed.Client(self.cluster)

    def submit(self, cmd: list[str], log: Path, stop_file: Path | None = None, **_):
        return self.client.submit(run_command, cmd, str(log), str(stop_file) if stop_file else None,
                                  pure=False)

    @staticmethod
    def state(future) -> str:
        return {"finished": "done", "error": "done", "cancelled": "done"}.get(future.status,
                                                                           "running" if future.status == "processing" else "queued")

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


class SlurmExecutor:
    name = "slurm"

    def __init__(self, folder: Path, jobs: int = 1, partition: str | None = None,
                 time_min: int = 60, ranks: int = 1, cluster: str | None = None,
                 requeues: int = 3, **_):
        submitit = _need("submitit", "slurm")
        if int(requeues) < 0:
            raise ExecutorError(f"--requeues {requeues}: must be >= 0 (0: a job at its time limit "
                                f"stops; --resume continues it)")
        # a job that hits --time-min is requeued this many times (RunCommand.checkpoint)
        self.requeues = int(requeues)
        self.executor = submitit.AutoExecutor(folder=str(folder), cluster=cluster,
                                              slurm_max_num_timeout=self.requeues,
                                              local_max_num_timeout=self.requeues)
        params = dict(timeout_min=int(time_min), tasks_per_node=1, cpus_per_task=max(1, ranks))
        if partition:
            params["slurm_partition"] = partition
        self.executor.update_parameters(**params)

    def submit(self, cmd: list[str], log: Path, resume: list[str] | None = None,
               run_dir: Path | None = None, stop_file: Path | None = None):
        return self.executor.submit(RunCommand(cmd, resume, str(run_dir) if run_dir else None,
                                               str(stop_file) if stop_file else None), str(log))

    @staticmethod
    def state(job) -> str:
        s = str(job.state).upper()
        return "done" if job.done() else "running" if s in ("RUNNING", "COMPLETING") else "queued"

    def close(self) -> None:
        pass


def make_executor(name: str, folder: Path, **options):
    if name == "local":
        return LocalExecutor(**options)
    if name == "dask":
        return DaskExecutor(**options)
    if name == "slurm":
        return SlurmExecutor(folder, **options)
    raise ExecutorError(f"--executor {name}: must be one of {', '.join(EXECUTORS)}")
