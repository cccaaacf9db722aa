"""The pycrush command: exit codes, run folders, MPI."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pycrush.cli import main

pytestmark = pytest.mark.lammps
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


def test_missing_template_variable_exits_2(tmp_path, capsys, root, tiny_config_path):
    tdir = tmp_path / "templates"
    shutil.copytree(root / "templates", tdir)
    walls = tdir / "walls.lmp"
    walls.write_text(walls.read_text().replace("${cylinder_radius}", "${cylinder_radius_mm}"))
    cfg = tmp_path / "t.toml"
    cfg.write_text(tiny_config_path.read_text().replace('name = "tiny"',
                                                        f'name = "tiny"\ntemplates = "{tdir}"'))
    assert main(["run", str(cfg), "-o", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert "cylinder_radius_mm" in err and err.strip().count("\n") == 0
    assert not (tmp_path / "run").exists()


def test_stop_after_prepare(tmp_path, tiny_config_path):
    out = tmp_path / "run"
    assert main(["run", str(tiny_config_path), "-o", str(out), "-q", "--stop-after", "prepare"]) == 0
    from pycrush.io.store import read_attrs
    assert "void_ratio_after_expansion" in read_attrs(out / "results.h5", "stages/prepare")
    assert not list((out / "snapshots").glob("atoms.*"))


@pytest.mark.mpi
def test_two_mpi_ranks_match_one_rank(tmp_path, tiny_config_path):
    from pycrush.io.store import read_table
    env = dict(os.environ, OMP_NUM_THREADS="1")
    runs = {}
    for n in (1, 2):
        out = tmp_path / f"run{n}"
        cmd = [str(BIN / "mpiexec"), "-n", str(n), str(BIN / "pycrush"), "run",
               str(tiny_config_path), "-o", str(out), "-q"]
        res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
        assert res.returncode == 0, res.stderr
        runs[n] = read_table(out / "results.h5", "compression")
    a, b = runs[1], runs[2]
    assert len(a["index"]) == len(b["index"])
    assert np.allclose(b["stress_vertical"], a["stress_vertical"], rtol=0.05)
    assert np.allclose(b["void_ratio"], a["void_ratio"], rtol=0.05)
    assert np.all(b["particles"] == a["particles"])
