"""Studies: variants of a configuration x breakage seeds, run through an executor, compared
as ensembles (mean ± standard error) in one report.

Layout of the study folder (``[run].output`` or ``runs/<run.name>``)::

    specimens/<name>/           pycrush run --stop-after consolidate: one per distinct
                                preparation (shared by every run that needs the same one)
    runs/<variant>/seed-<N>/    pycrush run --from-specimen specimens/<name> (own checkpoints)
    runs/<variant>/seed-<N>.toml  that run's configuration
    logs/<variant>_seed-<N>.log the run's output
    report/                     report.md, figures (PNG + PDF), study.h5

Every run is its own process (locally ``--jobs`` at a time, on Dask workers, or as SLURM
jobs), so a run that fails stops alone and is listed in the report with its error;
``--resume`` skips finished runs and continues unfinished ones from their checkpoints, under
every executor. ``--runs NAME...`` runs only those runs of the plan (a study spread over
machines or days: each part into its own folder or, with ``--resume``, into one); the report is
written once every run of the plan is complete in the folder. ``[cluster]`` in the study file may set ``executor``, ``jobs``, ``mpi``,
``scheduler``, ``partition``, ``time_min`` and ``requeues`` (command-line flags win).
"""
from __future__ import annotations

import dataclasses
import json
import shutil
import sys
import time
import tomllib
from pathlib import Path

from ..config import ConfigError, same_as_saved, to_toml
from ..io.atomic import write_text
from ..run.checkpoint import EXIT_STOPPED, PROGRESS, STOP, read_checkpoint, run_is_complete
from .executors import EXECUTORS, ExecutorError, make_executor
from .plan import RunPlan, StudyPlan, load_study

__all__ = ["load_study", "run_study", "study_status", "StudyPlan", "RunPlan", "ExecutorError",
           "EXECUTORS"]

CLUSTER_KEYS = ("executor", "jobs", "mpi", "scheduler", "partition", "time_min", "requeues")


def cluster_options(path: Path) -> dict:
    """The ``[cluster]`` table of a study file (validated keys)."""
    data = tomllib.loads(Path(path).read_text()).get("cluster", {})
    for key in data:
        if key not in CLUSTER_KEYS:
            raise ConfigError(f"[cluster].{key}: unknown key; allowed keys: {', '.join(CLUSTER_KEYS)}")
    if "executor" in data and data["executor"] not in EXECUTORS:
        raise ConfigError(f"[cluster].executor = {data['executor']!r}: must be one of "
                          f"{', '.join(repr(e) for e in EXECUTORS)}")
    return data


def _pycrush(mpi: int) -> list[str]:
    exe = [sys.executable, "-m", "pycrush.cli"]
    if mpi > 1:
        return [str(Path(sys.executable).parent / "mpiexec"), "-n", str(mpi)] + exe
    return exe


def _last_line(log: Path) -> str:
    try:
        lines = [l for l in log.read_text(errors="replace").replace("\r", "\n").splitlines() if l.strip()]
    except OSError:
        return "no output"
    errors = [l for l in lines if "error" in l.lower() or "failed" in l.lower()]
    return (errors or lines or ["no output"])[-1].strip()[:300]


