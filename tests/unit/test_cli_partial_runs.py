"""`pycrush analyze` / `report` on run folders that hold no compression: one line, exit 2."""
import numpy as np
import pytest

from pycrush.cli import main
from pycrush.io.store import write_results


def _partial_run(folder, stages):
    folder.mkdir()
    write_results(folder / "results.h5", {}, {},
                  {f"stages/{s}": {"steps": 10} for s in stages} | {"run": {"seed": 1}})
    return folder


@pytest.mark.parametrize("command", ["analyze", "report"])
@pytest.mark.parametrize("stages, says", [(["prepare"], "holds prepare and no compression"),
                                          (["prepare", "consolidate"],
                                           "holds prepare, consolidate and no compression"),
                                          ([], "holds no stage")])
def test_a_run_without_compression_is_one_line_exit_2(tmp_path, capsys, command, stages, says):
    run = _partial_run(tmp_path / "run", stages)
    args = [command, str(run)] + (["--out", str(tmp_path / "rep")] if command == "report" else [])
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, err
    assert err.startswith("pycrush: error: ") and says in err and "Traceback" not in err
    assert not (tmp_path / "rep").exists()


def test_a_corrupt_results_file_is_one_line_exit_2(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "results.h5").write_bytes(np.arange(10).tobytes())
    assert main(["analyze", str(run)]) == 2
    assert capsys.readouterr().err.strip().count("\n") == 0
