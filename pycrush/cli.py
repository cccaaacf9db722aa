"""Command line: ``pycrush run | analyze | report | study | fragments``.

Exit codes: 0 success; 1 the simulation failed (LAMMPS error, lost atoms, NaN, no
convergence) - files written so far are kept; 2 bad input (configuration, template,
run folder already exists) - nothing is written; 75 stopped at a checkpoint as asked (a
``STOP`` file in the run folder, ``pycrush study --stop``) - ``--resume`` continues on the
same path; 130 interrupted (Ctrl-C) - files kept, ``--resume`` continues.
"""
from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
EXIT_INTERRUPTED = 130        # 128 + SIGINT, as a shell reports Ctrl-C


class BadInput(Exception):
    """Reported as one line, exit code 2."""


def _prepare_run_dir(run_dir: Path, overwrite: bool, is_root: bool) -> None:
    if run_dir.exists() and any(run_dir.iterdir()):
        if not overwrite:
            raise BadInput(f"run folder {run_dir} exists and is not empty; pass --overwrite to "
                           f"replace it or --output DIR to write elsewhere")
        if is_root:
            shutil.rmtree(run_dir)
    if is_root:
        run_dir.mkdir(parents=True, exist_ok=True)


def check_templates(driver, comm) -> None:
    """Every input the run will send, checked before anything runs: placeholders (render)
    and, with a throwaway LAMMPS instance, command and style names, named by template:line."""
    from .engine.lammps import LammpsEngine
    from .templates import TemplateError
    rendered = driver.protocol.rendered_inputs()
    with LammpsEngine(None, comm) as lmp:
        problems = [p for r in rendered.values() for p in lmp.check_input(r)]
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise TemplateError(problems[0] + more)


def cmd_run(args) -> int:
    from .config import ConfigError, load_config, same_as_saved
    from .engine import EngineError, mpi_world
    from .fragments import PatternError
    from .run import CheckpointError, RunFailed, make_driver, read_checkpoint, run_is_complete
    from .run.checkpoint import EXIT_STOPPED, STOP, StoppedAtCheckpoint
    from .templates import TemplateError

    comm = mpi_world()
    is_root = comm is None or comm.Get_rank() == 0
    say = (lambda msg: print(msg, file=sys.stderr)) if is_root else (lambda msg: None)
    start_from = None
    run_dir = None
    try:
        cfg = load_config(args.config)
        for note in cfg.notes:
            say(f"pycrush: note: {note}")
        run_dir = Path(args.output) if args.output else cfg.run_dir()
        driver = make_driver(cfg, run_dir, comm, progress=not args.quiet)
        stages = driver.protocol.stages
        if args.stop_after is not None and args.stop_after not in stages:
            raise BadInput(f"--stop-after {args.stop_after}: the {cfg.protocol.name} protocol has "
                           f"the stages {', '.join(stages)}")
        check_templates(driver, comm)   # template errors before anything is written
        if args.resume:
            read_checkpoint(run_dir)
            if not same_as_saved(run_dir / "config.toml", cfg):
                raise BadInput(f"{args.config} differs from the configuration of {run_dir} "
                               f"(config.toml there); resume with that file")
            if run_is_complete(run_dir):
                if is_root:
                    print(f"pycrush: {run_dir} is already complete")
                return EXIT_OK
            start_from = run_dir
            if is_root:       # a STOP left from before would end this run at once
                (run_dir / STOP).unlink(missing_ok=True)
        else:
            if args.from_specimen:
                state = read_checkpoint(args.from_specimen)
                if state["stage"] not in driver.protocol.checkpoint_after:
                    raise BadInput(f"--from-specimen {args.from_specimen}: its checkpoint is at stage "
                                   f"{state['stage']!r}, not a consolidated specimen")
                start_from = Path(args.from_specimen)
            _prepare_run_dir(run_dir, args.overwrite, is_root)
        if comm is not None:
            comm.Barrier()
    except (ConfigError, TemplateError, PatternError, BadInput, CheckpointError) as exc:
        say(f"pycrush: error: {exc}")
        return EXIT_BAD_INPUT
    try:
        summary = driver.run(stop_after=args.stop_after, start_from=start_from)
    except (EngineError, RunFailed) as exc:
        say(f"pycrush: run failed: {exc}\npycrush: files written so far are kept in {run_dir}")
        return EXIT_FAILED
    except StoppedAtCheckpoint as exc:
        say(f"pycrush: {exc}; continue with: pycrush run {args.config} -o {run_dir} --resume")
        return EXIT_STOPPED
    except KeyboardInterrupt:
        say(f"\npycrush: interrupted; files written so far are kept in {run_dir} "
            f"(continue with: pycrush run {args.config} -o {run_dir} --resume)")
        return EXIT_INTERRUPTED
    if is_root:
        print(f"pycrush: run finished in {summary['wall_time']:.1f} s; results in {run_dir}")
    return EXIT_OK