def run_study(study_file: str | Path, executor: str | None = None, jobs: int | None = None,
              mpi: int | None = None, resume: bool = False, output: str | Path | None = None,
              overwrite: bool = False, quiet: bool = False, runs: list[str] | None = None,
              **executor_options) -> dict:
    """Run (or resume) every run of a study (or only ``runs``, by name as
    ``configuration-9/seed-2``) and write its report once every run of the study is complete;
    returns a summary dict (study_dir, finished, failed {run: error}, report, wall_time,
    stopped, waiting: runs of the study not complete in the folder)."""
    full = load_study(study_file)
    plan = select_runs(full, runs) if runs else full
    opts = cluster_options(Path(study_file))
    executor = executor or opts.get("executor", "local")
    jobs = jobs or opts.get("jobs", 1)
    mpi = mpi or opts.get("mpi", 1)
    for key in ("scheduler", "partition", "time_min", "requeues"):
        if executor_options.get(key) is None and key in opts:
            executor_options[key] = opts[key]
    study_dir = Path(output) if output else plan.cfg.run_dir()
    if study_dir.exists() and any(study_dir.iterdir()) and not (resume or overwrite):
        raise FileExistsError(f"study folder {study_dir} exists; pass --resume to continue it or "
                              f"--overwrite to start again")
    if overwrite and not resume and study_dir.exists():
        shutil.rmtree(study_dir)
    if resume:
        _refuse_changed_runs(full, study_dir)
    for sub in ("logs", "specimens", "runs"):
        (study_dir / sub).mkdir(parents=True, exist_ok=True)
    (study_dir / STOP).unlink(missing_ok=True)     # a --stop of before is done with
    say = (lambda *a: None) if quiet else (lambda msg: print(msg, flush=True))
    t0 = time.monotonic()
    ex = make_executor(executor, study_dir / "slurm", jobs=jobs, ranks=mpi,
                       **{k: v for k, v in executor_options.items() if v is not None})
    try:
        failed_specimens = _prepare_specimens(plan, study_dir, ex, mpi, resume, say)
        failed, stopped = _compress(plan, study_dir, ex, mpi, resume, failed_specimens, say)
    finally:
        ex.close()
    finished = [r.name for r in plan.runs if r.name not in failed and r.name not in stopped]
    for name, err in failed.items():
        say(f"study: {name} FAILED: {err}")
    # runs of the study outside --runs that the folder does not hold finished yet
    waiting = [r.name for r in full.runs if r.name not in {p.name for p in plan.runs}
               and not run_is_complete(study_dir / "runs" / r.variant / f"seed-{r.seed}")]
    report = None
    if stopped:          # not over: a report of part of the study would read like all of it
        say(f"study: stopped as asked: {len(stopped)} runs not finished (at their checkpoints or "
            f"not started); continue with --resume")
    elif waiting:
        say(f"study: {len(full.runs) - len(waiting)} of {len(full.runs)} runs complete in "
            f"{study_dir}; the report is written when all are (the others: --resume, or "
            f"--runs {' '.join(waiting)})")
    elif finished:
        from .report import write_study_report
        report = write_study_report(study_dir, full, failed, quiet=quiet)
        say(f"study: report in {report}")
    return dict(study_dir=str(study_dir), finished=finished, failed=failed, report=str(report),
                wall_time=time.monotonic() - t0, executor=executor, stopped=stopped, waiting=waiting)


def select_runs(plan: StudyPlan, names: list[str]) -> StudyPlan:
    """The plan with only the named runs (and the specimens they compress)."""
    known = {r.name: r for r in plan.runs}
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ConfigError(f"--runs {' '.join(unknown)}: not a run of this study; its runs are "
                          f"{', '.join(known)}")
    runs = [r for r in plan.runs if r.name in set(names)]
    return dataclasses.replace(plan, runs=runs,
                               specimens={k: v for k, v in plan.specimens.items()
                                          if k in {r.specimen for r in runs}})


def _refuse_changed_runs(plan: StudyPlan, study_dir: Path) -> None:
    """--resume reuses what a run folder holds: refuse, before anything runs, when a run of the
    plan was made with another configuration (the study file changed since), instead of
    silently reporting the old run under the new file's name. Adding variants or seeds is
    fine: their folders do not exist yet."""
    for run in plan.runs:
        saved = study_dir / "runs" / run.variant / f"seed-{run.seed}" / "config.toml"
        if saved.is_file() and not same_as_saved(saved, run.cfg):
            raise ConfigError(f"--resume: {saved.parent} was run with another configuration than "
                              f"the study file gives it now; use a new --output or --overwrite")


def run_progress(run_dir: Path) -> str:
    """One line of how far a running run is, from its progress.json ('' if it has none yet)."""
    try:
        p = json.loads((Path(run_dir) / PROGRESS).read_text())
    except (OSError, ValueError):
        return ""
    fields = ", ".join(f"{k} {v}" for k, v in p.get("fields", {}).items())
    eta = p.get("eta_s")
    eta = f", ETA {eta / 60:.0f} min at the recent rate" if eta is not None and \
        p.get("fraction", 0.0) < 1.0 else ""
    age = time.time() - p.get("updated", time.time())
    stale = f" (as of {age / 60:.0f} min ago)" if age > 120 else ""
    note = f"; {p['note']}" if p.get("note") else ""
    return (f"{p.get('stage', '?')} {100 * p.get('fraction', 0.0):.1f} % ({fields}{note}), "
            f"{p.get('elapsed_s', 0.0) / 60:.1f} min in this stage{eta}{stale}")


