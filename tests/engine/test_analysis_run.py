"""pycrush analyze/report on a real (tiny) run: dumps round-trip, idempotent, figures."""
import h5py
import numpy as np
import pytest

from pycrush.analysis.run import analyze_run, load_analysis
from pycrush.cli import main
from pycrush.io.dumps import read_atom_dump



def test_dump_round_trips_ids_radii_generations(breakage_run):
    run_dir = breakage_run["run_dir"]
    last = sorted((run_dir / "snapshots").glob("atoms.*"))[-1]
    p = read_atom_dump(last)
    raw = np.loadtxt(last, skiprows=9)
    cols = open(last).read().splitlines()[8].split()[2:]
    order = np.argsort(raw[:, 0])
    raw = raw[order]
    assert np.array_equal(p.id, raw[:, cols.index("id")].astype(int))
    assert np.allclose(p.radius, raw[:, cols.index("radius")], rtol=1e-12)
    assert np.array_equal(p.generation, raw[:, cols.index("generation")].astype(int))
    assert np.allclose(p.position[:, 2], raw[:, cols.index("z")], rtol=0, atol=1e-9)
    assert p.generation.max() >= 1


def test_analyze_is_idempotent_and_complete(breakage_run, tmp_path):
    run_dir = breakage_run["run_dir"]
    out = analyze_run(run_dir, progress=False)
    first = load_analysis(out)
    with h5py.File(out, "r") as h5:
        assert h5["series/stress_vertical"].attrs["unit"] == "Pa"
        n_snap = len(h5["snapshots"])
    out2 = analyze_run(run_dir, progress=False)
    again = load_analysis(out2)
    for k, v in first["series"].items():
        assert np.array_equal(v, again["series"][k], equal_nan=True), k
    s = first["series"]
    assert n_snap == len(breakage_run["comp"]["index"])
    assert s["relative_breakage"][0] == 0 and s["relative_breakage"][-1] > 0
    assert np.all(np.diff(s["relative_breakage"]) >= 0)
    g = first["generations"]
    assert g["number"].sum() == breakage_run["comp"]["particles"][-1]
    assert g["mass_percent"].sum() == pytest.approx(100.0)
    assert first["attrs"]["events_total"] == len(breakage_run["events"]["step"])


def test_the_runs_breakage_is_its_mean_generation_times_the_patterns_size_reduction(breakage_run):
    """B_t = G Delta (analysis/breakage_index.py) holds exactly when every fragment carries its
    share of its parent's mass and its generation: a check of the run's mass and generation
    bookkeeping through LAMMPS, the dumps and the analysis (4 fragments, no piece below
    Hardin's 0.074 mm: the comminution limit is 0.75 mm)."""
    from pycrush.fragments import study_configuration
    a = load_analysis(analyze_run(breakage_run["run_dir"], progress=False))
    s = a["series"]
    delta = study_configuration(4).size_reduction
    assert delta == pytest.approx(np.log10(4) / 3, rel=1e-12)
    b_t = s["breakage_potential"][0] - s["breakage_potential"]
    assert s["generation_mean"][0] == 0 and s["generation_mean"][-1] > 0
    # relative 1e-6: the dumps' masses are written to 8+ significant digits
    np.testing.assert_allclose(b_t, s["generation_mean"] * delta, rtol=1e-6, atol=1e-9)
    broke = s["generation_mean"] > 0
    np.testing.assert_allclose(s["size_reduction"][broke], delta, rtol=1e-6)
    assert np.isnan(s["size_reduction"][0])
    from pycrush.analysis.report import claim_numbers
    c = claim_numbers(a)
    assert c["generation_mean_final"] == s["generation_mean"][-1]
    assert c["size_reduction_final"] == pytest.approx(delta, rel=1e-6)


def test_report_writes_figures_and_markdown(breakage_run, tiny_run, tmp_path):
    out = tmp_path / "report"
    assert main(["report", str(breakage_run["run_dir"]), str(tiny_run["run_dir"]), "--out",
                 str(out), "-q"]) == 0
    md = (out / "report.md").read_text()
    assert "Headline numbers" in md and "breakage generations" in md
    for name in ("gradation_number", "gradation_mass", "compression_curve", "rose_normals",
                 "force_pdf", "coordination_pdf", "fabric", "particle_stress",
                 "fractal_dimension", "relative_breakage", "rose_force"):
        assert (out / f"{name}.png").stat().st_size > 1000
        assert (out / f"{name}.pdf").is_file()


