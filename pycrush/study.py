"""A study: one prepared and consolidated specimen, compressed once per variant.

The study file is a run configuration plus a ``[study]`` table::

    [study]
    configurations = [4, 9, 21, 45]     # fragments per breakage, one run each

Layout of the study folder (``[run].output`` or ``runs/<run.name>``)::

    specimen/            pycrush run --stop-after consolidate (its checkpoint is shared)
    config_N.toml        the configuration of variant N (the study file with configuration = N)
    config_N/            pycrush run config_N.toml --from-specimen specimen (own checkpoints)
    logs/config_N.log    the variant's output
    report/              report.md, figures, study.h5 (headline numbers per variant)

Each variant runs in its own process (``--jobs`` at once, each under ``mpiexec -n M`` with
``--mpi M``), so a variant that fails stops alone; ``--resume`` continues every unfinished
variant from its last checkpoint and skips finished ones.
"""
from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import time
import tomllib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from .config import Config, ConfigError, config_from_dict, to_toml
from .run.checkpoint import run_is_complete

STUDY_KEYS = {"configurations"}


def load_study(path: str | Path) -> tuple[Config, list[int]]:
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read study file ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    study = data.pop("study", None)
    if not isinstance(study, dict):
        raise ConfigError(f"{path}: a study file needs a [study] table with configurations = [...]")
    for key in study:
        if key not in STUDY_KEYS:
            raise ConfigError(f"[study].{key}: unknown key; allowed keys: {', '.join(sorted(STUDY_KEYS))}")
    confs = study.get("configurations")
    if not isinstance(confs, list) or not confs or any(
            isinstance(c, bool) or c not in (4, 9, 21, 45) for c in confs) or len(set(confs)) != len(confs):
        raise ConfigError(f"[study].configurations = {confs!r}: must be a list of distinct values "
                          f"from 4, 9, 21, 45")
    data.setdefault("breakage", {})["enabled"] = True
    cfg = config_from_dict(data, source=str(path))
    return cfg, list(confs)


def variant(cfg: Config, n: int) -> Config:
    return dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, name=f"config_{n}"),
                               breakage=dataclasses.replace(cfg.breakage, configuration=n))


def _pycrush(mpi: int) -> list[str]:
    exe = [sys.executable, "-m", "pycrush.cli"]
    if mpi > 1:
        return [str(Path(sys.executable).parent / "mpiexec"), "-n", str(mpi)] + exe
    return exe


def _last_progress(log: Path) -> str:
    try:
        lines = [l for l in log.read_text(errors="replace").replace("\r", "\n").splitlines() if l.strip()]
    except OSError:
        return "starting"
    return lines[-1].strip()[:150] if lines else "starting"


def run_study(study_file: str | Path, jobs: int = 1, mpi: int = 1, resume: bool = False,
              output: str | Path | None = None, overwrite: bool = False, quiet: bool = False) -> dict:
    cfg, confs = load_study(study_file)
    study_dir = Path(output) if output else cfg.run_dir()
    if study_dir.exists() and any(study_dir.iterdir()) and not (resume or overwrite):
        raise FileExistsError(f"study folder {study_dir} exists; pass --resume to continue it or "
                              f"--overwrite to start again")
    if overwrite and not resume and study_dir.exists():
        import shutil
        shutil.rmtree(study_dir)
    (study_dir / "logs").mkdir(parents=True, exist_ok=True)
    say = (lambda *a: None) if quiet else (lambda msg: print(msg, flush=True))
    t0 = time.monotonic()

    # 1. the shared specimen
    specimen = study_dir / "specimen"
    spec_cfg = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, name="specimen"))
    spec_toml = study_dir / "specimen.toml"
    if not (resume and (specimen / "checkpoint.json").is_file()):
        spec_toml.write_text(to_toml(spec_cfg))
        say(f"study: preparing and consolidating the specimen in {specimen}")
        cmd = _pycrush(mpi) + ["run", str(spec_toml), "-o", str(specimen), "--overwrite",
                               "--stop-after", "consolidate"] + (["-q"] if quiet else [])
        res = subprocess.run(cmd)
        if res.returncode != 0:
            raise RuntimeError(f"specimen preparation failed (exit {res.returncode}); see {specimen}")

    # 2. one compression per configuration
    def run_variant(n: int) -> tuple[int, int]:
        name = f"config_{n}"
        toml = study_dir / f"{name}.toml"
        run_dir = study_dir / name
        if resume and run_is_complete(run_dir):
            return n, 0
        if resume and (run_dir / "checkpoint.json").is_file() and \
                json.loads((run_dir / "checkpoint.json").read_text())["stage"] == "compress":
            args = ["run", str(toml), "-o", str(run_dir), "--resume"]
        else:
            toml.write_text(to_toml(variant(cfg, n)))
            args = ["run", str(toml), "-o", str(run_dir), "--overwrite", "--from-specimen", str(specimen)]
        with open(study_dir / "logs" / f"{name}.log", "a") as log:
            return n, subprocess.run(_pycrush(mpi) + args, stdout=log, stderr=subprocess.STDOUT).returncode

    results: dict[int, int] = {}
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        futures = {n: pool.submit(run_variant, n) for n in confs}
        while not all(f.done() for f in futures.values()):
            time.sleep(1.0 if quiet else 10.0)
            if not quiet:
                done = [n for n, f in futures.items() if f.done()]
                running = [n for n, f in futures.items() if f.running()]
                queued = [n for n in futures if n not in done and n not in running]
                say(f"study: {len(done)} done, {len(running)} running, {len(queued)} queued"
                    + (f" ({', '.join(f'config_{n}' for n in queued)})" if queued else ""))
                for n in running:
                    say(f"study: config_{n}: {_last_progress(study_dir / 'logs' / f'config_{n}.log')}")
        for n, f in futures.items():
            results[n] = f.result()[1]
    failed = {n: rc for n, rc in results.items() if rc != 0}
    for n, rc in failed.items():
        say(f"study: config_{n} FAILED (exit {rc}); its files so far are in {study_dir / f'config_{n}'}; "
            f"see {study_dir / 'logs' / f'config_{n}.log'}")

    # 3. analysis and comparison report of the variants that finished
    done = [n for n in confs if n not in failed]
    report = None
    if done:
        report = write_study_report(study_dir, done, quiet=quiet)
        say(f"study: report in {report}")
    return dict(study_dir=str(study_dir), finished=done, failed=failed, report=str(report),
                wall_time=time.monotonic() - t0)


def write_study_report(study_dir: Path, confs: list[int], quiet: bool = True) -> Path:
    import h5py
    import numpy as np

    from .analysis.report import headline, write_report
    from .analysis.run import analyze_run, load_analysis
    from .io.atomic import atomic_path
    from .plotting.study import write_figures
    runs, dirs = {}, {}
    for n in confs:
        d = study_dir / f"config_{n}"
        analyze_run(d, progress=not quiet)
        runs[f"config_{n}"], dirs[f"config_{n}"] = load_analysis(d), d
    out = study_dir / "report"
    figures = write_figures(runs, out)
    path = write_report(runs, dirs, out, figures)
    heads = {k: headline(a, json.loads((dirs[k] / "summary.json").read_text())) for k, a in runs.items()}
    with atomic_path(out / "study.h5") as tmp:
        with h5py.File(tmp, "w") as h5:
            h5["configuration"] = np.array(confs)
            for key in next(iter(heads.values())):
                h5[key] = np.array([heads[f"config_{n}"][key] for n in confs], float)
    return path
