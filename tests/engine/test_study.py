"""pycrush study: a tiny sweep (2 configurations x 2 seeds) through the local executor, a
Dask LocalCluster and submitit's local executor; ensembles in the report; resume; failures
isolated; bad study files refused in one line. Assertions hold for any trajectory."""
import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from pycrush import study as study_mod
from pycrush.config import ConfigError
from pycrush.io.store import read_table

STUDY = Path(__file__).parent.parent / "data" / "tiny_study.toml"


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study") / "s"
    res = study_mod.run_study(STUDY, jobs=2, output=out, quiet=True)
    return out, res


def _sweep(path, vary='"breakage.configuration" = [4]', seeds=1):
    """The tiny study with another sweep, compressed half as far (one snapshot after the
    start): for the executor and failure tests, which test how runs are dispatched and
    collected, not what they compute."""
    text = STUDY.read_text()
    for old, new in (('vary = { "breakage.configuration" = [4, 45] }\nseeds = 2',
                      f'vary = {{ {vary} }}\nseeds = {seeds}'),
                     ("displacement_mm = 0.6", "displacement_mm = 0.3")):
        assert old in text
        text = text.replace(old, new)
    path.write_text(text)
    return path


def _run(out, variant, seed):
    return out / "runs" / variant / f"seed-{seed}"


def test_every_run_compresses_the_shared_specimen(tiny_study):
    out, res = tiny_study
    assert sorted(res["finished"]) == ["configuration-4/seed-1", "configuration-4/seed-2",
                                       "configuration-45/seed-1", "configuration-45/seed-2"]
    assert not res["failed"] and res["executor"] == "local"
    (specimen,) = [p for p in (out / "specimens").iterdir() if p.is_dir()]
    starts = set()
    for v in ("configuration-4", "configuration-45"):
        for seed in (1, 2):
            d = _run(out, v, seed)
            comp = read_table(d / "results.h5", "compression")
            starts.add((comp["stress_vertical"][0], comp["void_ratio"][0]))
            assert Path(json.loads((d / "specimen.json").read_text())["source"]) == specimen.resolve()
            ev = read_table(d / "results.h5", "events")
            assert set(ev["fragments"]) == {int(v.split("-")[1])}
    assert len(starts) == 1                                 # the same start for every run
    # seeds differ in the fragments' orientations only: the same specimen, other events
    e1 = read_table(_run(out, "configuration-4", 1) / "results.h5", "events")
    e2 = read_table(_run(out, "configuration-4", 2) / "results.h5", "events")
    assert e1["step"][0] == e2["step"][0] and not np.array_equal(e1["step"], e2["step"])


def test_report_gives_means_with_standard_errors_and_resolved_differences(tiny_study):
    out, _ = tiny_study
    md = (out / "report" / "report.md").read_text()
    assert "## Headline numbers per variant" in md and "| configuration-4 | 2 |" in md
    assert " ± " in md and "## Differences between neighbouring variants" in md
    assert "configuration-45 − configuration-4" in md and "nan" not in md
    from pycrush.machine import describe
    assert f"Wall times are of: {describe()}, lammps 2025" in md       # where the runs ran
    # a study of the configurations checks the paper's claims, one verdict per claim
    from pycrush.study.claims import CLAIMS
    section = md.split("## The paper's claims on the number of fragments")[1].split("\n## ")[0]
    for _, _, text in CLAIMS:
        (line,) = [l for l in section.splitlines() if l.startswith(f"| {text} |")]
        assert line.rstrip(" |").rsplit("| ", 1)[1] in (
            "held", "contradicted", "not resolved", "not defined") or "generation" in line
    generations = md.split("## Generations at the end")[1].split("\n## ")[0]
    assert "| configuration-45 | 1 |" in generations
    with h5py.File(out / "report" / "study.h5") as h5:
        assert sorted(h5["runs/breakage.configuration"][()].tolist()) == [4, 4, 45, 45]
        assert sorted(h5["runs/seed"][()].tolist()) == [1, 1, 2, 2]
        assert np.all(h5["runs/events"][()] > 0)
        assert len(h5["series/configuration-4/seed-1/void_ratio"][()]) == 3
    for name in ("compression_curve", "relative_breakage", "particle_stress"):
        assert (out / "report" / f"{name}.png").stat().st_size > 5000
        assert (out / "report" / f"{name}.pdf").is_file()
    assert (out / "report" / "seed-1" / "gradation_number.png").is_file()


