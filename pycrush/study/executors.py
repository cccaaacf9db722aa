"""Where a study's runs execute: every executor submits the same command per run.

- ``local``: this machine, ``jobs`` runs at a time (separate processes);
- ``dask``: a Dask ``distributed`` scheduler (``--scheduler ADDRESS``), or a LocalCluster of
  ``jobs`` single-threaded workers when no address is given;
- ``slurm``: SLURM through ``submitit`` (``--partition``, ``--time``, ranks per run); its
  ``cluster="debug"`` mode runs the jobs in this process (for tests).

Each run's command (``pycrush run ...``, under ``mpiexec -n N`` for N ranks) writes its output
to the run's log; a future's result is the command's exit code. The scheduler libraries are
optional: ``pip install -e '.[cluster]'``.
"""
from __future__ import annotations

import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

EXECUTORS = ("local", "dask", "slurm")


class ExecutorError(ValueError):
    """An executor cannot start (a missing library, a bad option): one line."""


def run_command(cmd: list[str], log: str) -> int:
    """Run ``cmd`` with its output appended to ``log``; returns the exit code."""
    with open(log, "a") as fh:
        return subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT).returncode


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

    def submit(self, cmd: list[str], log: Path):
        return self.pool.submit(run_command, cmd, str(log))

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

    def submit(self, cmd: list[str], log: Path):
        return self.client.submit(run_command, cmd, str(log), pure=False)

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
                 time_min: int = 60, ranks: int = 1, cluster: str | None = None, **_):
        submitit = _need("submitit", "slurm")
        self.executor = submitit.AutoExecutor(folder=str(folder), cluster=cluster)
        params = dict(timeout_min=int(time_min), tasks_per_node=1, cpus_per_task=max(1, ranks))
        if partition:
            params["slurm_partition"] = partition
        self.executor.update_parameters(**params)

    def submit(self, cmd: list[str], log: Path):
        return self.executor.submit(run_command, cmd, str(log))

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