def _checkpoint_strain(state: dict) -> float | None:
    """The loading strain of an oedometer checkpoint (plate positions at its time, against
    the heights where loading began), None for another protocol."""
    proto, walls = state.get("protocol") or {}, state.get("walls") or {}
    if not {"z_top0", "z_bottom0"} <= set(proto) or not {"top", "bottom"} <= set(walls):
        return None
    at = {w: walls[w]["x0"] + walls[w]["v"] * (state["time"] - walls[w]["t0"]) for w in ("top", "bottom")}
    h0 = proto["z_top0"] - proto["z_bottom0"]
    return ((proto["z_top0"] - at["top"]) + (at["bottom"] - proto["z_bottom0"])) / h0


def study_status(study_file: str | Path, output: str | Path | None = None) -> list[str]:
    """One line per run of a study folder: complete, unfinished (where its last checkpoint
    is, and how far progress.json says it got since), failed, or not started; then a line of
    totals. Reads files only: it runs nothing, under any executor (a SLURM study's folder on
    a login node)."""
    plan = load_study(study_file)
    study_dir = Path(output) if output else plan.cfg.run_dir()
    if not (study_dir / "runs").is_dir():
        raise FileNotFoundError(f"{study_dir}: no study folder here (start it with pycrush study "
                                f"{study_file})")
    lines, kinds = [], []
    for run in plan.runs:
        d = study_dir / "runs" / run.variant / f"seed-{run.seed}"
        log = study_dir / "logs" / f"{run.variant}_seed-{run.seed}.log"
        if run_is_complete(d):
            kinds.append("complete")
            s = json.loads((d / "summary.json").read_text())
            rep = s.get("stages", {}).get("compress", {})
            lines.append(f"{run.name}: complete, {s.get('events')} events, {rep.get('particles', '?')} "
                         f"particles, {rep.get('wall_time', s.get('wall_time', 0)) / 60:.1f} min of loading")
            continue
        try:
            state = read_checkpoint(d)
        except Exception:   # noqa: BLE001 - no usable checkpoint: not started (or a failed start)
            state = None
        if state is None or state["stage"] != "compress":
            failed = log.is_file() and "failed" in _last_line(log).lower()
            kinds.append("failed" if failed else "not started")
            lines.append(f"{run.name}: " + (f"failed: {_last_line(log)}" if failed else "not started"))
            continue
        kinds.append("unfinished")
        strain = _checkpoint_strain(state)
        drv = state.get("driver") or {}
        where = f"snapshot {state['snapshot']}" + (f" + checkpoint {state['part']}" if state.get("part") else "")
        line = (f"{run.name}: unfinished, last checkpoint at "
                + (f"{100 * strain:.2f} % strain " if strain is not None else "")
                + f"({where}), {drv.get('counters', {}).get('events', '?')} events, "
                f"{drv.get('loading_elapsed', 0.0) / 60:.1f} min of loading")
        now = run_progress(d)
        if now:
            line += f"; progress.json: {now}"
        if log.is_file() and "failed" in _last_line(log).lower():
            line += f"; its last attempt failed: {_last_line(log)}"
        if (d / STOP).is_file():
            line += "; asked to stop at its next checkpoint"
        lines.append(line)
    counts = {k: kinds.count(k) for k in ("complete", "unfinished", "failed", "not started")}
    return lines + [f"study: {counts['complete']} of {len(lines)} runs complete, "
                    f"{counts['unfinished']} unfinished, {counts['failed']} failed, "
                    f"{counts['not started']} not started"
                    + ("; the study was asked to stop (--resume continues it)"
                       if (study_dir / STOP).is_file() else "")]


def _wait(ex, futures: dict, say, what: str, quiet_every: float = 10.0, folders: dict | None = None,
          detail_every: float = 300.0) -> dict:
    """Exit code of every future; a status line every ``quiet_every`` s while waiting, and
    every ``detail_every`` s a line per running run from its progress.json (``folders``: run
    name -> run folder)."""
    last, last_detail = 0.0, time.monotonic()
    while True:
        states = {k: ex.state(f) for k, f in futures.items()}
        if all(s == "done" for s in states.values()):
            break
        if time.monotonic() - last > quiet_every:
            last = time.monotonic()
            counts = {s: sum(v == s for v in states.values()) for s in ("done", "running", "queued")}
            say(f"study: {what}: {counts['done']} done, {counts['running']} running, "
                f"{counts['queued']} queued")
        if folders and time.monotonic() - last_detail > detail_every:
            last_detail = time.monotonic()
            for k, st in states.items():
                line = run_progress(folders[k]) if st == "running" and k in folders else ""
                if line:
                    say(f"study:   {k}: {line}")
        time.sleep(0.5)
    codes = {}
    for k, f in futures.items():
        try:
            codes[k] = f.result()
        except Exception as exc:  # noqa: BLE001 - a scheduler's failure is one run's failure
            codes[k] = str(exc).strip().splitlines()[-1][:300] if str(exc).strip() else repr(exc)
    return codes