def test_the_study_compression_curve_is_the_mean_of_the_dense_records(tiny_study):
    """The e-log sigma band of the report: row by row the mean (and standard error) of the
    runs' dense records (results.h5:/record), drawn as one dense line per variant with the
    snapshots as markers - not the three snapshots joined."""
    from pycrush.analysis.ensemble import curve_mean_se
    from pycrush.analysis.run import load_analysis
    from pycrush.plotting.ensemble import plot_compression_curve
    from pycrush.study.report import record_mean_se
    out, _ = tiny_study
    dirs = [_run(out, "configuration-4", s) for s in (1, 2)]
    raw = [read_table(d / "results.h5", "record") for d in dirs]
    n = min(len(r["stress_vertical"]) for r in raw)
    assert n > 30                                  # 0.9 mm at 0.01 mm plus the snapshots
    analyses = [load_analysis(d) for d in dirs]
    m = record_mean_se([a["record"] for a in analyses])
    a, b = (r["stress_vertical"][:n] for r in raw)
    np.testing.assert_allclose(m["stress_vertical"][0], (a + b) / 2, rtol=1e-12)
    np.testing.assert_allclose(m["stress_vertical"][1], np.abs(a - b) / 2, rtol=1e-9, atol=1e-9)
    # a shared specimen and prescribed plates: the same void ratio in both runs, row by row
    np.testing.assert_allclose(raw[0]["void_ratio"][:n], raw[1]["void_ratio"][:n], rtol=1e-12)
    assert record_mean_se([analyses[0]["record"], {}]) == {}
    series = {k: curve_mean_se([x["series"][k] for x in analyses]) for k in ("stress_vertical", "void_ratio")}
    fig = plot_compression_curve({"configuration-4": {**series, "record": m, "runs": 2}})
    line, snaps = fig.axes[0].lines[:2]
    assert len(line.get_xdata()) == int(np.sum(m["stress_vertical"][0] > 0)) > 30
    assert len(snaps.get_xdata()) == int(np.sum(series["stress_vertical"][0] > 0)) <= 4
    assert line.get_linestyle() == "-" and snaps.get_linestyle() == "None"


def test_study_results_from_python_agree_with_study_h5(tiny_study):
    """pycrush.results on a study folder: a row per run, the numbers study.h5 holds."""
    from pycrush.results import StudyResults, open_results
    out, _ = tiny_study
    study = open_results(out)
    assert isinstance(study, StudyResults)
    runs = study.runs
    assert runs.rows == 4 and sorted(runs["variant"].tolist()) == ["configuration-4"] * 2 + \
        ["configuration-45"] * 2
    assert runs.unit("p_y_MPa") == "MPa" and runs.unit("events") == ""
    with h5py.File(out / "report" / "study.h5") as h5:
        by_run = {(v.decode(), int(s)): e for v, s, e in
                  zip(h5["runs/variant"][()], h5["runs/seed"][()], h5["runs/events"][()])}
    for v, s, e in zip(runs["variant"], runs["seed"], runs["events"]):
        assert by_run[(str(v), int(s))] == e
    one = study.run("configuration-45", seed=2)
    assert one.summary["events"] == by_run[("configuration-45", 2)]
    with pytest.raises(Exception, match="no finished run configuration-9/seed-1"):
        study.run("configuration-9")


def test_resume_skips_finished_runs_and_continues_the_others(tiny_study, monkeypatch, capsys):
    out, _ = tiny_study
    shutil.rmtree(_run(out, "configuration-45", 2))                      # never ran
    summary = _run(out, "configuration-4", 2) / "summary.json"           # killed mid-way
    s = json.loads(summary.read_text())
    s["complete"] = False
    summary.write_text(json.dumps(s))
    # pycrush study --status: where each run is, from the files alone
    from pycrush.cli import main
    assert main(["study", str(STUDY), "-o", str(out), "--status"]) == 0
    status = dict(l.split(": ", 1) for l in capsys.readouterr().out.splitlines())
    assert status["configuration-45/seed-2"] == "not started"
    assert status["study"] == "2 of 4 runs complete, 1 unfinished, 0 failed, 1 not started"
    assert status["configuration-4/seed-2"].startswith("unfinished, last checkpoint at ")
    comp = read_table(_run(out, "configuration-4", 2) / "results.h5", "compression")
    assert f"(snapshot {comp['index'][-1]})" in status["configuration-4/seed-2"]
    strain = float(status["configuration-4/seed-2"].split(" at ")[1].split(" %")[0])
    assert strain == pytest.approx(100 * comp["strain"][-1], abs=0.006)   # the last snapshot's
    assert status["configuration-4/seed-1"].startswith("complete, ")
    commands = []
    real = study_mod.executors.LocalExecutor.submit
    monkeypatch.setattr(study_mod.executors.LocalExecutor, "submit",
                        lambda self, cmd, log, **kw: commands.append(cmd) or real(self, cmd, log, **kw))
    res = study_mod.run_study(STUDY, jobs=2, output=out, resume=True, quiet=True)
    assert len(res["finished"]) == 4 and not res["failed"]
    assert main(["study", str(STUDY), "-o", str(out), "--status"]) == 0
    assert capsys.readouterr().out.count(": complete, ") == 4
    joined = sorted(" ".join(c) for c in commands)
    assert len(joined) == 2                                              # no specimen, 2 runs
    assert "--resume" in joined[0] or "--resume" in joined[1]
    assert any("configuration-45/seed-2" in c and "--from-specimen" in c for c in joined)