def test_analyze_refuses_a_folder_that_is_not_a_run(tmp_path, capsys):
    assert main(["analyze", str(tmp_path)]) == 2
    assert "not a pycrush run folder" in capsys.readouterr().err


def _readme_python_example(root) -> str:
    text = (root / "README.md").read_text()
    section = text.split("### Results from Python", 1)[1]
    return section.split("```python", 1)[1].split("```", 1)[0]


def test_the_readme_results_example_runs_and_gives_the_analysis_numbers(breakage_run, root, capsys):
    """README's Python example, on a real run folder: it runs as written, and the tables it
    shows are those of analysis.h5 and results.h5, with units."""
    from pycrush.results import RunResults, open_results
    run_dir = breakage_run["run_dir"]
    code = _readme_python_example(root)
    assert 'open_results("runs/small")' in code
    exec(compile(code.replace('"runs/small"', repr(str(run_dir))), "README.md", "exec"), {})
    printed = capsys.readouterr().out
    assert "MPa at the end; unit of the column: Pa" in printed
    run = open_results(run_dir)
    assert isinstance(run, RunResults)
    a = load_analysis(run_dir)
    for k in ("stress_vertical", "void_ratio", "relative_breakage", "alpha"):
        assert np.array_equal(run.snapshots[k], a["series"][k], equal_nan=True), k
    assert run.snapshots.unit("void_ratio") == "" and run.record.unit("height") == "m"
    assert run.events.rows == len(breakage_run["events"]["step"]) > 0
    np.testing.assert_array_equal(run.events["force"], breakage_run["events"]["force"])
    assert run.headline["p_y_MPa"] == pytest.approx(a["attrs"]["p_y"] / 1e6, nan_ok=True)
    assert run.particles().rows == breakage_run["comp"]["particles"][-1]
    assert run.gradation.rows is None and run.gradation["fraction_finer"].shape[0] == run.snapshots.rows


def test_results_errors_name_the_folder_and_what_is_missing(breakage_run, tmp_path):
    from pycrush.results import ResultsError, open_results
    with pytest.raises(ResultsError, match="neither a run folder"):
        open_results(tmp_path)
    run = open_results(breakage_run["run_dir"])
    with pytest.raises(KeyError, match="has no column 'stres'"):
        run.snapshots["stres"]
    with pytest.raises(ResultsError, match="snapshot 99 out of range"):
        run.particles(99)
    with pytest.raises(ResultsError, match="no table 'nope'"):
        run.table("nope")


def test_analysis_carries_the_dense_record_and_takes_p_y_from_it(breakage_run):
    """analysis.h5:/record is results.h5:/record's e-log sigma curve, and the p_y the report
    uses is the bilinear fit to its loading rows (denser than the snapshots)."""
    from pycrush.analysis.compression import yield_stress
    from pycrush.analysis.report import headline
    from pycrush.io.store import read_table
    run_dir = breakage_run["run_dir"]
    analyze_run(run_dir, progress=False)
    a = load_analysis(run_dir)
    rec = read_table(run_dir / "results.h5", "record")
    assert len(rec["void_ratio"]) > 3 * len(a["series"]["void_ratio"])
    for k in ("strain", "void_ratio", "stress_vertical", "snapshot"):
        np.testing.assert_array_equal(a["record"][k], rec[k])
    cfg = breakage_run["cfg"].consolidation
    loading = rec["stress_vertical"] > (1 + cfg.tolerance) * cfg.stress
    expected = yield_stress(rec["stress_vertical"][loading], rec["void_ratio"][loading])
    if np.isfinite(expected):
        assert a["attrs"]["p_y_source"] == "record" and a["attrs"]["p_y"] == expected
    else:
        assert a["attrs"]["p_y_source"] == "snapshots"
        assert a["attrs"]["p_y"] == a["attrs"]["p_y_bilinear"] or np.isnan(a["attrs"]["p_y"])
    assert headline(a)["p_y_MPa"] == pytest.approx(a["attrs"]["p_y"] / 1e6, nan_ok=True)
