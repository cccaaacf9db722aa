"""The pycrush command: exit codes, run folders, template checks, MPI."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pycrush.cli import main

BIN = Path(sys.executable).parent


def test_bad_config_exits_2_with_one_line_and_keeps_existing_folder(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[specimen]\nparticle_diameter_min_mm = -2.0\n")
    out = tmp_path / "run"
    out.mkdir()
    (out / "precious.txt").write_text("keep me")
    assert main(["run", str(cfg), "-o", str(out), "--overwrite"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "[specimen].particle_diameter_min_mm = -2.0" in err
    assert (out / "precious.txt").read_text() == "keep me"


def test_existing_run_folder_is_not_overwritten_without_flag(tmp_path, capsys, tiny_config_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "results.h5").write_text("old")
    assert main(["run", str(tiny_config_path), "-o", str(out)]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert (out / "results.h5").read_text() == "old"


def _user_templates(root, tmp_path, name, edit):
    tdir = tmp_path / "templates"
    shutil.copytree(root / "templates", tdir)
    path = tdir / f"{name}.lmp"
    path.write_text(edit(path.read_text()))
    return tdir


def _config_with(tiny_config_path, tmp_path, tdir):
    cfg = tmp_path / "t.toml"
    cfg.write_text(tiny_config_path.read_text().replace('name = "tiny"', f'name = "tiny"\ntemplates = "{tdir}"'))
    return cfg


def test_missing_template_variable_exits_2(tmp_path, capsys, root, tiny_config_path):
    tdir = _user_templates(root, tmp_path, "walls", lambda t: t.replace("${cylinder_radius}", "${cylinder_radius_mm}"))
    assert main(["run", str(_config_with(tiny_config_path, tmp_path, tdir)), "-o", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert "cylinder_radius_mm" in err and err.strip().count("\n") == 0
    assert not (tmp_path / "run").exists()


def test_a_typo_in_a_later_stage_template_is_found_before_anything_runs(tmp_path, capsys, root,
                                                                         tiny_config_path):
    """A misspelt command in compress.lmp (used only after preparation and consolidation)
    is reported with its file and line before the first stage starts: exit 2, no folder."""
    tdir = _user_templates(root, tmp_path, "compress", lambda t: t + "thermo_stlye custom step\n")
    line = len((tdir / "compress.lmp").read_text().splitlines())
    assert main(["run", str(_config_with(tiny_config_path, tmp_path, tdir)), "-o", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert f"compress.lmp:{line}: unknown LAMMPS command 'thermo_stlye'" in err
    assert not (tmp_path / "run").exists()


def test_stop_after_prepare_and_then_analyze_says_what_is_there(tmp_path, tiny_config_path, capsys):
    out = tmp_path / "run"
    assert main(["run", str(tiny_config_path), "-o", str(out), "-q", "--stop-after", "prepare"]) == 0
    from pycrush.io.store import read_attrs
    assert "void_ratio_after_expansion" in read_attrs(out / "results.h5", "stages/prepare")
    assert not list((out / "snapshots").glob("atoms.*"))
    assert main(["analyze", str(out)]) == 2
    assert "holds prepare and no compression snapshot" in capsys.readouterr().err
    assert main(["run", str(tiny_config_path), "-o", str(tmp_path / "x"), "--stop-after", "crush"]) == 2
    assert "the oedometer protocol has the stages prepare, consolidate, compress" in capsys.readouterr().err


def test_ctrl_c_exits_130_and_says_how_to_continue(tmp_path, tiny_config_path, capsys, monkeypatch):
    from pycrush.run import driver
    def interrupted(self, *a, **kw):
        raise KeyboardInterrupt
    monkeypatch.setattr(driver.Driver, "run", interrupted)
    out = tmp_path / "run"
    assert main(["run", str(tiny_config_path), "-o", str(out), "-q"]) == 130
    err = capsys.readouterr().err
    assert "interrupted" in err and "--resume" in err


def test_single_grain_run_and_report(tmp_path, root, capsys):
    """README's single-grain command on a reduced copy of inputs/single_grain.toml."""
    cfg = tmp_path / "sg.toml"
    cfg.write_text((root / "inputs" / "single_grain.toml").read_text().replace("grains = 40", "grains = 6"))
    out = tmp_path / "sg"
    assert main(["run", str(cfg), "-o", str(out), "-q"]) == 0
    assert main(["report", str(out), "--out", str(tmp_path / "rep"), "-q"]) == 0
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "Weibull fit of F / d^2" in md and "| 6 | 6 |" in md
    assert (tmp_path / "rep" / "weibull.png").stat().st_size > 10_000


@pytest.mark.mpi
def test_two_mpi_ranks_compress_a_placed_layer_like_one(tmp_path):
    """A placed hexagonal layer without breakage, on 1 and 2 ranks: the same snapshots,
    particles and (a regular layer has nothing chaotic to amplify) stresses within 1 %."""
    from pycrush.io.store import read_table
    script = tmp_path / "placed.py"
    script.write_text(
        "import sys\nsys.path.insert(0, %r)\n" % str(Path(__file__).parent.parent) +
        "from scenes import config, hex_layer, placed_driver\n"
        "from pycrush.engine.lammps import mpi_world\n"
        "cfg = config(compression={'plate_speed_m_s': 0.02, 'displacement_mm': 0.2, 'snapshot_interval_mm': 0.05})\n"
        "d = placed_driver(cfg, sys.argv[1], *hex_layer(1.5e-3), engine='lammps')\n"
        "d.comm = mpi_world(); d.rank = d.comm.Get_rank() if d.comm else 0\n"
        "from functools import partial\nfrom pycrush.engine.lammps import LammpsEngine\n"
        "d._factory = partial(LammpsEngine)\n"
        "d.run()\n")
    env = dict(os.environ, OMP_NUM_THREADS="1")
    runs = {}
    for n in (1, 2):
        out = tmp_path / f"run{n}"
        out.mkdir()
        res = subprocess.run([str(BIN / "mpiexec"), "-n", str(n), sys.executable, str(script), str(out)],
                             capture_output=True, text=True, env=env, timeout=600)
        assert res.returncode == 0, res.stderr
        runs[n] = read_table(out / "results.h5", "compression")
    from pycrush.io.store import read_attrs
    assert read_attrs(tmp_path / "run2" / "results.h5", "run")["mpi_ranks"] == 2
    a, b = runs[1], runs[2]
    assert list(a["index"]) == list(b["index"]) and np.all(a["particles"] == b["particles"])
    np.testing.assert_allclose(b["displacement"], a["displacement"], rtol=0, atol=1e-15)
    np.testing.assert_allclose(b["stress_vertical"][1:], a["stress_vertical"][1:], rtol=0.01)
