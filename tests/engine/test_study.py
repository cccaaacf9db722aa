"""pycrush study on a reduced case: shared specimen, variants, failure isolation, resume."""
import dataclasses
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


def test_variants_compress_the_same_specimen(tiny_study):
    out, res = tiny_study
    assert res["finished"] == [4, 45] and not res["failed"]
    a = read_table(out / "config_4" / "results.h5", "compression")
    b = read_table(out / "config_45" / "results.h5", "compression")
    assert a["stress_vertical"][0] == b["stress_vertical"][0]       # identical start
    assert a["void_ratio"][0] == b["void_ratio"][0]
    ev4 = read_table(out / "config_4" / "results.h5", "events")
    ev45 = read_table(out / "config_45" / "results.h5", "events")
    assert set(ev4["fragments"]) == {4} and set(ev45["fragments"]) == {45}
    for n in (4, 45):
        meta = json.loads((out / f"config_{n}" / "specimen.json").read_text())
        assert Path(meta["source"]) == (out / "specimen").resolve()


def test_comparison_report_has_both_configurations(tiny_study):
    out, _ = tiny_study
    md = (out / "report" / "report.md").read_text()
    assert "| config_4 |" in md and "| config_45 |" in md and "atom-steps per s" in md and "nan" not in md
    with h5py.File(out / "report" / "study.h5") as h5:
        assert list(h5["configuration"][()]) == [4, 45]
        assert np.all(h5["events"][()] > 0) and np.all(h5["wall_time_s"][()] > 0)
    assert (out / "report" / "gradation_number.png").is_file()


def test_resume_skips_finished_and_reruns_missing(tiny_study, monkeypatch):
    out, _ = tiny_study
    shutil.rmtree(out / "config_45")
    calls = []
    real = study_mod.subprocess.run
    monkeypatch.setattr(study_mod.subprocess, "run", lambda cmd, **kw: calls.append(cmd) or real(cmd, **kw))
    res = study_mod.run_study(STUDY, jobs=1, output=out, resume=True, quiet=True)
    assert res["finished"] == [4, 45]
    assert len(calls) == 1 and "config_45" in " ".join(calls[0])   # no specimen, no config_4
    assert (out / "config_45" / "summary.json").is_file()


def test_a_failing_variant_does_not_stop_the_others(tmp_path, monkeypatch, root):
    real_variant = study_mod.variant
    templates = tmp_path / "templates"
    shutil.copytree(root / "templates", templates)
    with open(templates / "compress.lmp", "a") as fh:   # LAMMPS refuses this at compression
        fh.write("unfix no_such_fix\n")

    def broken(cfg, n):
        v = real_variant(cfg, n)
        if n == 45:
            v = dataclasses.replace(v, run=dataclasses.replace(v.run, templates=str(templates)))
        return v
    monkeypatch.setattr(study_mod, "variant", broken)
    res = study_mod.run_study(STUDY, jobs=2, output=tmp_path / "s", quiet=True)
    assert res["finished"] == [4] and list(res["failed"]) == [45]
    assert (tmp_path / "s" / "config_4" / "summary.json").is_file()
    log = (tmp_path / "s" / "logs" / "config_45.log").read_text()
    assert "run failed" in log and "no_such_fix" in log and "compress.lmp:" in log
    assert (tmp_path / "s" / "config_45" / "results.h5").is_file()    # files so far are kept


def test_bad_study_files(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[study]\nconfigurations = [4, 7]\n")
    with pytest.raises(ConfigError, match=r"\[study\].configurations"):
        study_mod.load_study(bad)
    bad.write_text("[run]\nname = 'x'\n")
    with pytest.raises(ConfigError, match=r"\[study\] table"):
        study_mod.load_study(bad)