def test_the_same_sweep_runs_through_dask(tmp_path):
    pytest.importorskip("distributed")
    sweep = _sweep(tmp_path / "sweep.toml", seeds=2)    # two runs, on two Dask workers
    res = study_mod.run_study(sweep, executor="dask", jobs=2, output=tmp_path / "d", quiet=True)
    assert res["executor"] == "dask" and not res["failed"]
    assert sorted(res["finished"]) == ["configuration-4/seed-1", "configuration-4/seed-2"]
    assert (tmp_path / "d" / "report" / "report.md").is_file()


def test_slurm_path_through_submitit_local_executor(tmp_path):
    pytest.importorskip("submitit")
    one = _sweep(tmp_path / "one.toml")
    res = study_mod.run_study(one, executor="slurm", output=tmp_path / "s", quiet=True,
                              cluster="local", time_min=10)
    assert res["executor"] == "slurm" and res["finished"] == ["configuration-4/seed-1"]
    assert list((tmp_path / "s" / "slurm").iterdir())                  # submitit's job files


def test_a_failing_variant_does_not_stop_the_others(tmp_path, root):
    bad = tmp_path / "templates"
    shutil.copytree(root / "templates", bad)
    with open(bad / "compress.lmp", "a") as fh:    # LAMMPS refuses this only at compression
        fh.write("unfix no_such_fix\n")
    sweep = _sweep(tmp_path / "sweep.toml", f'"run.templates" = ["{root / "templates"}", "{bad}"]')
    res = study_mod.run_study(sweep, jobs=2, output=tmp_path / "s", quiet=True)
    assert len(res["finished"]) == 1 and len(res["failed"]) == 1
    (name, error), = res["failed"].items()
    assert "no_such_fix" in error and "compress.lmp:" in error
    assert "## Failed runs" in (tmp_path / "s" / "report" / "report.md").read_text()


@pytest.mark.parametrize("study, message", [
    ("[study]\nvary = { \"breakage.configuraton\" = [4] }\n", r"\[study\]\.vary\.\"breakage\.configuraton\": not a configuration key"),
    ("[study]\nvary = { \"breakage.configuration\" = [4, 7] }\n", r"\[study\]\.vary \(\"breakage\.configuration\" = 7\): \[breakage\]\.configuration = 7: must be one of"),
    ("[study]\nseeds = 0\n", r"\[study\]\.seeds = 0: must be an int in \[1, 10000\]"),
    ("[study]\nspecimen = \"each\"\n", r"\[study\]\.specimen = 'each': must be one of 'shared', 'per_seed'"),
    ("[study]\nrepeat = 3\n", r"\[study\]\.repeat: unknown key"),
    ("[run]\nname = 'x'\n", r"\[study\] table"),
])
def test_bad_study_files_are_refused_in_one_line(tmp_path, study, message):
    bad = tmp_path / "bad.toml"
    bad.write_text(study)
    with pytest.raises(ConfigError, match=message) as exc:
        study_mod.load_study(bad)
    assert "\n" not in str(exc.value)


def test_a_missing_scheduler_library_names_the_extra(tmp_path, monkeypatch):
    import builtins
    real = builtins.__import__

    def no_dask(name, *a, **kw):
        if name.startswith("distributed"):
            raise ImportError(name)
        return real(name, *a, **kw)
    monkeypatch.setattr(builtins, "__import__", no_dask)
    import importlib
    monkeypatch.setattr(importlib, "import_module", lambda name, *a: no_dask(name))
    with pytest.raises(study_mod.ExecutorError, match=r"needs the Python package 'distributed': pip install -e '\.\[cluster\]'"):
        study_mod.executors.make_executor("dask", tmp_path)