def _prepare_specimens(plan: StudyPlan, study_dir: Path, ex, mpi, resume, say) -> dict:
    futures = {}
    for name, cfg in plan.specimens.items():
        folder = study_dir / "specimens" / name
        if resume and (folder / "checkpoint.json").is_file() and \
                read_checkpoint(folder)["stage"] == "consolidate":
            continue
        toml = study_dir / "specimens" / f"{name}.toml"
        toml.write_text(to_toml(cfg))
        say(f"study: preparing and consolidating {name}")
        futures[name] = ex.submit(_pycrush(mpi) + ["run", str(toml), "-o", str(folder), "--overwrite",
                                                   "--stop-after", "consolidate", "-q"],
                                  study_dir / "logs" / f"{name}.log")
    codes = _wait(ex, futures, say, "specimens") if futures else {}
    return {n: _last_line(study_dir / "logs" / f"{n}.log") for n, c in codes.items() if c != 0}


def _compress(plan: StudyPlan, study_dir: Path, ex, mpi, resume, failed_specimens, say) -> dict:
    failed, futures, folders = {}, {}, {}
    for run in plan.runs:
        run_dir = study_dir / "runs" / run.variant / f"seed-{run.seed}"
        toml = study_dir / "runs" / run.variant / f"seed-{run.seed}.toml"
        log = study_dir / "logs" / f"{run.variant}_seed-{run.seed}.log"
        if run.specimen in failed_specimens:
            failed[run.name] = f"its specimen failed: {failed_specimens[run.specimen]}"
            continue
        if resume and run_is_complete(run_dir):
            continue
        go_on = ["run", str(toml), "-o", str(run_dir), "--resume", "-q"]
        if resume and (run_dir / "checkpoint.json").is_file() and \
                json.loads((run_dir / "checkpoint.json").read_text())["stage"] in ("compress",):
            args = go_on
        else:
            toml.parent.mkdir(parents=True, exist_ok=True)
            toml.write_text(to_toml(run.cfg))
            args = ["run", str(toml), "-o", str(run_dir), "--overwrite", "-q",
                    "--from-specimen", str(study_dir / "specimens" / run.specimen)]
        # (a SLURM job requeued at its time limit goes on with go_on: executors.RunCommand)
        futures[run.name] = ex.submit(_pycrush(mpi) + args, log, resume=_pycrush(mpi) + go_on,
                                      run_dir=run_dir, stop_file=study_dir / STOP)
        folders[run.name] = run_dir
    codes = _wait(ex, futures, say, "runs", folders=folders) if futures else {}
    stopped = []
    for run in plan.runs:
        if codes.get(run.name) == EXIT_STOPPED:
            stopped.append(run.name)
        elif run.name in codes and codes[run.name] != 0:
            failed[run.name] = _last_line(study_dir / "logs" / f"{run.variant}_seed-{run.seed}.log")
    return failed, stopped


def stop_study(study_file: str | Path, output: str | Path | None = None) -> list[str]:
    """Ask a running study to stop without losing anything: a STOP file in the study folder
    (queued runs do not start) and in every unfinished run's folder (a running run ends
    right after its next checkpoint, within ``[compression].checkpoint_interval_mm`` of plate
    travel, and exits with EXIT_STOPPED; the study then ends). ``--resume`` continues all of
    them on the paths they would have taken. Returns what it did, a line each."""
    plan = load_study(study_file)
    study_dir = Path(output) if output else plan.cfg.run_dir()
    if not (study_dir / "runs").is_dir():
        raise FileNotFoundError(f"{study_dir}: no study folder here")
    write_text(study_dir / STOP, "asked by pycrush study --stop\n")
    lines = []
    for run in plan.runs:
        d = study_dir / "runs" / run.variant / f"seed-{run.seed}"
        if d.is_dir() and not run_is_complete(d):
            write_text(d / STOP, "asked by pycrush study --stop\n")
            lines.append(f"{run.name}: asked to stop at its next checkpoint")
    return lines + [f"queued runs of {study_dir} will not start; continue with: pycrush study "
                    f"{study_file} -o {study_dir} --resume"]