def cmd_fragments(args) -> int:
    from .fragments import PatternError, load_pattern, study_configuration
    try:
        configs = [study_configuration(n) for n in (4, 9, 21, 45)]
        configs += [load_pattern(p) for p in args.pattern or []]
    except PatternError as exc:
        print(f"pycrush: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print("Fragment configurations (unit parent sphere; s = phi^(-1/3) restores its volume)")
    print("Delta: decades of size one breakage takes off its parent's mass (B_t = Delta x the "
          "mass-weighted mean generation)")
    print(f"{'name':<16}{'fragments':>10}{'phi':>10}{'s':>10}{'r_min':>10}{'s*r_min':>10}{'Delta':>10}")
    for c in configs:
        row = c.table_row()
        print(f"{row['name']:<16}{row['fragments']:>10d}{row['solid_fraction']:>10.5f}"
              f"{row['expansion_factor']:>10.5f}{row['radius_min']:>10.5f}"
              f"{row['radius_min_expanded']:>10.5f}{row['size_reduction']:>10.5f}")
    if args.plot:
        from .plotting.fragments import plot_configurations
        plot_configurations(configs, args.plot, expanded=args.expanded)
        print(f"figure written to {args.plot}")
    return EXIT_OK


def cmd_analyze(args) -> int:
    from .analysis.run import AnalysisError, analyze_run
    try:
        for d in args.run_dir:
            analyze_run(d, progress=not args.quiet, alpha_fit=args.alpha_fit)
    except (AnalysisError, OSError) as exc:
        print(f"pycrush: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return EXIT_OK


def cmd_report(args) -> int:
    from .analysis.report import write_grain_report, write_report
    from .analysis.run import AnalysisError, analyze_run, load_analysis
    runs, dirs = {}, {}
    try:
        for d in args.run_dir:
            d = Path(d)
            if not (d / "analysis.h5").is_file() or args.reanalyze:
                analyze_run(d, progress=not args.quiet, alpha_fit=args.alpha_fit)
            label = d.name if d.name not in runs else str(d)
            runs[label], dirs[label] = load_analysis(d), d
        kinds = {a["protocol"] for a in runs.values()}
        if len(kinds) > 1:
            raise AnalysisError(f"cannot overlay runs of different protocols ({', '.join(sorted(kinds))}) "
                                f"in one report; report them separately")
    except (AnalysisError, OSError, ValueError) as exc:
        print(f"pycrush: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    out = Path(args.out)
    if kinds == {"single_grain"}:
        from .config import load_config
        from .plotting.weibull import write_figures
        figures = write_figures(runs, out)
        report = write_grain_report(runs, {k: load_config(d / "config.toml") for k, d in dirs.items()},
                                    out, figures)
    else:
        from .plotting.study import write_figures
        figures = write_figures(runs, out)
        report = write_report(runs, dirs, out, figures)
    print(f"pycrush: report written to {report} ({len(figures)} figure files)")
    return EXIT_OK


def cmd_study(args) -> int:
    from .config import ConfigError
    from .run.checkpoint import EXIT_STOPPED
    from .study import ExecutorError, run_study, stop_study, study_status
    if args.stop:
        try:
            print("\n".join(f"pycrush study: {line}" for line in stop_study(args.study, output=args.output)))
        except (ConfigError, FileNotFoundError) as exc:
            print(f"pycrush: error: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        return EXIT_OK
    if args.status:
        try:
            print("\n".join(study_status(args.study, output=args.output)))
        except (ConfigError, FileNotFoundError) as exc:
            print(f"pycrush: error: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        return EXIT_OK
    try:
        res = run_study(args.study, executor=args.executor, jobs=args.jobs, mpi=args.mpi,
                        resume=args.resume, output=args.output, overwrite=args.overwrite,
                        quiet=args.quiet, scheduler=args.scheduler, partition=args.partition,
                        time_min=args.time_min, requeues=args.requeues, runs=args.runs)
    except (ConfigError, FileExistsError, ExecutorError) as exc:
        print(f"pycrush: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("\npycrush: study interrupted; continue with --resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    if res["stopped"]:
        print(f"pycrush: study stopped as asked after {res['wall_time']:.0f} s: {len(res['finished'])} "
              f"runs done, {len(res['stopped'])} to go; continue with: pycrush study {args.study}"
              + (f" -o {args.output}" if args.output else "") + " --resume")
        return EXIT_STOPPED
    print(f"pycrush: study finished in {res['wall_time']:.0f} s ({res['executor']}): "
          f"{len(res['finished'])} runs done"
          + (f", {len(res['failed'])} failed" if res["failed"] else "")
          + (f"; {len(res['waiting'])} runs of the study not complete yet, no report"
             if res["waiting"] else f"; report {res['report']}"))
    return EXIT_FAILED if res["failed"] else EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    from .analysis.fractal import FITS      # numpy only: the parser stays quick to build
    p = argparse.ArgumentParser(prog="pycrush", description=__doc__.split("\n")[0] + "\n\n" +
                                "Exit codes: 0 success, 1 simulation failed, 2 bad input, 130 interrupted.",
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run the test protocol of CONFIG into a run folder",
                       description="Run the test of CONFIG ([protocol].name): the oedometer "
                                   "(prepare by radius expansion, consolidate with servo walls, "
                                   "compress in 1D) or single_grain (grains crushed one at a time "
                                   "between plates), writing a run folder. Under MPI: "
                                   "mpiexec -n N pycrush run CONFIG.")
    r.add_argument("config", help="TOML run configuration (see inputs/)")
    r.add_argument("--output", "-o", help="run folder (default: [run].output or runs/<name>)")
    r.add_argument("--overwrite", action="store_true", help="replace an existing run folder")
    r.add_argument("--stop-after", metavar="STAGE",
                   help="stop after this stage (oedometer: prepare, consolidate, compress)")
    r.add_argument("--quiet", "-q", action="store_true", help="no progress display")
    r.add_argument("--resume", action="store_true",
                   help="continue the run in the run folder from its last checkpoint (a snapshot)")
    r.add_argument("--from-specimen", metavar="DIR",
                   help="skip preparation: compress the consolidated specimen saved in DIR "
                        "(a run folder stopped after consolidation)")
    r.set_defaults(func=cmd_run)
    f = sub.add_parser("fragments", help="table (and figure) of the fragment configurations",
                       description="Print the Apollonian configurations of 4, 9, 21 and 45 fragments "
                                   "(and any user pattern files): count, solid fraction phi, "
                                   "expansion factor s, smallest radius.")
    f.add_argument("--plot", metavar="PNG", help="draw the configurations in 3D into this PNG")
    f.add_argument("--expanded", action="store_true", help="draw radii after expansion (s r)")
    f.add_argument("--pattern", action="append", metavar="FILE",
                   help="also show a user pattern (JSON or CSV of x,y,z,r); repeatable")
    f.set_defaults(func=cmd_fragments)
    st = sub.add_parser("study", help="variants x seeds of a configuration, compared as ensembles",
                        description="Run every variant ([study].vary) and breakage seed ([study].seeds) "
                                    "of a study file, each compressing its prepared specimen, analyse "
                                    "them and write report/ with ensemble means +- standard errors "
                                    "(pycrush/study/__init__.py for the folder layout).")
    st.add_argument("study", help="study file: a run configuration plus a [study] table")
    st.add_argument("--executor", choices=("local", "dask", "slurm"),
                    help="where runs execute (default local, or [cluster].executor)")
    st.add_argument("--jobs", type=int, help="local: runs at once; dask without --scheduler: workers")
    st.add_argument("--mpi", type=int, metavar="N", help="run each run on N MPI ranks")
    st.add_argument("--scheduler", help="dask: address of a running scheduler (tcp://host:8786)")
    st.add_argument("--partition", help="slurm: partition")
    st.add_argument("--time-min", type=int, help="slurm: time limit per job [min]")
    st.add_argument("--requeues", type=int, metavar="N",
                    help="slurm: a job that reaches its time limit is requeued up to N times and "
                         "continues from the run's last checkpoint (default 3)")
    st.add_argument("--resume", action="store_true", help="skip finished runs, continue unfinished ones")
    st.add_argument("--runs", nargs="+", metavar="NAME",
                    help="run only these runs of the study (names as in --status, e.g. "
                         "configuration-9/seed-2): a study made in parts, on several machines or "
                         "days; the report is written when every run is complete in the folder")
    st.add_argument("--status", action="store_true",
                    help="print where every run of the study folder is (complete, unfinished at "
                         "which strain, failed, not started) and run nothing")
    st.add_argument("--stop", action="store_true",
                    help="ask the running study to stop without losing anything: every running "
                         "run ends at its next checkpoint, queued runs do not start; --resume "
                         "continues them on the same paths")
    st.add_argument("--output", "-o", help="study folder (default: [run].output or runs/<name>)")
    st.add_argument("--overwrite", action="store_true", help="start an existing study folder again")
    st.add_argument("--quiet", "-q", action="store_true")
    st.set_defaults(func=cmd_study)
    a = sub.add_parser("analyze", help="build analysis.h5 of run folders from their files",
                       description="Read each run's snapshot dumps (MDAnalysis) and contact files into "
                                   "RUN_DIR/analysis.h5: gradations, fractal dimension, B_r, particle "
                                   "stress, fabric, roses, PDFs, generation tables. Idempotent.")
    a.add_argument("run_dir", nargs="+")
    a.add_argument("--alpha-fit", choices=FITS, default="paper",
                   help="points of the fractal-dimension fit: every particle over all sizes "
                        "(paper, default), each distinct size, sizes evenly in log d, only "
                        "fragment sizes below the initial d_min, or only the sizes at or above "
                        "the comminution limit (crushable; pycrush/analysis/fractal.py)")
    a.add_argument("--quiet", "-q", action="store_true")
    a.set_defaults(func=cmd_analyze)
    rp = sub.add_parser("report", help="figures (PNG+PDF) and a markdown report of one or more runs",
                        description="Overlay the measurements of the given runs (analysed first when "
                                    "needed) and write figures and report.md into --out.")
    rp.add_argument("run_dir", nargs="+")
    rp.add_argument("--out", required=True, help="output folder")
    rp.add_argument("--reanalyze", action="store_true", help="rebuild analysis.h5 even if present")
    rp.add_argument("--alpha-fit", choices=FITS, default="paper",
                    help="as for analyze (used when analysis.h5 is built)")
    rp.add_argument("--quiet", "-q", action="store_true")
    rp.set_defaults(func=cmd_report)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