def test_resume_refuses_runs_made_with_another_configuration(tiny_study, tmp_path):
    out, _ = tiny_study
    changed = tmp_path / "changed.toml"
    changed.write_text(STUDY.read_text().replace("strength_mpa = 2000.0", "strength_mpa = 2100.0"))
    assert changed.read_text() != STUDY.read_text()
    with pytest.raises(ConfigError, match=r"--resume: .*configuration-4/seed-1 was run with another "
                                          r"configuration") as exc:
        study_mod.run_study(changed, jobs=1, output=out, resume=True, quiet=True)
    assert "\n" not in str(exc.value)


def test_stop_ends_a_running_study_at_checkpoints_and_resume_ends_like_the_uninterrupted_run(
        tiny_study, tmp_path, capsys):
    """pycrush study --stop while a run compresses: the run ends at its next checkpoint
    (snapshot 1 of 2), the study ends without a report and exits 75; --resume finishes the
    run, and its tables are those of the same run in the study that was never stopped."""
    import threading
    import time
    from pycrush.cli import main
    from pycrush.run.checkpoint import EXIT_STOPPED
    text = STUDY.read_text().replace('vary = { "breakage.configuration" = [4, 45] }\nseeds = 2',
                                     'vary = { "breakage.configuration" = [4] }\nseeds = 1')
    one = tmp_path / "one.toml"
    one.write_text(text)
    out, run = tmp_path / "s", tmp_path / "s" / "runs" / "configuration-4" / "seed-1"
    got = {}
    study = threading.Thread(target=lambda: got.update(
        rc=main(["study", str(one), "-o", str(out), "--jobs", "1", "-q"])))
    study.start()
    t0 = time.monotonic()
    while not ((run / "checkpoint.json").is_file() and
               json.loads((run / "checkpoint.json").read_text())["stage"] == "compress"):
        assert time.monotonic() - t0 < 300 and study.is_alive()
        time.sleep(0.2)
    assert main(["study", str(one), "-o", str(out), "--stop"]) == 0
    said = capsys.readouterr().out
    assert "configuration-4/seed-1: asked to stop at its next checkpoint" in said
    study.join(timeout=300)
    assert got["rc"] == EXIT_STOPPED
    assert "1 to go; continue with: pycrush study" in capsys.readouterr().out
    assert not (out / "report").exists()
    assert "stopped as asked" in (out / "logs" / "configuration-4_seed-1.log").read_text()
    assert json.loads((run / "checkpoint.json").read_text())["snapshot"] == 1
    assert not (run / "STOP").exists()
    assert main(["study", str(one), "-o", str(out), "--status"]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == (
        "study: 0 of 1 runs complete, 1 unfinished, 0 failed, 0 not started; the study was "
        "asked to stop (--resume continues it)")
    assert main(["study", str(one), "-o", str(out), "--resume", "-q"]) == 0
    assert not (out / "STOP").exists()
    ref = _run(tiny_study[0], "configuration-4", 1) / "results.h5"
    for table in ("compression", "events"):
        a, b = read_table(ref, table), read_table(run / "results.h5", table)
        for k in a:
            if k != "wall_time":
                np.testing.assert_array_equal(a[k], b[k], err_msg=f"{table}/{k}")


def test_a_study_made_in_parts_reports_once_every_run_is_there(tiny_study, tmp_path, monkeypatch, capsys):
    """--runs: a study spread over machines or days runs only the named runs; the report waits
    for the rest and is written by the part that completes the study."""
    from pycrush.cli import main
    parts = tmp_path / "parts"
    shutil.copytree(tiny_study[0], parts, ignore=shutil.ignore_patterns("report"))
    for seed in (1, 2):
        shutil.rmtree(_run(parts, "configuration-45", seed))
    commands = []
    real = study_mod.executors.LocalExecutor.submit
    monkeypatch.setattr(study_mod.executors.LocalExecutor, "submit",
                        lambda self, cmd, log, **kw: commands.append(cmd) or real(self, cmd, log, **kw))
    assert main(["study", str(STUDY), "-o", str(parts), "--resume", "-q",
                 "--runs", "configuration-45/seed-2"]) == 0
    out = capsys.readouterr().out
    assert "1 runs of the study not complete yet, no report" in out
    assert len(commands) == 1 and "--from-specimen" in commands[0]   # its specimen was there
    assert str(_run(parts, "configuration-45", 2)) in commands[0]
    assert not (parts / "report").exists()
    assert not _run(parts, "configuration-45", 1).exists()
    res = study_mod.run_study(STUDY, output=parts, resume=True, quiet=True,
                              runs=["configuration-45/seed-1"])
    assert res["waiting"] == [] and len(commands) == 2
    report = (parts / "report" / "report.md").read_text()
    assert "| configuration-45 | 2 |" in report and "| configuration-4 | 2 |" in report
    with pytest.raises(ConfigError, match=r"--runs configuration-9/seed-1: not a run of this study; "
                                          r"its runs are configuration-4/seed-1, ") as exc:
        study_mod.run_study(STUDY, output=tmp_path / "none", runs=["configuration-9/seed-1"])
    assert "\n" not in str(exc.value) and not (tmp_path / "none").exists()


def test_the_paper_study_table_gives_the_claims_the_study_report_gives(tiny_study, root, tmp_path):
    """benchmarks/paper_study.py keeps a study's runs as rows of a table (a paper-scale study
    is made in parts); the claims it computes from the rows are the study report's."""
    import importlib.util
    import sys
    sys.path.insert(0, str(root / "benchmarks"))
    spec = importlib.util.spec_from_file_location("_paper_study", root / "benchmarks" / "paper_study.py")
    ps = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ps)
    out, _ = tiny_study
    table = tmp_path / "runs.csv"
    dirs = [str(_run(out, v, s)) for v in ("configuration-4", "configuration-45") for s in (1, 2)]
    kept = tmp_path / "analyses"
    ps.main(["add", *dirs[:3], "--table", str(table), "--code", "test", "--analyses", str(kept)])
    ps.main(["add", *dirs[2:], "--table", str(table), "--analyses", str(kept)])   # 45/1 replaced
    rows = ps.read_table(table)
    assert [(r["configuration"], r["breakage_seed"]) for r in rows] == [("4", "1"), ("4", "2"),
                                                                       ("45", "1"), ("45", "2")]
    doc = ps.claims_doc(rows)
    report = (out / "report" / "report.md").read_text()
    claims_rows = [l for l in report.splitlines() if l.startswith("| the ") or l.startswith("| there ")
                   or l.startswith("| no particle")]
    assert len(claims_rows) == 10
    for line in claims_rows:
        assert line in doc
    assert "| 4 | 1 |" in doc and "run folder (seed-1)" in doc
    assert "the one specimen the study prepares" in doc
    # a table whose runs share another packing says which, and not the study's specimen
    other = ps.claims_doc(rows, specimen="a packing made on another CPU")
    assert "breakage seeds on one specimen: a packing made on another CPU" in other
    assert "the one specimen the study prepares" not in other
    # the page names the table it was written from (not the study's own table)
    assert "from docs/paper-scale-study-runs.csv (4 runs" in doc
    assert f"from {table.name} (4 runs" in ps.claims_doc(rows, table=table)
    # every run's row shows numbers to what they resolve, not the table's full precision
    every = [l for l in doc.split("## Every run")[1].splitlines() if l.startswith("| 4 | 1 |")]
    cells = every[0].split(" | ")
    assert cells[3] == str(int(float(rows[0]["events"]))) and cells[5] == f"{float(rows[0]['relative_breakage']):.4f}"
    # G from the generation table (what transcribed rows have) is the analysis' G, to the
    # table's 0.1 % of mass
    for r in rows:
        assert ps.generation_mean_of(r["mass_percent_by_generation"]) == pytest.approx(
            float(r["generation_mean_final"]), abs=0.005)
    assert "| mass-weighted mean generation G (final) |" in doc and "| B_r / G " in doc
    for r in rows:      # the loading's time in LAMMPS, a part of its wall time
        assert 0 < float(r["lammps_run_time_s"]) <= 60 * float(r["wall_time_min"]) + 3   # minutes to 0.1
    # the compact analyses keep what the figures draw, and draw the report's figures
    from pycrush.analysis.run import load_analysis
    full = load_analysis(_run(out, "configuration-45", 2))
    back = ps.expand_analysis(json.loads((kept / "configuration-45_seed-2.json").read_text()))
    for group in ("series", "gradation", "record", "generations"):
        for k, v in full[group].items():
            np.testing.assert_allclose(back[group][k], v, rtol=6e-7)      # 7 digits kept
    assert back["snapshots"][-1].keys() == set(ps.SNAPSHOT_KEEP)
    np.testing.assert_allclose(back["snapshots"][-1]["rose_share"], full["snapshots"][-1]["rose_share"],
                               rtol=6e-7)
    pngs = ps.figures(rows, tmp_path / "figs", kept)
    report_pngs = sorted(p.relative_to(out / "report") for p in (out / "report").rglob("*.png"))
    assert sorted(p.relative_to(tmp_path / "figs") for p in pngs) == report_pngs
    assert not list((tmp_path / "figs").rglob("*.pdf"))
